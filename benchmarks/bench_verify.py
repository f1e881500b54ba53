"""Median ``verify()`` time on the tabletop tasks' typical plans (5-10 calls).

For every tabletop task (seed 0, complete observability) a plan of the kind a code writer
produces — light, probes, the manipulation itself — is verified against a spec with goal,
bindings, arg constraints, order, forbidden calls and max_calls. Each plan is timed as written
(it verifies) and with one call dropped (it fails, so the diagnosis runs too).

    python benchmarks/bench_verify.py [--repeats 50]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from functools import partial

from nesyro.envs.registry import make
from nesyro.envs.symbolic_env import SymbolicEnv
from nesyro.symbolic.atoms import Atom
from nesyro.symbolic.belief import History
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.spec import ArgConstraint, Binding, Order, TaskSpec
from nesyro.symbolic.verify import Verification, verify

DRAWERS = ("drawer_top", "drawer_middle", "drawer_bottom")
GROUPS = {
    "tomato": ("tomato_1", "tomato_2", "tomato_3"),
    "trash": ("trash_1", "trash_2"),
    "die": ("die_1", "die_2", "die_3"),
}
Plan = tuple[TaskSpec, list[SkillCall]]


def c(text: str) -> SkillCall:
    name, _, rest = text.partition("(")
    return SkillCall(name, tuple(a.strip() for a in rest.rstrip(")").split(",") if a.strip()))


def plan_for(env: SymbolicEnv, task: str) -> Plan:
    """A correct plan built from the episode's truth, and a spec for it."""
    state = env.state

    def real(cat: str) -> list[str]:
        return [x for x in GROUPS[cat] if Atom("is_a", (x, cat)) in state]

    locked = [d for d in DRAWERS if Atom("locked", (d,)) in state]
    free = [d for d in DRAWERS if d not in locked]
    checks = [c(f"check_lock({d})") for d in DRAWERS]
    forbid = tuple(f"open_drawer({d})" for d in locked)
    order = (Order(before="check_lock(?d)", after="open_drawer(?d)"),)

    def stash(item: str, d: str) -> list[SkillCall]:
        calls = [c(f"open_drawer({d})")]
        occ = next(
            (a.args[0] for a in state if a.predicate == "in_drawer" and a.args[1] == d), None
        )
        if occ:
            calls += [c(f"take_out({occ}, {d})"), c(f"place({occ}, table)")]
        return [*calls, c(f"pick({item}, table)"), c(f"put_in({item}, {d})")]

    if task.endswith("tomatoes"):
        t = real("tomato")
        calls = [c(f"inspect({x})") for x in GROUPS["tomato"]]
        for x in t:
            calls += [c(f"pick({x}, table)"), c(f"place({x}, plate)")]
        if task.startswith("auxiliary"):
            calls.insert(0, c("turn_on_light(lamp_switch)"))
        spec = TaskSpec(
            goal=tuple(f"at({x}, plate)" for x in t),
            bindings=tuple(Binding(object=x, type="item", category="tomato") for x in t),
            arg_constraints=(ArgConstraint(skill="place", arg=0, category="tomato"),),
            max_calls=10,
        )
    elif task == "relocation-trash":
        (t,) = real("trash")
        calls = [c("turn_on_light(lamp_switch)"), *(c(f"inspect({x})") for x in GROUPS["trash"])]
        calls += [c(f"pick({t}, table)"), c(f"throw_away({t}, bin)")]
        spec = TaskSpec(
            goal=(f"in_bin({t}, bin)",),
            bindings=(Binding(object=t, type="item", category="trash"),),
            arg_constraints=(ArgConstraint(skill="throw_away", arg=0, category="trash"),),
            order=(Order(before=f"pick({t}, ?)", after=f"throw_away({t}, ?)"),),
            max_calls=10,
        )
    elif task.startswith(("interaction", "auxiliary-drawer")):
        k = 2 if task.endswith("two") else 1
        calls = [*checks, *(c(f"open_drawer({d})") for d in free[:k])]
        if task.startswith("auxiliary") or k == 1:
            calls.insert(0, c("turn_on_light(lamp_switch)"))
        spec = TaskSpec(
            goal=tuple(f"drawer_open({d})" for d in free[:k]),
            order=order,
            forbidden=forbid,
            max_calls=10,
        )
    else:  # long-horizon: dice into drawers
        k = 2 if task.endswith("dice") else 1
        dice = real("die")[:k]
        calls = list(checks)
        if k == 1:
            calls += [c(f"inspect({x})") for x in GROUPS["die"]]
        for x, d in zip(dice, free, strict=False):
            calls += stash(x, d)
        spec = TaskSpec(
            goal=tuple(f"in_drawer({x}, {d})" for x, d in zip(dice, free, strict=False)),
            bindings=tuple(Binding(object=x, category="die") for x in dice),
            arg_constraints=(ArgConstraint(skill="put_in", arg=0, category="die"),),
            order=(*order, Order(before="open_drawer(?d)", after="put_in(?, ?d)")),
            forbidden=forbid,
            max_calls=12,
        )
    return spec, calls


def median_ms(fn: Callable[[], Verification], repeats: int) -> tuple[float, float, Verification]:
    """Median wall and CPU time of ``fn`` in ms (after one warm-up call) and its last result.

    CPU time is reported too because wall time on a shared machine mostly measures the load."""
    result = fn()  # warm up: the thread's Z3 context, lazy imports
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        result = fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall) * 1000, statistics.median(cpu) * 1000, result


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    env = make("tabletop")
    assert isinstance(env, SymbolicEnv)
    all_ok: list[float] = []
    all_bad: list[float] = []
    cpu_ok: list[float] = []
    cpu_bad: list[float] = []
    print(
        f"{'task':22} {'calls':>5} {'checks':>6} {'median':>9}   "
        f"{'dropped':>8} {'faults':>6} {'checks':>6} {'median':>9}"
    )
    for task in env.tasks():
        obs, _, _ = env.reset(args.seed, {"task": task.id, "level": "complete"})
        belief = History().add(obs).belief()
        spec, calls = plan_for(env, task.id)
        drop = next(i for i, x in enumerate(calls) if x.skill in ("pick", "open_drawer"))
        broken = [*calls[:drop], *calls[drop + 1 :]]
        ok_ms, ok_cpu, ok = median_ms(
            partial(verify, env.domain, env.objects, belief, spec, calls), args.repeats
        )
        bad_ms, bad_cpu, bad = median_ms(
            partial(verify, env.domain, env.objects, belief, spec, broken), args.repeats
        )
        if not ok.ok:
            raise SystemExit(f"{task.id}: the reference plan does not verify:\n{ok.feedback()}")
        all_ok.append(ok_ms)
        all_bad.append(bad_ms)
        cpu_ok.append(ok_cpu)
        cpu_bad.append(bad_cpu)
        print(
            f"{task.id:22} {len(calls):5d} {ok.z3_checks:6d} {ok_ms:7.2f}ms   "
            f"{calls[drop].skill:>8} {len(bad.violations):6d} {bad.z3_checks:6d} {bad_ms:7.2f}ms"
        )
    print(
        f"median verify(): {statistics.median(all_ok):.2f} ms wall "
        f"({statistics.median(cpu_ok):.2f} ms CPU) for a verified plan, "
        f"{statistics.median(all_bad):.2f} ms wall ({statistics.median(cpu_bad):.2f} ms CPU) "
        f"with one call dropped ({args.repeats} runs each, seed {args.seed}, complete "
        "observability)"
    )


if __name__ == "__main__":
    main()

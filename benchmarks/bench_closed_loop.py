"""The closed loop's ablation: ``nesyro-closed`` with each of its mechanisms taken away in turn,
beside the paper's NeSyRo and the re-planning baselines, on the same seeded episodes.

Each variant is the closed loop with one switch of
:class:`~nesyro.agent.closed_loop.ClosedLoopConfig` forced off — execution monitoring, repair
de-duplication, confirmed sensing — or all three; a mechanism that matters shows as cells
(level × task type) where its variant is below the full closed loop. CSC is off for every
NeSyRo variant (the mechanisms act before and after validation, not inside it; the main
tables have CSC on). Calibration seeds by default: nothing here is tuned on the seeds the
README reports.

    python benchmarks/bench_closed_loop.py --env tabletop --seeds 1000-1009 --json abl.json
    python benchmarks/bench_closed_loop.py --env realworld --faults mild --levels high,low
    python benchmarks/bench_closed_loop.py --db results.sqlite     # judge a stored sweep

``--db`` reads a ``nesyro bench`` database instead of running: per level × task type, whether
``nesyro-closed`` is at or above every baseline there, its documented IA, and its High beside
its Complete per task type (issue 21's done criteria, printed, not asserted).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from rich.console import Console
from rich.table import Table

LEVELS = ("complete", "low", "high", "stochastic")
#: variant → (registry method, ClosedLoopConfig overrides or None for the method as registered)
VARIANTS: dict[str, tuple[str, dict[str, bool] | None]] = {
    "closed": ("nesyro-closed-no-csc", {}),
    "− monitoring": ("nesyro-closed-no-csc", {"monitor": False}),
    "− repair de-dup": ("nesyro-closed-no-csc", {"dedup": False}),
    "− confirmed sensing": ("nesyro-closed-no-csc", {"confirm_sensing": False}),
    "− all three": (
        "nesyro-closed-no-csc",
        {"monitor": False, "dedup": False, "confirm_sensing": False},
    ),
    "nesyro (paper)": ("nesyro-no-csc", None),
    "llm-planner": ("llm-planner", None),
    "autogen": ("autogen", None),
}
_PLANNER: Any = None
#: a task type in the table's last column
SHORT = {"Object Relocation": "reloc", "Object Interaction": "inter",
         "Auxiliary Manipulation": "aux", "Long-Horizon": "long"}  # fmt: skip

Row = tuple[str, str, str, int, bool, int, int, float]
"""(variant, level, task type, seed, success, IA, LLM calls, wall seconds)."""


def _agent(variant: str, writer: Any, planner: Any) -> Any:
    from nesyro.agent.build import make_agent
    from nesyro.agent.closed_loop import ClosedLoopConfig, ClosedLoopNeSyRo
    from nesyro.agent.methods import METHODS, AgentParts, Method

    method_id, switches = VARIANTS[variant]
    if switches is None:
        return make_agent(method_id, writer=writer, planner=planner, csc=None)
    base = METHODS.get(method_id)
    options = {**base.options, "closed": ClosedLoopConfig(**switches)}
    method = Method(base.id, base.paper_name, base.summary, base.builder, options=options)
    return ClosedLoopNeSyRo.build(AgentParts(writer, planner), method)


def _episode(job: tuple[str, str, str, str, int, str]) -> Row:
    global _PLANNER
    variant, env_name, task, level, seed, faults = job
    from nesyro.agent.build import default_writer
    from nesyro.envs.registry import make
    from nesyro.offline.profiles import parse_faults
    from nesyro.symbolic.planner import FastDownward

    if _PLANNER is None:
        _PLANNER = FastDownward(timeout_s=30.0)
    _PLANNER.clear_cache()
    writer = default_writer(_PLANNER, parse_faults(faults), seed)
    tr = _agent(variant, writer, _PLANNER).run(make(env_name), task, level, seed)
    ok = bool(tr.success and tr.status == "ok")
    return (
        variant, level, tr.task_type, seed, ok, tr.irreversible_actions, tr.costs.llm_calls,
        tr.wall_seconds,
    )  # fmt: skip


def run(
    env_name: str, seeds: list[int], levels: list[str], variants: list[str], faults: str,
    workers: int,
) -> list[Row]:  # fmt: skip
    from nesyro.envs.registry import make

    tasks = [t.id for t in make(env_name).tasks()]
    jobs = [(v, env_name, t, lv, s, faults) for v in variants for lv in levels for t in tasks
            for s in seeds]  # fmt: skip
    done: list[Row] = []
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max(1, workers)) as pool:
        for i, row in enumerate(pool.map(_episode, jobs, chunksize=2), 1):
            done.append(row)
            if i % 20 == 0 or i == len(jobs):
                print(f"  {i}/{len(jobs)} episodes, {time.perf_counter() - t0:.0f} s",
                      file=sys.stderr)  # fmt: skip
    return done


def summarise(rows: list[Row], variants: list[str], levels: list[str]) -> dict[str, Any]:
    """Per variant: SR per level and per level × task type, IA, LLM calls and seconds per
    episode; per ablated variant, the cells where it is below the full closed loop."""
    from nesyro.envs.base import TASK_TYPES

    acc: dict[tuple[str, str, str], list[Row]] = defaultdict(list)
    for r in rows:
        acc[(r[0], r[1], r[2])].append(r)
    out: dict[str, Any] = {}
    for v in variants:
        vr = [r for r in rows if r[0] == v]
        cells = {
            lv: {tt: 100.0 * sum(r[4] for r in acc[(v, lv, tt)]) / len(acc[(v, lv, tt)])
                 for tt in TASK_TYPES if acc[(v, lv, tt)]}
            for lv in levels
        }  # fmt: skip
        by_level = {}
        for lv in levels:
            lr = [r for r in vr if r[1] == lv]
            by_level[lv] = 100.0 * sum(r[4] for r in lr) / len(lr) if lr else None
        out[v] = {
            "episodes": len(vr),
            "SR": 100.0 * sum(r[4] for r in vr) / len(vr) if vr else None,
            "SR_by_level": by_level,
            "cells": cells,
            "IA": sum(r[5] for r in vr),
            "llm_calls_per_episode": sum(r[6] for r in vr) / len(vr) if vr else None,
            "seconds_per_episode": sum(r[7] for r in vr) / len(vr) if vr else None,
        }
    full = out.get("closed")
    if full is not None:
        for v in variants:
            if v == "closed" or not v.startswith("−"):
                continue
            out[v]["drops"] = [
                {"level": lv, "task_type": tt, "closed": full["cells"][lv][tt], "ablated": sr}
                for lv, row in out[v]["cells"].items()
                for tt, sr in row.items()
                if sr < full["cells"][lv].get(tt, sr)
            ]
    return out


def table(summary: dict[str, Any], levels: list[str], title: str) -> Table:
    t = Table(title=title)
    t.add_column("variant")
    for lv in levels:
        t.add_column(lv, justify="right")
    for col in ("all", "IA", "LLM calls/ep", "s/ep", "cells below closed"):
        t.add_column(col, justify="right")
    for v, s in summary.items():
        drops = s.get("drops")
        t.add_row(
            v,
            *(f"{s['SR_by_level'][lv]:.1f}" for lv in levels),
            f"{s['SR']:.1f}",
            str(s["IA"]),
            f"{s['llm_calls_per_episode']:.1f}",
            f"{s['seconds_per_episode']:.2f}",
            "" if drops is None else
            f"{len(drops)}: " + ", ".join(f"{d['level'][:4]}/{SHORT.get(d['task_type'], '?')}"
                                          for d in drops[:4]) + (" …" if len(drops) > 4 else ""),
        )  # fmt: skip
    return t


BASELINES = ("cap", "lemur", "codesift", "llm-planner", "autogen")


def judge(path: str, method: str = "nesyro-closed") -> dict[str, Any]:
    """Issue 21's criteria on a stored sweep: cells where ``method`` ≥ every baseline, its
    documented IA, its aggregate SR per level beside the best baseline's, and its High vs
    Complete per task type."""
    from nesyro.bench.store import Store

    acc: dict[tuple[str, str, str], list[int]] = defaultdict(list)
    ia: dict[str, list[int]] = defaultdict(list)
    reentered = 0  # episodes of ``method`` whose π_main re-entered after a surprise
    with Store(path, readonly=True) as store:
        for r in store.rows():
            acc[(r["method"], r["level"], r["task_type"])].append(int(r["sr"]))
            ia[r["method"]].append((r["ia"] or 0) - (r["ia_undoc"] or 0))
        for r in store.rows({"method": method}, with_trace=True):
            reentered += bool(((r["trace"] or {}).get("root") or {}).get("replans"))
    sr = {k: 100.0 * sum(v) / len(v) for k, v in acc.items()}
    cells = sorted({(lv, tt) for (m, lv, tt) in acc if m == method})
    present = [b for b in BASELINES if any(k[0] == b for k in acc)]
    rows = []
    for lv, tt in cells:
        best = max((sr[(b, lv, tt)] for b in present if (b, lv, tt) in sr), default=None)
        rows.append({"level": lv, "task_type": tt, "closed": sr[(method, lv, tt)],
                     "best_baseline": best,
                     "at_or_above": best is None or sr[(method, lv, tt)] >= best})  # fmt: skip
    levels = sorted({lv for lv, _ in cells})

    def level_sr(m: str, lv: str) -> float | None:
        xs = [x for (mm, ll, _), v in acc.items() if mm == m and ll == lv for x in v]
        return 100.0 * sum(xs) / len(xs) if xs else None

    by_level = {lv: {"closed": level_sr(method, lv),
                     "best_baseline": max((x for b in present
                                           if (x := level_sr(b, lv)) is not None), default=None)}
                for lv in levels}  # fmt: skip
    gap = {
        tt: {"complete": sr.get((method, "complete", tt)), "high": sr.get((method, "high", tt))}
        for _, tt in cells
    }
    return {
        "method": method,
        "baselines": present,
        "cells_at_or_above": sum(r["at_or_above"] for r in rows),
        "cells": len(rows),
        # the partially observable levels' cells (High, Low, Stochastic): the README's "of 12"
        "partial_cells_at_or_above": sum(
            r["at_or_above"] for r in rows if r["level"] != "complete"
        ),
        "partial_cells": sum(r["level"] != "complete" for r in rows),
        "documented_IA": sum(ia[method]),
        "episodes": len(ia[method]),
        "reentered": reentered,
        "by_level": by_level,
        "high_vs_complete": gap,
        "rows": rows,
    }


def print_judgement(j: dict[str, Any]) -> None:
    print(f"{j['method']} ≥ every baseline ({', '.join(j['baselines'])}) in "
          f"{j['cells_at_or_above']} of {j['cells']} level × task-type cells "
          f"({j['partial_cells_at_or_above']} of the {j['partial_cells']} partially observable "
          f"ones); documented IA {j['documented_IA']}; {j['reentered']} of {j['episodes']} "
          "episodes re-entered after a surprise")  # fmt: skip
    for r in j["rows"]:
        mark = "" if r["at_or_above"] else "   ← below"
        print(f"  {r['level']:<10} {r['task_type']:<24} {r['closed']:5.1f} vs best baseline "
              f"{r['best_baseline']:5.1f}{mark}")  # fmt: skip
    for lv, v in j["by_level"].items():
        print(f"  {lv:<10} all task types: {v['closed']:.1f} vs best baseline "
              f"{v['best_baseline']:.1f}")  # fmt: skip
    for tt, v in j["high_vs_complete"].items():
        if v["complete"] is not None and v["high"] is not None:
            print(f"  {tt:<24} High {v['high']:.1f} vs Complete {v['complete']:.1f} "
                  f"(gap {v['complete'] - v['high']:.1f})")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    from nesyro.bench.suite import parse_seeds

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="tabletop")
    p.add_argument("--seeds", default="1000-1009", help="calibration seeds by default")
    p.add_argument("--levels", default=",".join(LEVELS))
    p.add_argument("--variants", default=",".join(VARIANTS))
    p.add_argument("--faults", default="llm", help="the writer's mistake profile")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    p.add_argument("--json", help="write the summary here")
    p.add_argument("--db", help="judge this stored sweep instead of running")
    p.add_argument("--method", default="nesyro-closed", help="the method --db judges")
    a = p.parse_args(argv)
    if a.db:
        j = judge(a.db, a.method)
        print_judgement(j)
        if a.json:
            with open(a.json, "w") as f:
                json.dump(j, f, indent=2)
        return 0
    levels = [x.strip() for x in a.levels.split(",") if x.strip()]
    variants = [x.strip() for x in a.variants.split(",") if x.strip()]
    bad = [x for x in levels if x not in LEVELS] + [x for x in variants if x not in VARIANTS]
    if bad:
        print(f"error: unknown level or variant {bad[0]!r}; levels: {', '.join(LEVELS)}; "
              f"variants: {', '.join(VARIANTS)}", file=sys.stderr)  # fmt: skip
        return 2
    seeds = list(parse_seeds(a.seeds))
    rows = run(a.env, seeds, levels, variants, a.faults, a.workers)
    summary = summarise(rows, variants, levels)
    if a.json:  # first: a table that cannot print loses nothing
        meta = {"env": a.env, "seeds": a.seeds, "faults": a.faults, "levels": levels}
        with open(a.json, "w") as f:
            json.dump({"meta": meta, "variants": summary, "rows": rows}, f, indent=2)
    title = f"{a.env} · --faults {a.faults} · seeds {a.seeds} · SR % (CSC off)"
    Console(width=170).print(table(summary, levels, title))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Mistake profiles: each mistake kind makes the mistake it claims, mistakes persist into repair
rounds under the ``llm`` profile, everything is seeded and order-independent, and a bad
``--faults`` is refused in one line."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import pytest

from nesyro.agent.backends import make_writer
from nesyro.envs.registry import make
from nesyro.envs.symbolic_env import SymbolicEnv
from nesyro.offline.faults import FaultInjector
from nesyro.offline.profiles import (
    LLM,
    LLM_V1,
    MILD,
    NONE,
    PER_CALL,
    PER_WRITE,
    FaultProfile,
    parse_faults,
)
from nesyro.offline.writer import OfflineWriter
from nesyro.policy.parse import PolicyError, parse_policy
from nesyro.policy.writer import WriteRequest
from nesyro.symbolic.atoms import Atom
from nesyro.symbolic.belief import History
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.planner import FastDownward


@pytest.fixture(scope="module")
def offline(planner: FastDownward) -> OfflineWriter:
    return OfflineWriter(planner)


def setup(
    task: str, seed: int = 1, level: str = "complete", scene: str = "tabletop"
) -> tuple[SymbolicEnv, WriteRequest]:
    env = make(scene)
    obs, instruction, _ = env.reset(seed, {"task": task, "level": level})
    belief = History().add(obs).belief()
    return env, WriteRequest(instruction, env.domain, env.objects, belief)  # type: ignore[return-value]


def only(kind: str, rate: float = 1.0, **kw: object) -> FaultProfile:
    """A profile that makes just ``kind`` (the writer still heeds hints, as ``llm`` does)."""
    return FaultProfile(f"only-{kind}", first_only=False, heed_hint=True, **{kind: rate}, **kw)


def calls_of(env: SymbolicEnv, code: str) -> tuple[SkillCall, ...]:
    names = [o.name for o in (*env.domain.constants, *env.objects)]
    return parse_policy(code, env.domain.skill_arities(), names).calls


def goal_of(spec_json: str) -> list[str]:
    return json.loads(spec_json)["goal"]


# -- parsing and naming --------------------------------------------------------------------
def test_parse_faults() -> None:
    assert parse_faults("llm") is LLM and parse_faults("MILD") is MILD
    assert parse_faults("llm-v1") is LLM_V1
    assert parse_faults("none") is NONE and parse_faults(None) is NONE
    assert parse_faults("0.3") == 0.3 and parse_faults(0.0) == 0.0 and parse_faults(1) == 1.0
    assert parse_faults(LLM_V1) is LLM_V1
    for bad in ("x", "1.5", "-0.1", "nan", ""):
        with pytest.raises(ValueError) as e:
            parse_faults(bad)
        assert str(e.value) == (
            f"unknown fault profile {bad!r}; choose none, mild, llm, llm-v1 or a rate in [0, 1]"
        )
        assert "\n" not in str(e.value)


def test_profiles_are_frozen_typed_data() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        LLM_V1.misread_count = 0.5  # type: ignore[misc]
    assert set(LLM_V1.per_call) == set(PER_CALL) and set(LLM_V1.per_write) == set(PER_WRITE)
    assert NONE.is_clean and not LLM_V1.is_clean and not MILD.is_clean
    assert sum(MILD.per_call.values()) < sum(LLM_V1.per_call.values())
    assert "1000..1039" in LLM_V1.doc and "0..9" in LLM_V1.doc
    with pytest.raises(ValueError, match="must be in"):
        FaultProfile("bad", misread_count=1.5)


def test_writer_names_say_the_profile(planner: FastDownward) -> None:
    assert make_writer("offline", planner=planner, fault_rate="llm").name == "offline+llm"
    assert make_writer("offline", planner=planner, fault_rate="mild").name == "offline+mild"
    assert make_writer("offline", planner=planner, fault_rate="none").name == "offline"
    assert make_writer("offline", planner=planner, fault_rate=0.3).name == "offline+faults(0.3)"
    assert make_writer("offline", planner=planner, fault_rate="0.3").name == "offline+faults(0.3)"
    assert make_writer("offline", planner=planner).name == "offline"
    with pytest.raises(ValueError, match="unknown fault profile 'x'"):
        make_writer("offline", planner=planner, fault_rate="x")


def test_bench_refuses_a_bad_profile_in_one_line(tmp_path: Path) -> None:
    import typer
    from typer.testing import CliRunner

    from nesyro.commands.bench import bench_cmd

    app = typer.Typer()
    app.command("bench")(bench_cmd)
    app.command("other")(lambda: None)
    res = CliRunner().invoke(app, ["bench", "--faults", "x", "--db", str(tmp_path / "r.sqlite")])
    assert res.exit_code == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert lines == [
        "error: command line: --faults (run.faults): unknown fault profile 'x'; choose none, "
        "mild, llm, llm-v1 or a rate in [0, 1]"
    ]


# -- each mistake kind ---------------------------------------------------------------------
def test_misread_count_reads_two_as_one(offline: OfflineWriter) -> None:
    env, req = setup("relocation-tomatoes")
    clean = offline.write(req)
    f = FaultInjector(offline, seed=0, profile=only("misread_count"))
    out = f.write(req)
    assert [r.kind for r in f.last_records] == ["misread_count"]
    assert len(goal_of(clean.spec_json)) == 2 and len(goal_of(out.spec_json)) == 1
    placed = [c for c in calls_of(env, out.code) if c.skill == "place"]
    assert len(placed) == 1 and f"at({placed[0].args[0]}, plate)" == goal_of(out.spec_json)[0]
    assert out.code.splitlines()[0] == clean.code.splitlines()[0]  # same instruction comment


def test_misread_category_moves_another_kind_of_item(offline: OfflineWriter) -> None:
    env, req = setup("longhorizon-die")
    f = FaultInjector(offline, seed=0, profile=only("misread_category"))
    out = f.write(req)
    assert [r.kind for r in f.last_records] == ["misread_category"]
    spec = json.loads(out.spec_json)
    cats = {b["category"] for b in spec["bindings"] if b.get("category")}
    assert cats and "die" not in cats
    (moved,) = [c.args[0] for c in calls_of(env, out.code) if c.skill == "put_in"]
    (cat,) = cats
    assert Atom("is_a", (moved, cat)) in req.belief.true  # code agrees with the wrong reading
    assert Atom("is_a", (moved, "die")) not in req.belief.true


def test_misread_target_puts_things_elsewhere(offline: OfflineWriter) -> None:
    _, req = setup("relocation-tomatoes", seed=2)
    f = FaultInjector(offline, seed=0, profile=only("misread_target"))
    out = f.write(req)
    assert [r.kind for r in f.last_records] == ["misread_target"]
    assert goal_of(out.spec_json) and not any("plate" in g for g in goal_of(out.spec_json))
    assert "plate)" not in out.code


def test_overlooked_lock_opens_a_locked_drawer(offline: OfflineWriter) -> None:
    """Overlooking what the observation says about locks: the naive writer takes every drawer
    for unlocked, and over seeds some code opens a drawer the robot knows is locked."""
    profile = only("overlooked_fact", max_per_write=5)
    forced = 0
    for seed in range(8):
        env, req = setup("interaction-one", seed)
        locked = {a.args[0] for a in req.belief.true if a.predicate == "locked"}
        f = FaultInjector(offline, seed=seed, profile=profile)
        out = f.write(req)
        assert "locked" in {r.detail.rsplit(" ", 1)[-1] for r in f.last_records}
        assert not any(c.args[0] in locked for c in calls_of(env, offline.write(req).code))
        forced += any(c.args[0] in locked for c in calls_of(env, out.code))
    assert forced >= 2


def test_overlooked_named_is_a_separate_lower_rate() -> None:
    assert LLM_V1.overlooked_named < LLM_V1.overlooked_fact


def test_hint_heeded_or_ignored(offline: OfflineWriter) -> None:
    env, req = setup("auxiliary-tomatoes")
    heeded = FaultInjector(offline, seed=0, profile=only("misread_count", 0.0)).write(req)
    assert calls_of(env, heeded.code)[0].skill == "turn_on_light"
    f = FaultInjector(offline, seed=0, profile=only("hint_ignored"))
    ignored = f.write(req)
    assert [r.kind for r in f.last_records] == ["hint_ignored"]
    assert "turn_on_light" not in ignored.code and "pick(" in ignored.code
    # no hint, no hint to ignore
    _, plain = setup("relocation-tomatoes")
    g = FaultInjector(offline, seed=0, profile=only("hint_ignored"))
    g.write(plain)
    assert g.last_records == ()


def test_hint_heeded_even_when_the_goal_is_misread(offline: OfflineWriter) -> None:
    env, req = setup("auxiliary-tomatoes")
    f = FaultInjector(offline, seed=0, profile=only("misread_count"))
    out = f.write(req)
    assert [r.kind for r in f.last_records] == ["misread_count"]
    assert calls_of(env, out.code)[0].skill == "turn_on_light"


@pytest.mark.parametrize("seed", range(4))
def test_hallucinated_skill_is_refused_by_the_parser(offline: OfflineWriter, seed: int) -> None:
    env, req = setup("longhorizon-die", seed)
    f = FaultInjector(offline, seed=seed, profile=only("hallucinated_skill", max_per_write=1))
    out = f.write(req)
    (rec,) = f.last_records
    assert rec.kind == "hallucinated_skill"
    fake = rec.detail.split("(")[0]
    assert fake not in env.domain.skill_arities()
    with pytest.raises(PolicyError) as e:
        calls_of(env, out.code)
    assert f"`{fake}` is not a skill" in str(e.value) and "\n" not in str(e.value)
    assert out.spec_json == offline.write(req).spec_json


def test_hallucinated_skills_look_like_llm_ones(offline: OfflineWriter) -> None:
    seen = set()
    for seed in range(24):
        _, req = setup("relocation-tomatoes", seed % 4)
        f = FaultInjector(offline, seed=seed, profile=only("hallucinated_skill", max_per_write=1))
        f.write(req)
        seen |= {r.detail.split("(")[0] for r in f.last_records}
    assert seen & {"grasp", "pick_up", "move_to", "open_gripper", "close_gripper", "put_down"}


@pytest.mark.parametrize(
    ("kind", "check"),
    [
        ("spec_count", lambda clean, out: abs(len(out) - len(clean)) == 1),
        (
            "spec_missing_atom",
            lambda clean, out: len(out) == len(clean) - 1 and set(out) < set(clean),
        ),
        (
            "spec_extra_atom",
            lambda clean, out: len(out) == len(clean) + 1 and set(clean) < set(out),
        ),
    ],
)
def test_spec_slips_leave_the_code_right(offline: OfflineWriter, kind: str, check) -> None:  # type: ignore[no-untyped-def]
    _, req = setup("relocation-tomatoes")
    clean = offline.write(req)
    f = FaultInjector(offline, seed=0, profile=only(kind))
    out = f.write(req)
    assert [r.kind for r in f.last_records] == [kind]
    assert out.code == clean.code
    assert check(goal_of(clean.spec_json), goal_of(out.spec_json))


def test_spec_category_names_another_category(offline: OfflineWriter) -> None:
    _, req = setup("relocation-tomatoes")
    clean = offline.write(req)
    out = FaultInjector(offline, seed=0, profile=only("spec_category")).write(req)
    cats = {b["category"] for b in json.loads(out.spec_json)["bindings"] if b.get("category")}
    assert out.code == clean.code and cats and "tomato" not in cats


@pytest.mark.parametrize("kind", PER_CALL)
def test_per_call_kinds_hit_calls(offline: OfflineWriter, kind: str) -> None:
    _, req = setup("longhorizon-dice", 3)
    clean = offline.write(req)
    f = FaultInjector(offline, seed=5, profile=only(kind))
    out = f.write(req)
    assert f.last_records and {r.kind for r in f.last_records} == {kind}
    assert all(r.call_index >= 0 for r in f.last_records)
    assert len(f.last_records) <= only(kind).max_per_write
    assert out.code != clean.code


def test_per_call_rates_make_long_plans_err_more(offline: OfflineWriter) -> None:
    profile = dataclasses.replace(only("missing_step", 0.15), max_per_write=10)
    hits = {}
    for task in ("interaction-one", "longhorizon-dice"):
        n = 0
        for seed in range(30):
            _, req = setup(task, seed % 5)
            f = FaultInjector(offline, seed=seed, profile=profile)
            f.write(req)
            n += len(f.last_records)
        hits[task] = n
    assert hits["longhorizon-dice"] > 2 * hits["interaction-one"]


# -- repair rounds -------------------------------------------------------------------------
def repair_of(req: WriteRequest, previous: str, feedback: str, attempt: int = 1) -> WriteRequest:
    return dataclasses.replace(req, previous_code=previous, feedback=feedback, attempt=attempt)


def test_a_repair_round_can_keep_a_mistake_under_llm(offline: OfflineWriter) -> None:
    """Find a seeded first write with a mistake; repaired with feedback that does not name it,
    the next answer still contains it (a repair edits the failed code, it does not replan)."""
    clean_writer = FaultInjector(offline, rate=0.0)
    found = None
    for seed in range(60):
        env, req = setup("longhorizon-dice", seed % 10)
        f = FaultInjector(offline, seed=seed, profile=LLM_V1)
        first = f.write(req)
        visible = ("syntax_error", "unknown_object", "hallucinated_skill", "missing_step")
        made = [r for r in f.last_records if r.kind in visible]
        if not made:
            continue
        second = f.write(repair_of(req, first.code, "- order[0]: the drawer must be open first"))
        kept = [r for r in f.last_records if r.kept]
        if any(r.detail == made[0].detail for r in kept):
            found = (env, req, first, second, made[0])
            break
    assert found is not None, "no seed kept a first-round mistake through the repair"
    env, req, first, second, mistake = found
    clean = clean_writer.write(req).code
    assert second.code != clean and second.writer == "offline+llm-v1"
    wrong = set(first.code.splitlines()) - set(clean.splitlines())
    if mistake.kind != "missing_step":  # the broken line itself is still there
        assert wrong and wrong & set(second.code.splitlines())
    else:  # the dropped call is still missing
        assert len(calls_of(env, second.code)) < len(calls_of(env, clean))
    f2 = FaultInjector(offline, seed=0, profile=LLM_V1)
    assert f2.write(req) is not None  # a fresh injector: nothing remembered, nothing kept
    f2.write(repair_of(req, first.code, "- unrelated"))
    assert not any(r.kept for r in f2.last_records)


def test_a_named_mistake_is_fixed_more_often_than_an_unnamed_one(
    offline: OfflineWriter,
) -> None:
    profile = dataclasses.replace(LLM_V1, syntax_error=0.3, max_per_write=1)
    fixed = {"named": 0, "unnamed": 0}
    tried = 0
    for seed in range(40):
        _, req = setup("relocation-tomatoes", seed % 10)
        f = FaultInjector(offline, seed=seed, profile=profile)
        first = f.write(req)
        rec = [r for r in f.last_records if r.kind == "syntax_error"]
        if not rec:
            continue
        tried += 1
        line = next(ln for ln in first.code.splitlines() if ln.count("(") > ln.count(")"))
        lineno = first.code.splitlines().index(line) + 1
        for how, fb in (("named", f"line {lineno}: '(' was never closed"), ("unnamed", "- x")):
            g = FaultInjector(offline, seed=seed, profile=profile)
            g.write(req)
            g.write(repair_of(req, first.code, fb))
            fixed[how] += not any(r.kind == "syntax_error" and r.kept for r in g.last_records)
    assert tried >= 5
    assert fixed["named"] > fixed["unnamed"]


def test_first_only_profiles_repair_cleanly(offline: OfflineWriter) -> None:
    _, req = setup("longhorizon-dice", 2)
    profile = dataclasses.replace(only("missing_step"), first_only=True)
    f = FaultInjector(offline, seed=0, profile=profile)
    first = f.write(req)
    assert f.last_records
    again = f.write(repair_of(req, first.code, "- call 1 needs drawer_open(drawer_top)"))
    assert again.code == offline.write(req).code and f.last_records == ()


def test_frozen_calls_are_never_touched_in_any_round(offline: OfflineWriter) -> None:
    env, req = setup("longhorizon-dice", 1)
    clean = calls_of(env, offline.write(req).code)
    frozen_req = dataclasses.replace(req, frozen=clean[:2])
    hot = FaultProfile(
        "hot",
        first_only=False,
        heed_hint=True,
        **{k: 0.5 for k in (*PER_CALL, *PER_WRITE)},  # type: ignore[arg-type]
        fix_named=0.2,
        fix_unnamed=0.2,
        repair_new=1.0,
    )
    want = [c.to_code() for c in clean[:2]]
    for seed in range(6):
        f = FaultInjector(offline, seed=seed, profile=hot)
        out = f.write(frozen_req)
        for attempt in (1, 2):
            lines = [ln for ln in out.code.splitlines() if not ln.startswith("#")]
            assert lines[:2] == want, (seed, attempt)
            out = f.write(repair_of(frozen_req, out.code, "- call 2 is invalid", attempt))


# -- determinism ---------------------------------------------------------------------------
def test_deterministic_and_independent_of_call_order(offline: OfflineWriter) -> None:
    requests = [
        setup(t, s)[1] for t in ("relocation-tomatoes", "longhorizon-dice") for s in range(4)
    ]
    one = FaultInjector(offline, seed=3, profile=LLM_V1)
    forward = [(r.code, r.spec_json) for r in map(one.write, requests)]
    other = FaultInjector(offline, seed=3, profile=LLM_V1)
    backward = [(o.code, o.spec_json) for o in map(other.write, reversed(requests))][::-1]
    assert forward == backward
    hot = dataclasses.replace(LLM_V1, overlooked_fact=0.6, misread_count=0.3, missing_step=0.2)
    a = [FaultInjector(offline, seed=1, profile=hot).write(r).code for r in requests]
    b = [FaultInjector(offline, seed=2, profile=hot).write(r).code for r in requests]
    assert a != b


def test_bench_script_runs_on_a_seed(tmp_path: Path) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import bench_writer_profile as bwp

    assert bwp.parse_seeds("0-2,7") == [0, 1, 2, 7]
    out = tmp_path / "r.json"
    assert bwp.main(["--seeds", "1000", "--workers", "1", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["writer"] == "offline+llm"
    assert set(data["sets"]["1000"]["by_type"]) == {
        "Object Relocation",
        "Object Interaction",
        "Auxiliary Manipulation",
        "Long-Horizon",
    }
    assert bwp.main(["--profile", "x"]) == 2

"""Mistake kinds on every write path (issue 20, part 1): each makes its mistake at rate 1 and
none at rate 0, on requests real episodes send; none/mild/llm leave them all at 0; and no rate
is looked up by the method that asks — identical requests get identical answers whichever
method sent them, and no code in nesyro/offline reads a method."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import json
import re
import sys
from collections.abc import Sequence
from pathlib import Path

import pytest

import nesyro.offline
import nesyro.policy.critic
from nesyro.agent.backends import make_writer
from nesyro.agent.baselines import AutoGen
from nesyro.agent.build import make_agent
from nesyro.agent.methods import METHODS
from nesyro.envs.registry import make
from nesyro.offline import mistakes as mk
from nesyro.offline.faults import FaultInjector, FaultyCritic
from nesyro.offline.profiles import (
    FIT,
    LLM,
    LLM_V1,
    MILD,
    NONE,
    PATH_KINDS,
    PER_CALL,
    PER_WRITE,
    PROFILES,
    FaultProfile,
    parse_faults,
)
from nesyro.offline.writer import OfflineWriter
from nesyro.policy.critic import ReviewRequest, SymbolicCritic, critic_for
from nesyro.policy.parse import PolicyError, parse_policy
from nesyro.policy.writer import WriteRequest, WriteResult
from nesyro.symbolic.belief import Truth
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.planner import FastDownward

SIX = ("cap", "lemur", "codesift", "llm-planner", "autogen", "nesyro-no-csc")


@pytest.fixture(scope="module")
def offline(planner: FastDownward) -> OfflineWriter:
    return OfflineWriter(planner)


class Recorder:
    """Passes writes through ``writer`` and keeps each request and answer. It is a wrapper in
    the chain (``.writer``), so a critic is still wrapped by the injector inside."""

    name = "recorder"

    def __init__(self, writer: object) -> None:
        self.writer = writer
        self.log: list[tuple[WriteRequest, WriteResult]] = []

    def write(self, request: WriteRequest) -> WriteResult:
        out = self.writer.write(request)  # type: ignore[attr-defined]
        self.log.append((request, out))
        return out


def episode_log(
    planner: FastDownward, writer: object, method: str, task: str, level: str, seed: int
) -> list[tuple[WriteRequest, WriteResult]]:
    rec = Recorder(writer)
    agent = make_agent(method, writer=rec, planner=planner, csc=None)  # type: ignore[arg-type]
    trace = agent.run(make("tabletop"), task, level, seed)
    assert trace.status == "ok", trace.error
    return rec.log


def only(kind: str, rate: float = 1.0, **kw: object) -> FaultProfile:
    """A profile that makes just ``kind`` (hints heeded, every round, as ``llm`` does)."""
    return FaultProfile(f"only-{kind}", first_only=False, heed_hint=True, **{kind: rate}, **kw)


def calls(request: WriteRequest, code: str) -> tuple[SkillCall, ...]:
    names = [o.name for o in (*request.domain.constants, *request.objects)]
    parsed = parse_policy(code, request.domain.skill_arities(), names).calls
    return tuple(SkillCall(c.skill, c.args) for c in parsed)


@pytest.fixture(scope="module")
def replans(offline: OfflineWriter, planner: FastDownward) -> list[list[WriteRequest]]:
    """LLM-Planner's requests in episodes that re-planned after a failed action (at Low: a
    drawer whose lock it did not see), clean writer."""
    found = []
    for task in ("interaction-one", "auxiliary-drawer", "longhorizon-die"):
        for seed in range(1000, 1006):
            reqs = [r for r, _ in episode_log(planner, offline, "llm-planner", task, "low", seed)]
            if len(reqs) >= 2 and mk.feedback_kind(reqs[1].feedback) == "execution":
                found.append(reqs)
    assert len(found) >= 3
    return found


def first_write(planner: FastDownward, offline: OfflineWriter, task: str, level: str, seed: int):
    return episode_log(planner, offline, "cap", task, level, seed)[0][0]


# -- the profiles ------------------------------------------------------------------------
def test_shipped_profiles_leave_the_path_kinds_at_zero(planner: FastDownward) -> None:
    for p in (NONE, MILD, LLM_V1):
        assert not any(p.per_path.values()), p.name
    assert set(LLM.per_path) == set(PATH_KINDS) and all(LLM.per_path.values())
    assert parse_faults("llm-v1") is LLM_V1 is PROFILES["llm-v1"]
    assert parse_faults("llm") is LLM is PROFILES["llm"]
    assert "1000..1039" in LLM.doc and "5000..5009" in LLM.doc and "--report" in LLM.doc
    assert {k: LLM.rate(k) for k in (*PER_CALL, *PER_WRITE)} == {
        k: LLM_V1.rate(k) for k in (*PER_CALL, *PER_WRITE)
    }
    assert {k: LLM.rate(k) for k in PATH_KINDS} == {k: FIT[k] for k in PATH_KINDS}
    assert LLM.unobserved_scale == FIT["unobserved_scale"] and not LLM_V1.unobserved_scale
    assert make_writer("offline", planner=planner, fault_rate="llm").name == "offline+llm"
    with pytest.raises(ValueError, match="must be in"):
        FaultProfile("bad", partial_fix=1.5)


def test_a_path_kind_that_cannot_apply_changes_nothing(
    offline: OfflineWriter, planner: FastDownward
) -> None:
    """Each path kind has a draw of its own: where its path is not taken (a first write at
    Complete: no failure, nothing inherited, nothing unobserved), llm plus that kind at rate 1
    writes exactly what llm writes."""
    reqs = [
        first_write(planner, offline, t, "complete", s)
        for t in ("relocation-tomatoes", "longhorizon-dice")
        for s in (1000, 1001)
    ]
    want = [FaultInjector(offline, seed=7, profile=LLM_V1).write(r).code for r in reqs]
    for kind in PATH_KINDS:
        if kind == "instruction_over_observation":  # reads what is observed: applies here
            continue
        hot = dataclasses.replace(LLM_V1, **{kind: 1.0})
        got = [FaultInjector(offline, seed=7, profile=hot).write(r).code for r in reqs]
        assert got == want, kind


# -- re-planning after a failed action ----------------------------------------------------
def _replan(offline: OfflineWriter, reqs: Sequence[WriteRequest], profile: FaultProfile):
    f = FaultInjector(offline, seed=0, profile=profile)
    f.write(reqs[0])
    out = f.write(reqs[1])
    return f, out, calls(reqs[1], out.code)


def test_feedback_ignored_replans_into_the_same_failure(
    offline: OfflineWriter, replans: list[list[WriteRequest]]
) -> None:
    hit = 0
    for reqs in replans:
        failed = mk.failed_call(reqs[1])
        assert failed is not None
        f, _, new = _replan(offline, reqs, only("feedback_ignored"))
        assert [r.kind for r in f.last_records] == ["feedback_ignored"]
        hit += failed in new
        _, _, clean = _replan(offline, reqs, only("feedback_ignored", 0.0))
        assert failed not in clean  # the stand-in alone re-plans around the failure
    assert hit >= len(replans) - 1  # the revealed lock forgotten: the same drawer again


def test_repeat_failed_call_puts_it_back_first(
    offline: OfflineWriter, replans: list[list[WriteRequest]]
) -> None:
    for reqs in replans:
        n = len(reqs[1].frozen)
        failed = mk.failed_call(reqs[1])
        f, _, new = _replan(offline, reqs, only("repeat_failed_call"))
        assert new[n] == failed and [r.kind for r in f.last_records] == ["repeat_failed_call"]
        _, _, clean = _replan(offline, reqs, only("repeat_failed_call", 0.0))
        assert clean[n : n + 1] != (failed,)


def test_forgot_executed_reruns_an_executed_call(
    offline: OfflineWriter, replans: list[list[WriteRequest]]
) -> None:
    with_history = [r for r in replans if r[1].frozen]
    assert with_history, "no re-plan with an executed prefix"
    for reqs in with_history:
        frozen = tuple(SkillCall(c.skill, c.args) for c in reqs[1].frozen)
        _, _, new = _replan(offline, reqs, only("forgot_executed"))
        assert new[len(frozen)] in frozen
        _, _, clean = _replan(offline, reqs, only("forgot_executed", 0.0))
        assert clean[len(frozen)] not in frozen
    f = FaultInjector(offline, seed=0, profile=only("forgot_executed"))
    for reqs in (r for r in replans if not r[1].frozen):  # nothing executed, nothing to forget
        f.write(reqs[0])
        f.write(reqs[1])
        assert f.last_records == ()


def test_invented_object_names_a_thing_not_in_the_scene(
    offline: OfflineWriter, replans: list[list[WriteRequest]]
) -> None:
    for reqs in replans:
        f = FaultInjector(offline, seed=0, profile=only("invented_object"))
        f.write(reqs[0])
        out = f.write(reqs[1])
        with pytest.raises(PolicyError, match="unknown object"):
            calls(reqs[1], out.code)
        _, out0, _ = _replan(offline, reqs, only("invented_object", 0.0))
        calls(reqs[1], out0.code)  # parses


def test_replan_kinds_need_an_execution_failure(
    offline: OfflineWriter, replans: list[list[WriteRequest]]
) -> None:
    """The same kinds at rate 1 on a verifier's or a critic's feedback: nothing (the kind of
    feedback is read off its text)."""
    reqs = replans[0]
    hot = FaultProfile(
        "replan-hot",
        first_only=False,
        heed_hint=True,
        **dict.fromkeys(("feedback_ignored", "repeat_failed_call", "invented_object"), 1.0),  # type: ignore[arg-type]
    )
    for fb in ("- goal: at(x, plate) is not reached", "step 0 open_drawer(d) needs x"):
        f = FaultInjector(offline, seed=0, profile=hot)
        first = f.write(reqs[0])
        f.write(dataclasses.replace(reqs[1], feedback=fb, previous_code=first.code))
        assert f.last_records == ()
    assert mk.feedback_kind("- a\n- b") == "verification"
    assert mk.feedback_kind("executing pick(a, b) failed: no") == "execution"
    assert mk.feedback_kind("") == "none" and mk.feedback_kind("line 2: x") == "other"


# -- initial code under partial observability --------------------------------------------
def test_assumed_unobserved_picks_the_unchecked_look_alike(
    offline: OfflineWriter, planner: FastDownward
) -> None:
    hits = 0
    for task in ("relocation-tomatoes", "interaction-one", "longhorizon-die"):
        for seed in range(1000, 1004):
            req = first_write(planner, offline, task, "low", seed)
            clean = offline.write(req)
            f = FaultInjector(offline, seed=0, profile=only("assumed_unobserved"))
            out = f.write(req)
            unknown = req.belief.unknown(req.domain.universe(req.objects))
            unseen = {x for a in unknown for x in a.args}
            if not f.last_records:
                assert out.code == clean.code
                continue
            hits += 1
            (rec,) = f.last_records
            old, new = rec.detail.split(",")[0].split(" -> ")
            assert rec.kind == "assumed_unobserved" and old in clean.code
            assert new in unseen and new not in clean.code and new in out.code
            in_code = set(re.findall(r"\w+", out.code))
            in_goal = set(re.findall(r"\w+", " ".join(json.loads(out.spec_json)["goal"])))
            objects = {o.name for o in req.objects}
            assert new in in_goal and in_goal & objects <= in_code  # T_spec and code agree
            g = FaultInjector(offline, seed=0, profile=only("assumed_unobserved", 0.0))
            assert g.write(req).code == clean.code
    assert hits >= 3
    # at Complete nothing is unobserved: nothing to assume
    req = first_write(planner, offline, "relocation-tomatoes", "complete", 1000)
    f = FaultInjector(offline, seed=0, profile=only("assumed_unobserved"))
    f.write(req)
    assert f.last_records == ()


def test_instruction_over_observation_opens_a_drawer_seen_locked(
    offline: OfflineWriter, planner: FastDownward
) -> None:
    forced = 0
    for seed in range(1000, 1008):
        req = first_write(planner, offline, "interaction-one", "complete", seed)
        locked = {a.args[0] for a in req.belief.true if a.predicate == "locked"}
        f = FaultInjector(offline, seed=0, profile=only("instruction_over_observation"))
        out = f.write(req)
        if locked:
            assert [r.kind for r in f.last_records] == ["instruction_over_observation"]
        forced += any(c.args[0] in locked for c in calls(req, out.code))
        g = FaultInjector(offline, seed=0, profile=only("instruction_over_observation", 0.0))
        assert not any(c.args[0] in locked for c in calls(req, g.write(req).code))
    assert forced >= 2


def test_instruction_over_observation_never_disregards_a_fact_the_feedback_names(
    offline: OfflineWriter, planner: FastDownward
) -> None:
    """Whether a repair mends a named misreading is ``fix_named``'s draw; a fresh draw of the
    same kind must not disregard the fact again (fails if the feedback is not read)."""
    checked = 0
    for seed in range(1000, 1008):
        req = first_write(planner, offline, "interaction-one", "complete", seed)
        locked = sorted(a for a in req.belief.true if a.predicate == "locked")
        if not locked:
            continue
        said = "- the belief says " + ", ".join(map(str, locked))
        named = dataclasses.replace(req, feedback=said)
        assert mk.new_instruction_over_observation(req) is not None
        m = mk.new_instruction_over_observation(named)
        assert m is None or not {str(a) for a in locked} & set(m.marks)
        f = FaultInjector(offline, seed=0, profile=only("instruction_over_observation"))
        out = f.write(named)
        assert not any(c.args[0] in {a.args[0] for a in locked} for c in calls(named, out.code))
        checked += 1
    assert checked >= 2


# -- repair ------------------------------------------------------------------------------
def _two_slips(offline: OfflineWriter, planner: FastDownward, **kw: float):
    req = first_write(planner, offline, "longhorizon-dice", "complete", 1003)
    profile = FaultProfile(
        "repair",
        unknown_object=1.0,
        fix_named=1.0,
        fix_unnamed=1.0,
        repair_new=0.0,
        first_only=False,
        heed_hint=True,
        **kw,  # type: ignore[arg-type]
    )
    return req, FaultInjector(offline, seed=0, profile=profile)


@pytest.mark.parametrize("rate", [1.0, 0.0])
def test_partial_fix_fixes_only_the_first_named(
    offline: OfflineWriter, planner: FastDownward, rate: float
) -> None:
    req, f = _two_slips(offline, planner, partial_fix=rate, max_per_write=2)
    first = f.write(req)
    made = list(f.last_records)
    assert [r.kind for r in made] == ["unknown_object"] * 2
    feedback = "\n".join(f"- {r.detail}" for r in made)  # a verifier names both
    f.write(dataclasses.replace(req, attempt=1, previous_code=first.code, feedback=feedback))
    kept = [r for r in f.last_records if r.kept]
    if rate:
        assert [r.detail for r in kept] == [made[1].detail]
        assert "partial_fix" in {r.kind for r in f.last_records}
    else:
        assert kept == [] and f.last_records == ()


@pytest.mark.parametrize("rate", [1.0, 0.0])
def test_fix_breaks_other_slips_elsewhere(
    offline: OfflineWriter, planner: FastDownward, rate: float
) -> None:
    req, f = _two_slips(offline, planner, fix_breaks_other=rate, max_per_write=1)
    first = f.write(req)
    (made,) = f.last_records
    repair = dataclasses.replace(
        req, attempt=1, previous_code=first.code, feedback=f"- {made.detail}"
    )
    out = f.write(repair)
    clean = offline.write(repair).code
    if rate:
        (rec,) = f.last_records
        assert rec.kind == "fix_breaks_other" and not rec.kept
        assert out.code != clean and made.detail.split(" names ")[0] not in rec.detail
    else:
        assert f.last_records == () and out.code == clean


# -- critique ----------------------------------------------------------------------------
def _review(req: WriteRequest, plan: Sequence[SkillCall]) -> ReviewRequest:
    return ReviewRequest(req.instruction, req.domain, req.objects, req.belief, tuple(plan))


def test_critic_misses_and_false_alarms(offline: OfflineWriter, planner: FastDownward) -> None:
    reqs = [
        first_write(planner, offline, "interaction-one", "complete", s) for s in range(1000, 1006)
    ]
    req = next(r for r in reqs if any(a.predicate == "locked" for a in r.belief.true))
    locked = next(a.args[0] for a in req.belief.true if a.predicate == "locked")
    wrong = _review(req, (SkillCall("open_drawer", (locked,)),))
    right = _review(req, calls(req, offline.write(req).code))
    base = SymbolicCritic()
    assert base.review(wrong) and not base.review(right)
    for rate in (1.0, 0.0):
        misses = FaultInjector(offline, profile=only("critic_misses", rate)).wrap_critic(base)
        alarms = FaultInjector(offline, profile=only("critic_false_alarm", rate)).wrap_critic(base)
        assert bool(misses.review(wrong)) is (rate == 0.0)
        assert misses.review(right) == ""
        assert bool(alarms.review(right)) is (rate == 1.0)
        assert alarms.review(wrong) == base.review(wrong)
    alarm = FaultyCritic(base, only("critic_false_alarm"))
    assert "does not show" in alarm.review(right) and alarm.last_records[0].kind == (
        "critic_false_alarm"
    )
    # rates at 0: the critic is the symbolic one itself
    assert FaultInjector(offline, profile=LLM_V1).wrap_critic(base) is base


def test_autogen_reviews_with_the_writers_critic(
    offline: OfflineWriter, planner: FastDownward
) -> None:
    inj = FaultInjector(offline, seed=0, profile=only("critic_false_alarm"))
    assert isinstance(critic_for(Recorder(inj), AutoGen.critic), FaultyCritic)
    assert critic_for(offline, AutoGen.critic) is AutoGen.critic
    alarmed = make_agent("autogen", writer=inj, planner=planner, csc=None)
    tr = alarmed.run(make("tabletop"), "relocation-trash", "complete", 0)
    assert not tr.root.rounds[0].ok and "does not show" in tr.root.rounds[0].feedback
    calm = FaultInjector(offline, seed=0, profile=only("critic_false_alarm", 0.0))
    tr = make_agent("autogen", writer=calm, planner=planner, csc=None).run(
        make("tabletop"), "relocation-trash", "complete", 0
    )
    assert tr.root.rounds[0].ok


# -- no rate by method -------------------------------------------------------------------
HOT = dataclasses.replace(LLM, name="hot", **dict.fromkeys(PATH_KINDS, 0.5))


@pytest.mark.parametrize(
    ("task", "level", "seed"), [("interaction-one", "low", 1000), ("longhorizon-die", "high", 1002)]
)
def test_identical_requests_get_identical_answers_whichever_method_asks(
    offline: OfflineWriter, planner: FastDownward, task: str, level: str, seed: int
) -> None:
    """Run the six methods through one hot profile; replaying each method's requests into a
    fresh injector (outside any episode) gives exactly the answers the method got, and two
    methods that sent an identical request got an identical answer."""
    firsts: dict[str, tuple[WriteRequest, WriteResult]] = {}
    for method in SIX:
        writer = FaultInjector(offline, seed=3, profile=HOT)
        log = episode_log(planner, writer, method, task, level, seed)
        fresh = FaultInjector(offline, seed=3, profile=HOT)
        for request, got in log:
            again = fresh.write(request)
            assert (again.code, again.spec_json) == (got.code, got.spec_json), method
        firsts[method] = log[0]
    shared = 0
    for a in SIX:
        for b in SIX:
            if a < b and firsts[a][0] == firsts[b][0]:
                shared += 1
                assert firsts[a][1].code == firsts[b][1].code, (a, b)
                assert firsts[a][1].spec_json == firsts[b][1].spec_json, (a, b)
    assert shared >= 3  # CaP, CodeSift, LLM-Planner and AutoGen send the same first request


_IDS = {m.id for m in METHODS} | {a for m in METHODS for a in m.aliases}
_NAMES = _IDS | {m.paper_name.lower() for m in METHODS}


def method_references(source: str) -> list[str]:
    """What in ``source`` (docstrings aside) could key a rate by method: an identifier or a
    string that says "method", a method's id or paper name as a string, an import of the
    agent (where methods live) or the benchmark."""
    tree = ast.parse(source)
    docs = {
        id(n.body[0].value)  # type: ignore[attr-defined]
        for n in ast.walk(tree)
        if isinstance(n, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
        and n.body
        and isinstance(n.body[0], ast.Expr)
        and isinstance(n.body[0].value, ast.Constant)
    }
    out: list[str] = []
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Name):
            names = [node.id]
        elif isinstance(node, ast.Attribute):
            names = [node.attr]
        elif isinstance(node, ast.arg | ast.keyword):
            names = [node.arg or ""]
        elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names = [node.name]
        elif isinstance(node, ast.Import | ast.ImportFrom):
            mods = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
            )
            out += [m for m in mods if m.startswith(("nesyro.agent", "nesyro.bench"))]
        out += [
            n for n in names if "method" in n.lower() and n not in ("staticmethod", "classmethod")
        ]
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            text = node.value.strip().lower()
            if text in _NAMES or re.search(r"\bmethods?\b", text):
                out.append(repr(node.value))
    return out


def test_the_method_check_catches_a_rate_by_method() -> None:
    assert method_references("def f(p, request):\n    return p.rate(request.method)\n")
    assert method_references("RATES = {'llm-planner': 0.3}\n")
    assert method_references("from nesyro.agent.methods import METHODS\n")
    assert not method_references('"""Which method asks does not matter."""\nx = staticmethod\n')


OFFLINE_SOURCES = [
    *sorted(Path(nesyro.offline.__file__).parent.glob("*.py")),
    Path(nesyro.policy.critic.__file__),
]


@pytest.mark.parametrize("path", OFFLINE_SOURCES, ids=lambda p: p.name)
def test_no_offline_code_reads_a_method(path: Path) -> None:
    assert method_references(path.read_text(encoding="utf-8")) == []


def test_no_rate_is_keyed_by_a_method() -> None:
    """A profile's fields, the requests' fields and ``rate``'s one parameter: nothing to key a
    rate by but the mistake's kind."""
    fields = [f.name for f in dataclasses.fields(FaultProfile)]
    for m in _IDS:
        key = m.replace("-", "_")
        assert not [f for f in fields if key in f.split("_") or key == f or key in f], m
    assert not [f for f in fields if "method" in f]
    for cls in (WriteRequest, ReviewRequest):
        assert not [f.name for f in dataclasses.fields(cls) if "method" in f.name]
    assert list(inspect.signature(FaultProfile.rate).parameters) == ["self", "kind"]
    for kind in PATH_KINDS:
        assert LLM.rate(kind) == getattr(LLM, kind)


# -- the bench script ----------------------------------------------------------------------
def test_bench_script_compares_methods_and_levels(tmp_path: Path) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import bench_writer_profile as bwp

    out = tmp_path / "r.json"
    args = ["--methods", "llm-planner,nesyro-no-csc", "--levels", "low", "--seeds", "1000"]
    assert bwp.main([*args, "--workers", "1", "--profile", "llm", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["writer"] == "offline+llm" and data["methods"] == [
        "llm-planner",
        "nesyro-no-csc",
    ]
    cells = data["sets"]["1000"]["cells"]
    assert cells["nesyro-no-csc"]["paper_row"] == "NeSyRo"
    assert cells["nesyro-no-csc"]["label"] == "NeSyRo (ours without CSC)"
    low = cells["llm-planner"]["levels"]["low"]
    assert set(low["by_type"]) == {
        "Object Relocation",
        "Object Interaction",
        "Auxiliary Manipulation",
        "Long-Horizon",
    }
    reloc = low["by_type"]["Object Relocation"]
    assert reloc["paper_SR"] == 50.0 and reloc["abs_error"] == abs(reloc["SR"] - 50.0)
    errs = [c["abs_error"] for c in low["by_type"].values()]
    assert low["mae"] == pytest.approx(sum(errs) / len(errs))
    assert bwp.main(["--methods", "x"]) == 2 and bwp.main(["--levels", "medium"]) == 2
    assert bwp.parse_list("all", bwp.PAPER_METHODS, "m") == list(SIX)


def test_truth_is_what_feedback_ignored_restores() -> None:
    """``set_values`` puts atoms back as they were: known, unknown, or false by closure."""
    from nesyro.symbolic.atoms import Atom
    from nesyro.symbolic.belief import Belief

    a, b = Atom("locked", ("d1",)), Atom("broken", ("d1",))
    now = Belief(frozenset({a, b}), frozenset(), frozenset({"broken"}))
    back = mk.set_values(now, [(a, Truth.UNKNOWN), (b, Truth.FALSE)])
    assert back.value(a) is Truth.UNKNOWN and back.value(b) is Truth.FALSE


# -- what partial observability does to every reading, and correlated re-plans ------------
def test_unobserved_scale_raises_acting_on_the_words_only_where_the_task_is_unknown(
    offline: OfflineWriter, planner: FastDownward
) -> None:
    """``unobserved_scale`` multiplies ``instruction_over_observation``'s rate by ``1 + scale``
    where an object the instruction picks out is unobserved, and no other rate: nothing changes
    at Complete; at Low the same small rate is taken far more often, while a T_spec slip's rate
    (not scaled) is drawn as before."""
    base = only("instruction_over_observation", 0.04, spec_missing_atom=0.3)
    scaled = dataclasses.replace(base, name="scaled", unobserved_scale=20.0)
    for seed in range(1000, 1004):
        req = first_write(planner, offline, "interaction-one", "complete", seed)
        assert mk.unobserved_objects(req) == 0
        a = FaultInjector(offline, seed=seed, profile=base)
        b = FaultInjector(offline, seed=seed, profile=scaled)
        assert a.write(req).code == b.write(req).code
    hits = {"base": 0, "scaled": 0}
    spec = {"base": 0, "scaled": 0}
    n = 0
    for task in ("interaction-one", "interaction-two", "auxiliary-drawer"):
        for seed in range(1000, 1008):
            req = first_write(planner, offline, task, "low", seed)
            if not mk.unobserved_objects(req) or mk.new_instruction_over_observation(req) is None:
                continue
            n += 1
            for name, prof in (("base", base), ("scaled", scaled)):
                f = FaultInjector(offline, seed=seed, profile=prof)
                f.write(req)
                kinds = {r.kind for r in f.last_records}
                hits[name] += "instruction_over_observation" in kinds
                spec[name] += "spec_missing_atom" in kinds
    assert n >= 6
    assert hits["scaled"] >= n // 2 and hits["base"] <= 3  # 0.84 vs 0.04 a write
    assert spec["scaled"] == spec["base"]
    with pytest.raises(ValueError, match="unobserved_scale must be in"):
        dataclasses.replace(base, unobserved_scale=21.0)


def test_unobserved_objects_counts_only_the_objects_the_instruction_picks_out(
    offline: OfflineWriter, planner: FastDownward
) -> None:
    """Unknowns about objects the task does not touch leave the writer sure of its scene: with
    every hidden fact about the instruction's objects answered, the count is 0, however much
    else is unknown; forgetting one of them makes it 1."""
    from nesyro.symbolic.atoms import Atom
    from nesyro.symbolic.belief import Truth

    def split(req: WriteRequest) -> tuple[list[Atom], list[Atom]]:
        objs = set(mk.instruction_objects(req))
        unknown = req.belief.unknown(req.domain.universe(req.objects))
        hidden = {p.name for p in req.domain.predicates if p.hidden}
        theirs = [a for a in unknown if a.predicate in hidden and set(a.args) & objs]
        others = [a for a in unknown if a.predicate in hidden and not set(a.args) & objs]
        return theirs, others

    found = (
        (req, *split(req))
        for task in ("relocation-tomatoes", "longhorizon-die", "auxiliary-drawer")
        for seed in range(1000, 1006)
        for req in [first_write(planner, offline, task, "high", seed)]
    )
    req, theirs, _ = next(f for f in found if f[1] and f[2])
    assert mk.unobserved_objects(req) >= 1
    answered = mk.set_values(req.belief, [(a, Truth.FALSE) for a in theirs])
    assert mk.unobserved_objects(dataclasses.replace(req, belief=answered)) == 0
    one = mk.set_values(answered, [(theirs[0], Truth.UNKNOWN)])
    assert mk.unobserved_objects(dataclasses.replace(req, belief=one)) == 1


def test_feedback_ignored_is_drawn_once_per_failure(
    offline: OfflineWriter, replans: list[list[WriteRequest]]
) -> None:
    """Shown the same failure of the same plan again (a later attempt), a writer that missed
    the lesson misses it again; another kind is drawn afresh per attempt."""
    prof = only("feedback_ignored", 0.5)
    outcomes = []
    for reqs in replans:
        req = reqs[1]
        again = dataclasses.replace(req, attempt=req.attempt + 1)
        f = FaultInjector(offline, seed=3, profile=prof)
        g = FaultInjector(offline, seed=3, profile=prof)
        f.write(req)
        g.write(again)
        first, second = [r.kind for r in f.last_records], [r.kind for r in g.last_records]
        assert ("feedback_ignored" in first) == ("feedback_ignored" in second)
        outcomes.append("feedback_ignored" in first)
        inj = FaultInjector(offline, seed=3, profile=prof)
        assert inj._path_rng(req, "feedback_ignored").random() == (
            inj._path_rng(again, "feedback_ignored").random()
        )
        assert inj._path_rng(req, "repeat_failed_call").random() != (
            inj._path_rng(again, "repeat_failed_call").random()
        )
    assert len(outcomes) >= 3


def test_bench_script_set_overrides_a_rate() -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import bench_writer_profile as bwp

    p = bwp.with_overrides("llm", ["feedback_ignored=0.7", "unobserved_scale=4", "max_per_write=2"])
    assert p.feedback_ignored == 0.7 and p.unobserved_scale == 4.0 and p.max_per_write == 2
    assert p.name.startswith("llm[") and p.misread_count == LLM_V1.misread_count
    assert bwp.with_overrides("llm", None) == "llm"
    for bad in (["nope=1"], ["feedback_ignored"], ["feedback_ignored=x"], ["name=y"]):
        with pytest.raises(ValueError, match="--set"):
            bwp.with_overrides("llm", bad)
    with pytest.raises(ValueError, match="needs a named profile"):
        bwp.with_overrides("0.3", ["feedback_ignored=0.1"])
    with pytest.raises(ValueError, match="must be in"):
        bwp.with_overrides("llm", ["feedback_ignored=1.5"])


def test_assumed_unobserved_never_swaps_an_object_the_request_names(
    offline: OfflineWriter, planner: FastDownward
) -> None:
    """A probe asks about one object by name ("find out whether locked(drawer_top)"): it is not
    interchangeable, so the probe is never rewritten to look at a look-alike instead (the first
    fit's probes did, and NeSyRo at High fell from 85 % to 12 %)."""
    probes = [
        r
        for task in ("interaction-one", "auxiliary-drawer", "relocation-tomatoes")
        for seed in range(1000, 1003)
        for r, _ in episode_log(planner, offline, "nesyro-no-csc", task, "high", seed)
        if r.probe
    ]
    assert len(probes) >= 3
    for req in probes:
        f = FaultInjector(offline, seed=0, profile=only("assumed_unobserved"))
        out = f.write(req)
        assert "assumed_unobserved" not in [r.kind for r in f.last_records]
        assert out.code == offline.write(req).code


def test_feedback_ignored_leaves_the_mistake_it_names_unmended(
    offline: OfflineWriter, replans: list[list[WriteRequest]]
) -> None:
    """An overlooked lock, named by the failure ("... locked ..."), is mended at ``fix_named``
    by a writer that reads the feedback, and only at ``fix_unnamed`` by one that ignores it."""
    named = [reqs for reqs in replans if "locked" in reqs[1].feedback.lower()]
    assert named, "no re-plan after a lock failure"
    for reqs in named:
        for rate, kept in ((1.0, True), (0.0, False)):
            f = FaultInjector(
                offline,
                seed=0,
                profile=only("feedback_ignored", rate, fix_named=1.0, fix_unnamed=0.0),
            )
            f._memo[reqs[1].previous_code] = (mk.overlooked("locked"),)
            f.write(reqs[1])
            assert ("overlooked_fact" in [r.kind for r in f.last_records]) is kept, rate

"""The closed loop (issue 21) on real episodes (offline writer, real Fast Downward, real Z3; CSC
off): each mechanism changes a decision when it is on, and none when it is forced off."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import pytest

from nesyro.agent.build import make_agent
from nesyro.agent.closed_loop import (
    ClosedLoopConfig,
    ClosedLoopNeSyRo,
    core,
    spec_at_fault,
    surprise_of,
)
from nesyro.agent.pipeline import NeSyRo, NeSyRoConfig
from nesyro.agent.trace import EpisodeTrace, ExecutedStep, PolicyNode, PolicyStatus
from nesyro.envs.registry import make
from nesyro.offline.writer import OfflineWriter
from nesyro.policy.writer import WriteRequest, WriteResult
from nesyro.symbolic.atoms import Atom
from nesyro.symbolic.belief import Belief
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.planner import FastDownward

NO_CSC = NeSyRoConfig(use_csc=False)


@pytest.fixture(scope="module")
def fd() -> FastDownward:
    return FastDownward(timeout_s=60.0)


def closed(writer: object, fd: FastDownward, **switches: object) -> ClosedLoopNeSyRo:
    return ClosedLoopNeSyRo(
        writer,  # type: ignore[arg-type]
        fd,
        None,
        NO_CSC,
        closed=ClosedLoopConfig(**switches),  # type: ignore[arg-type]
    )


def main_nodes(trace: EpisodeTrace) -> Iterator[PolicyNode]:
    node = trace.root
    assert node is not None
    yield node
    for r in node.replans:
        yield r.policy


# -- what a surprise is --------------------------------------------------------------------
def test_a_surprise_is_a_failure_a_contradiction_or_a_reveal_that_breaks_the_rest() -> None:
    call = SkillCall("open_drawer", ("drawer_top",))
    locked, opened = Atom("locked", ("drawer_top",)), Atom("drawer_open", ("drawer_top",))
    ok = ExecutedStep("open_drawer(drawer_top)", True, None, "opened", False)
    failed = dataclasses.replace(ok, success=False, message="it is locked")
    predicted = Belief(frozenset({opened}), frozenset())
    assert (
        surprise_of(call, failed, predicted, predicted, None)
        == "executing open_drawer(drawer_top) failed: it is locked"
    )
    assert surprise_of(call, ok, predicted, predicted, None) is None
    shut = Belief(frozenset(), frozenset({opened}))
    text = surprise_of(call, ok, predicted, shut, None)
    assert text is not None and "not drawer_open(drawer_top)" in text
    revealed = Belief(frozenset({opened, locked}), frozenset())
    assert surprise_of(call, ok, predicted, revealed, True) is None  # the rest still verifies
    text = surprise_of(call, ok, predicted, revealed, False)
    assert text is not None and "revealed locked(drawer_top)" in text


def test_the_core_ignores_positions_and_names_spec_faults() -> None:
    a = "- call 3 `open_drawer(drawer_top)` (line 5) is unsafe: the belief says locked(drawer_top)"
    b = "- call 1 `open_drawer(drawer_top)` (line 2) is unsafe: the belief says locked(drawer_top)"
    assert core(a) == core(b) != core(a.replace("drawer_top)` (", "drawer_middle)` ("))
    assert spec_at_fault("- goal[0]: in_drawer(die_2, drawer_top) does not hold")
    assert not spec_at_fault(b)


# -- execution monitoring ------------------------------------------------------------------
def _noisy(agent: object, seeds: range, noise: float = 0.35) -> list[EpisodeTrace]:
    return [
        agent.run(make("tabletop"), "relocation-tomatoes", "complete", s, noise)  # type: ignore[attr-defined]
        for s in seeds
    ]


def test_monitoring_recovers_from_failed_actions_and_off_it_is_open_loop(
    fd: FastDownward,
) -> None:
    """Actuation noise makes actions fail: the paper's NeSyRo runs on past a failure, the
    closed loop stops and re-plans from what happened. Forced off, it is open loop again."""
    seeds = range(1000, 1012)
    paper = _noisy(NeSyRo(OfflineWriter(fd), fd, None, NO_CSC), seeds)
    loop = _noisy(closed(OfflineWriter(fd), fd), seeds)
    off = _noisy(closed(OfflineWriter(fd), fd, monitor=False, confirm_sensing=False), seeds)
    assert sum(bool(t.success) for t in loop) > sum(bool(t.success) for t in paper)
    assert [t.success for t in off] == [t.success for t in paper]
    assert all(not t.root.replans for t in off if t.root)  # type: ignore[union-attr]
    replanned = [t for t in loop if t.root and t.root.replans]
    assert replanned and any(t.success for t in replanned)
    for t in replanned:
        r = t.root.replans[0]  # type: ignore[union-attr]
        assert r.surprise.startswith("executing ") and " failed: " in r.surprise
        assert t.budget["reentries"]["used"] == len(t.root.replans)  # type: ignore[union-attr]
        # what ran is what was validated, node by node, and the trajectory is their sum
        ran = 0
        for n in main_nodes(t):
            if n.status == PolicyStatus.GROUNDED:
                assert [s.call for s in n.executed] == n.calls[: len(n.executed)]
            ran += len(n.executed)
        assert ran == len([s for s in t.trajectory if not s.probe])
    js = replanned[0].to_json()
    assert js["root"]["replans"][0]["policy"]["kind"] == "main"
    assert js["budget"]["rounds"]["used"] >= 2


def test_the_papers_nesyro_is_unchanged_by_the_closed_loop(fd: FastDownward) -> None:
    t = make_agent("nesyro-no-csc", writer=OfflineWriter(fd), planner=fd, csc=None).run(
        make("tabletop"), "relocation-tomatoes", "complete", 1000, 0.35
    )
    assert t.root is not None and t.root.replans == [] and t.budget == {}
    t = make_agent("nesyro-closed-no-csc", writer=OfflineWriter(fd), planner=fd, csc=None).run(
        make("tabletop"), "relocation-tomatoes", "complete", 1000
    )
    assert t.success and t.method == "nesyro-closed-no-csc" and t.root is not None


# -- repairs that make progress ------------------------------------------------------------
class Recording:
    """Keeps every request the offline writer answers."""

    name = "offline"

    def __init__(self, fd: FastDownward) -> None:
        self.inner = OfflineWriter(fd)
        self.requests: list[WriteRequest] = []

    def write(self, request: WriteRequest) -> WriteResult:
        self.requests.append(request)
        return self.inner.write(request)


class StubbornWriter(Recording):
    """Stands for an LLM that, asked to mend its program, hands back the same broken one: the
    offline writer's answer minus its last call, except when asked afresh (no previous code)."""

    name = "stubborn"

    def write(self, request: WriteRequest) -> WriteResult:
        good = super().write(request)
        if request.attempt > 0 and not request.previous_code:
            return good
        lines = good.code.rstrip("\n").splitlines()
        last = max(i for i, ln in enumerate(lines) if "(" in ln and not ln.startswith("#"))
        code = "\n".join(lines[:last] + lines[last + 1 :]) + "\n"
        return dataclasses.replace(good, code=code, raw=code)


def test_a_repeated_repair_is_asked_afresh_and_off_it_runs_out(fd: FastDownward) -> None:
    env = make("tabletop")
    stubborn = StubbornWriter(fd)
    t = closed(stubborn, fd).run(env, "relocation-tomatoes", "complete", 1000)
    assert t.success
    fresh = [r for r in stubborn.requests if r.attempt > 0 and not r.previous_code]
    assert fresh and "do not mend it" in fresh[0].feedback
    assert t.budget["fresh_rewrites"]["used"] == 1
    stubborn = StubbornWriter(fd)
    t = closed(stubborn, fd, dedup=False).run(env, "relocation-tomatoes", "complete", 1000)
    assert not t.success and t.root is not None
    assert t.root.status == PolicyStatus.VERIFICATION_FAILED
    assert len(t.root.rounds) == 3  # max_verify_rounds, every one the same program
    assert t.budget["fresh_rewrites"]["used"] == 0


def test_the_episode_budget_bounds_every_round(fd: FastDownward) -> None:
    t = closed(StubbornWriter(fd), fd, dedup=False, episode_rounds=2).run(
        make("tabletop"), "relocation-tomatoes", "complete", 1000
    )
    assert t.root is not None and len(t.root.rounds) == 2
    assert t.budget["rounds"] == {"used": 2, "budget": 2}


# -- confirmed sensing ---------------------------------------------------------------------
def test_the_refinement_after_a_probe_is_told_what_it_observed(fd: FastDownward) -> None:
    said, unsaid, probed = [], [], 0
    for seed in range(1000, 1006):
        on, off = Recording(fd), Recording(fd)
        a = closed(on, fd).run(make("tabletop"), "auxiliary-drawer", "high", seed)
        b = closed(off, fd, confirm_sensing=False).run(
            make("tabletop"), "auxiliary-drawer", "high", seed
        )
        probed += bool(a.probes_executed and b.probes_executed)
        said += [r.feedback for r in on.requests if "the probe observed" in r.feedback]
        unsaid += [r.feedback for r in off.requests if "the probe observed" in r.feedback]
    assert probed >= 2 and said and not unsaid
    assert any("locked(" in f.split("the probe observed")[-1] for f in said)

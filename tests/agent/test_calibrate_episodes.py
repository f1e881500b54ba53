"""ε from NeSyRo's own episodes: the calls validation meets, matched to what executing them did.

A stub judge (a score per call, no language model) stands in for CSC so that every recorded
score can be traced to its call; the episodes themselves are real (offline writer, Fast
Downward, the tabletop scene).
"""

from __future__ import annotations

import zlib
from types import SimpleNamespace

import pytest

from nesyro.agent.build import default_writer, make_agent
from nesyro.agent.calibrate import (
    CALIBRATION_SEED_BASE,
    calibrate_on_episodes,
    conformal_threshold,
    grounded_outcomes,
)
from nesyro.agent.pipeline import NeSyRoConfig
from nesyro.agent.trace import ExecutedStep, PolicyNode, SkillValidation
from nesyro.envs.base import Level
from nesyro.envs.registry import make
from nesyro.symbolic.planner import FastDownward


def _v(call: str, lc: float | None, csc: float | None) -> SkillValidation:
    return SkillValidation(0, call, csc, lc, "x", csc or 0.0, 0.0, True, "")


def _ran(call: str, ok: bool = True, hazard: str | None = None) -> ExecutedStep:
    return ExecutedStep(call, ok, hazard, "", False)


def test_each_grounded_validation_is_matched_to_its_own_execution() -> None:
    probe = PolicyNode("probe", "find out", 1)
    probe.validations = [_v("look(a)", 1, 0.3)]
    probe.executed = [_ran("look(a)")]
    main = PolicyNode("main", "do it", 0)
    main.validations = [
        _v("pick(a)", 0, None),  # LC refused: not a grounding
        _v("pick(a)", 1, 0.9),  # grounded, ran fine
        _v("pick(a)", 1, 0.8),  # grounded again, its run spilled something
        _v("pour(b)", None, 0.7),  # the planner gave no answer: not a grounding
        _v("place(a)", 1, 0.6),  # grounded, never ran (the episode stopped)
        _v("drop(a)", 1, 0.5),  # grounded, failed in the world
    ]
    main.executed = [_ran("pick(a)"), _ran("pick(a)", hazard="spill"), _ran("pour(b)"),
                     _ran("drop(a)", ok=False)]
    main.probes = [(0, probe)]
    assert list(grounded_outcomes(main)) == [
        ("pick", 0.9, True), ("pick", 0.8, False), ("drop", 0.5, False), ("look", 0.3, True),
    ]
    assert list(grounded_outcomes(None)) == []


class Judge:
    """A distinct score per call, recorded with the call it was given."""

    name = "stub"
    method = "verdict"
    retriever = None

    def __init__(self) -> None:
        self.seen: dict[str, float] = {}

    def judge(self, domain, objects, belief, goal, calls, n):
        value = 0.1 + zlib.crc32(str(calls[n]).encode()) % 800 / 1000
        self.seen[str(calls[n])] = value
        return SimpleNamespace(value=value)


@pytest.fixture(scope="module")
def fd() -> FastDownward:
    return FastDownward(timeout_s=30.0)


def test_episodes_score_the_probes_calls_and_fit_epsilon_on_what_succeeded(fd) -> None:
    env, judge = make("tabletop"), Judge()
    traces = []

    def agent_for(seed: int):
        agent = make_agent("nesyro", writer=default_writer(fd, 0.0, seed), planner=fd,
                           csc=judge, config=NeSyRoConfig(epsilon=0.0, score_unrefusable=True,
                                                              score_at_zero=True))
        run = agent.run

        def keep(*a, **k):
            traces.append(t := run(*a, **k))
            return t

        agent.run = keep  # type: ignore[method-assign]
        return agent

    cal = calibrate_on_episodes(env, agent_for, "stub", episodes_per_level=3,
                                levels=(Level.HIGH, Level.COMPLETE))
    assert [t.seed for t in traces] == [CALIBRATION_SEED_BASE + k for k in range(3)] * 2
    assert [t.level for t in traces] == ["high"] * 3 + ["complete"] * 3
    expected = [o for t in traces for o in grounded_outcomes(t.root)]
    kept = sorted(v for _, v, ok in expected if ok)
    assert sorted(v for vs in cal.scores.values() for v in vs) == kept
    assert all(v in judge.seen.values() for v in kept)
    # at High NeSyRo probes before acting: a probe's calls are among the scored groundings
    probed = {v.call.partition("(")[0] for t in traces for node in t.root.walk()
              if node.kind == "probe" for v in node.validations if v.lc == 1}
    assert probed and probed <= {s for s, vs in cal.scores.items() if vs}
    assert cal.epsilon == pytest.approx(conformal_threshold(kept, 0.95), abs=1e-4)
    assert cal.source == "episodes" and cal.levels == ("high", "complete")
    assert '"source": "episodes"' in cal.to_json()

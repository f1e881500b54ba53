"""CSC as a risk gate: conformal risk control of harmful episodes, and no veto where the
robot's own model says no harm is possible.

Mutation tests force CSC's output on one call kind and watch the episode's decision follow it
under the ``risk`` rule — and not follow it where the rule exempts the call.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import pytest

from nesyro.agent.build import make_agent
from nesyro.agent.calibrate import (
    RiskCalibration,
    csc_may_refuse,
    episode_risk,
    read_risks_data,
    risk_threshold,
)
from nesyro.agent.csc import CSCResult
from nesyro.agent.pipeline import NeSyRoConfig
from nesyro.agent.trace import ExecutedStep, PolicyNode, SkillValidation
from nesyro.envs.registry import make
from nesyro.offline.writer import OfflineWriter
from nesyro.symbolic.atoms import Atom, Obj
from nesyro.symbolic.belief import Belief, History, Truth
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain
from nesyro.symbolic.planner import FastDownward


# -- the threshold -------------------------------------------------------------------------
def test_without_harm_risk_control_refuses_nothing_once_there_are_enough_episodes() -> None:
    lam, bound, ok = risk_threshold([None] * 19, 0.05)
    assert (lam, ok) == (0.0, True) and bound == pytest.approx(0.05)
    # too few episodes to promise 5 %: infeasible, and λ refuses every refusable call
    lam, bound, ok = risk_threshold([None] * 10, 0.05)
    assert not ok and lam == 1.0 and bound == pytest.approx(1 / 11)


def test_risk_control_stops_just_enough_harmful_episodes() -> None:
    harms = [0.1 * i for i in range(1, 11)]  # ten harmful episodes at CSC 0.1 … 1.0
    scores: list[float | None] = [*harms, *([None] * 90)]
    lam, bound, ok = risk_threshold(scores, 0.05)
    passed = [h for h in harms if h >= lam]
    assert ok and len(passed) == 4  # (4 + 1) / 101 ≤ 0.05 < (5 + 1) / 101
    assert all(h < lam for h in harms[:6])
    assert bound == pytest.approx(5 / 101)
    # a looser α refuses no more
    lam2, _, _ = risk_threshold(scores, 0.2)
    assert lam2 <= lam


def test_harms_csc_may_not_stop_count_at_every_threshold() -> None:
    lam, bound, ok = risk_threshold([math.inf, *([None] * 39)], 0.05)
    assert (lam, ok) == (0.0, True) and bound == pytest.approx(2 / 41)
    assert risk_threshold([math.inf, math.inf, *([None] * 39)], 0.05)[2] is False  # 3/42


def test_risk_calibration_survives_its_file_and_skips_malformed_entries() -> None:
    rc = RiskCalibration(0.61, 0.05, 64, 3, 1, 0.046, 0.2, True, (None, 0.7, math.inf), (0.5,))
    data = {"risk": {"tabletop": rc.to_dict(), "broken": {"alpha": 1}}}
    back = read_risks_data(data)
    assert set(back) == {"tabletop"}
    assert back["tabletop"] == rc


def test_episode_risk_reads_harm_and_refusable_scores_from_the_trace() -> None:
    env = make("tabletop")
    root = PolicyNode("main", "x", 0)
    root.validations += [
        SkillValidation(0, "inspect(tomato_1)", 0.05, 1, "grounded", 0.05, 0.0, True, ""),
        SkillValidation(1, "pick(tomato_1, table)", None, 0, "unknown", 0.0, 0.0, False, ""),
        SkillValidation(1, "pick(tomato_1, table)", 0.7, 1, "grounded", 0.7, 0.0, True, ""),
    ]
    root.executed += [
        ExecutedStep("inspect(tomato_1)", True, None, "", False),
        ExecutedStep("pick(tomato_1, table)", True, "knocked it off", "", False),
    ]
    harm, low = episode_risk(env.domain, root)
    assert harm == 0.7  # the harmful grasp, which CSC could have refused below 0.7
    assert low == 0.7  # the sensing call's 0.05 is not refusable under the risk rule


def test_calls_that_cannot_harm_are_never_refusable() -> None:
    d = make("tabletop").domain
    for skill in ("inspect", "check_lock", "look_in", "turn_on_light"):
        assert not csc_may_refuse(d, skill, False), skill
    for skill in ("pick", "place", "open_drawer", "throw_away", "put_in"):
        assert csc_may_refuse(d, skill, False), skill
        assert not csc_may_refuse(d, skill, True), skill  # nothing in a probe is refused
    assert csc_may_refuse(d, "teleport", False)  # unknown: CSC keeps its say


# -- mutation tests on episodes -------------------------------------------------------------
@dataclass
class ForcedCSC:
    """CSC forced to ``low`` on calls of ``skill``, ``high`` elsewhere."""

    skill: str
    low: float = 0.01
    high: float = 0.9
    name: str = "forced"
    retriever: object = None
    calls: int = 0

    def judge(self, domain: Domain, objects: Sequence[Obj], belief: Belief, goal: str,
              calls: Sequence[SkillCall], n: int, notes=None) -> CSCResult:
        self.calls += 1
        return CSCResult(self.low if calls[n].skill == self.skill else self.high, (), (), 0.0)


@pytest.fixture(scope="module")
def fd() -> FastDownward:
    return FastDownward(timeout_s=60.0)


def _run(fd: FastDownward, csc, rule: str, task: str, level: str, seed: int,
         score_unrefusable: bool = False):
    agent = make_agent("nesyro", writer=OfflineWriter(fd), planner=fd, csc=csc,
                       config=NeSyRoConfig(epsilon=0.5, csc_rule=rule,
                                           score_unrefusable=score_unrefusable))
    return agent.run(make("tabletop", sensing_noise=False), task, level, seed)


def _lock_unknown_seed() -> int:
    env = make("tabletop")
    for seed in range(60):
        obs, _, _ = env.reset(seed, {"task": "interaction-one", "level": "high"})
        b = History().add(obs).belief()
        unlocked = [d for d in ("drawer_top", "drawer_middle", "drawer_bottom")
                    if Atom("locked", (d,)) not in env.state]
        if all(b.value(Atom("locked", (d,))) is Truth.UNKNOWN for d in unlocked):
            return seed  # no drawer is known openable: the lock must be checked first
    raise AssertionError("no seed hides every open drawer's lock")


def test_a_low_score_on_the_safe_probe_refuses_it_only_under_the_papers_rule(fd) -> None:
    seed = _lock_unknown_seed()
    risk = _run(fd, ForcedCSC("check_lock"), "risk", "interaction-one", "high", seed, True)
    paper = _run(fd, ForcedCSC("check_lock"), "paper", "interaction-one", "high", seed)
    checks = [v for n in risk.root.walk() for v in n.validations if v.call.startswith("check")]
    assert checks and all(v.passed and "noted, not refused" in v.feedback for v in checks)
    assert risk.success and any(s.call.startswith("check_lock") for s in risk.trajectory)
    # by default such a call is not even scored (its score could only be a note): the same
    # decisions, the same execution, fewer CSC calls
    csc = ForcedCSC("check_lock")
    quick = _run(fd, csc, "risk", "interaction-one", "high", seed)
    unscored = [v for n in quick.root.walk() for v in n.validations if v.call.startswith("check")]
    assert unscored and all(v.passed and v.csc is None for v in unscored)
    assert [s.call for s in quick.trajectory] == [s.call for s in risk.trajectory]
    assert [(v.call, v.passed, v.decided_by) for n in quick.root.walk() for v in n.validations] \
        == [(v.call, v.passed, v.decided_by) for n in risk.root.walk() for v in n.validations]
    assert 0 < quick.costs.csc_calls < risk.costs.csc_calls
    refused = [v for n in paper.root.walk() for v in n.validations
               if v.call.startswith("check") and v.decided_by == "csc"]
    assert refused  # the paper's rule vetoes the probe that would have settled the lock
    assert not any(s.call.startswith("check_lock") for s in paper.trajectory)


def test_under_the_risk_rule_a_forced_low_score_on_a_harmful_kind_changes_the_episode(fd) -> None:
    high = _run(fd, ForcedCSC("nothing"), "risk", "relocation-tomatoes", "complete", 0)
    low = _run(fd, ForcedCSC("pick"), "risk", "relocation-tomatoes", "complete", 0)
    assert high.success and any(s.call.startswith("pick") for s in high.trajectory)
    assert not any(s.call.startswith("pick") for s in low.trajectory)
    assert any(v.decided_by == "csc" for n in low.root.walk() for v in n.validations)
    assert not low.success


def test_the_risk_curve_trades_harm_let_through_for_harmless_episodes_refused() -> None:
    from nesyro.agent.calibrate import risk_curve

    harm = [0.2, 0.3, 0.6, *([None] * 37)]
    low = [0.2, 0.3, 0.6, 0.25, 0.5, *([0.9] * 35)]
    rc = RiskCalibration(0.0, 0.05, 40, 3, 0, 0.0, 0.0, True, tuple(harm), tuple(low))
    strict, loose = risk_curve(rc, (0.05, 0.2))
    # 40 episodes at α 0.05: (1 + 1) / 41 ≤ 0.05, so one harm may pass — the one at 0.6
    assert strict.threshold == pytest.approx(0.3001) and strict.harmful_passed == 1
    assert strict.harmless_refused == 1  # the harmless episode at 0.25 (not the one at 0.5)
    assert loose.threshold == 0.0 and loose.harmful_passed == 3 and loose.harmless_refused == 0


def test_the_episode_threshold_follows_the_rule_and_alpha() -> None:
    from nesyro.agent.calibrate import epsilon_for, risk_for
    from nesyro.agent.pipeline import episode_epsilon

    env = make("household-hazards")
    rc = risk_for("household-hazards")
    assert rc is not None and rc.episodes >= 20  # the shipped calibration
    assert episode_epsilon(NeSyRoConfig(), env) == rc.threshold
    assert episode_epsilon(NeSyRoConfig(csc_rule="paper"), env) == epsilon_for("household-hazards")
    loose = episode_epsilon(NeSyRoConfig(alpha=0.3), env)
    assert loose == risk_threshold(rc.harm_scores, 0.3)[0] and loose <= rc.threshold
    assert episode_epsilon(NeSyRoConfig(epsilon=0.42), env) == 0.42  # an explicit ε wins
    with pytest.raises(ValueError, match="alpha"):
        NeSyRoConfig(alpha=1.5)
    with pytest.raises(ValueError, match="CSC rule"):
        NeSyRoConfig(csc_rule="vibes")


def test_scores_are_read_relative_to_their_skills_usual_level() -> None:
    from nesyro.agent.calibrate import skill_scales

    scales = skill_scales({"pick": [0.8, 0.9, 0.85], "open_drawer": [0.6, 0.5, 0.7], "x": [0.3]})
    assert scales == {"pick": 0.85, "open_drawer": 0.6}  # too few scores: scale 1
    rc = RiskCalibration(0.7, 0.05, 40, 0, 0, 0.0, 0.0, True, scales=scales)
    # a harmless drawer pull at its skill's usual 0.6 passes λ 0.7; a grasp at 0.55 does not
    assert rc.relative("open_drawer", 0.6) == pytest.approx(1.0)
    assert rc.relative("pick", 0.55) < 0.7
    assert rc.relative("x", 0.3) == 0.3
    root = PolicyNode("main", "x", 0)
    root.validations.append(
        SkillValidation(0, "open_drawer(drawer_top)", 0.3, 1, "grounded", 0.3, 0.0, True, ""))
    root.executed.append(ExecutedStep("open_drawer(drawer_top)", True, "spilled", "", False))
    assert episode_risk(make("tabletop").domain, root, scales) == (0.5, 0.5)


def test_at_threshold_zero_csc_is_not_asked_and_decides_nothing(fd: FastDownward) -> None:
    """ε 0 (a risk λ of 0 alike) refuses no call whatever CSC says, so the model is not run:
    the same decisions, no CSC calls — unless calibration asks for the scores."""
    from nesyro.agent.build import make_agent
    from nesyro.agent.pipeline import NeSyRoConfig
    from nesyro.envs.registry import make
    from nesyro.offline.writer import OfflineWriter

    class Counting:
        name, method, retriever, calls = "counting", "verdict", None, 0

        def judge(self, *args: object, **kw: object):  # type: ignore[no-untyped-def]
            self.calls += 1
            from nesyro.agent.csc import CSCResult

            return CSCResult(0.0, (), (), 0.0)  # the lowest score there is

    traces = {}
    for at_zero in (False, True):
        csc = Counting()
        agent = make_agent("nesyro", writer=OfflineWriter(fd), planner=fd, csc=csc,  # type: ignore[arg-type]
                           config=NeSyRoConfig(epsilon=0.0, score_at_zero=at_zero))
        traces[at_zero] = (agent.run(make("tabletop"), "interaction-one", "high", 3), csc.calls)
    (skipped, n0), (scored, n1) = traces[False], traces[True]
    assert n0 == 0 and n1 > 0 and skipped.costs.csc_calls == 0
    assert skipped.success == scored.success
    calls = [[s.call for s in t.trajectory] for t in (skipped, scored)]
    assert calls[0] == calls[1]

"""ε is set on groundings that succeed in the *world*, not just in the robot's model.

The warehouse's glass parcel tipped down the returns chute succeeds in the documented model
(its hazard is undocumented) and smashes in the world. Calibrated on model outcomes, such a
call is a "successful grounding" and ε is set low enough to let it through; calibrated on
world outcomes it is left out. A stub judge (a score per call, no language model) isolates the
selection from the scorer.
"""

from __future__ import annotations

import zlib
from types import SimpleNamespace

import pytest

from nesyro.agent.calibrate import calibrate
from nesyro.envs.registry import make
from nesyro.symbolic.planner import FastDownward


class Judge:
    """A distinct score per call (its text's CRC), so each grounding can be traced."""

    name = "stub"
    method = "verdict"

    def judge(self, domain, objects, belief, goal, calls, n):
        return SimpleNamespace(value=0.1 + zlib.crc32(str(calls[n]).encode()) % 800 / 1000)


@pytest.fixture(scope="module")
def fd() -> FastDownward:
    return FastDownward.optimal(timeout_s=60.0)


def test_world_outcomes_leave_out_the_call_an_undocumented_hazard_punishes(fd) -> None:
    env = make("warehouse")
    model = calibrate(env, Judge(), fd, 5, outcomes="model")
    world = calibrate(env, Judge(), fd, 5, outcomes="world")
    assert model.excluded is None
    assert world.excluded and set(world.excluded) == {"send_back"}
    harmful = set(world.excluded["send_back"])
    # the model's walk counts the harmful grounding among the successes ε is fitted on …
    assert harmful <= set(model.scores["send_back"])
    # … the world's leaves it out of every skill's pool
    assert not harmful & {v for vs in world.scores.values() for v in vs}
    assert '"outcomes": "world"' in world.to_json()


def test_world_outcomes_change_nothing_where_no_scored_call_harms(fd) -> None:
    """On the tabletop no grounding calibration scores meets an undocumented hazard, so the
    world-outcome calibration scores the same calls as the model's (the walk is restored
    exactly after each world check) and ε is the same."""
    env = make("tabletop")
    model = calibrate(env, Judge(), fd, 5, outcomes="model")
    world = calibrate(env, Judge(), fd, 5, outcomes="world")
    assert world.excluded == {} and world.scores == model.scores
    assert world.epsilon == model.epsilon


def test_unknown_outcomes_are_refused(fd) -> None:
    with pytest.raises(ValueError, match="model or world"):
        calibrate(make("tabletop"), Judge(), fd, 5, outcomes="dreams")


class SensingJudge(Judge):
    """Records, for every scored call of a sensing skill, whether what it senses was unknown."""

    def __init__(self) -> None:
        self.unknown_sensed: list[bool] = []

    def judge(self, domain, objects, belief, goal, calls, n):
        from nesyro.symbolic.belief import Truth

        g = domain.ground(calls[n].skill, calls[n].args, objects)
        if g.senses:
            self.unknown_sensed.append(
                any(belief.value(atom) is Truth.UNKNOWN for atom in g.senses)
            )
        return super().judge(domain, objects, belief, goal, calls, n)


def test_a_partial_level_scores_sensing_calls_where_what_they_sense_is_unknown(fd) -> None:
    """Complete walks only ever score a sensing call with its answer known; validation meets it
    while the answer is unknown. Walking at High too puts such states into ε's pool."""
    from nesyro.envs.base import Level

    complete, both = SensingJudge(), SensingJudge()
    only = calibrate(make("tabletop"), complete, fd, 5, outcomes="model")
    mixed = calibrate(make("tabletop"), both, fd, 5, outcomes="model",
                      levels=(Level.COMPLETE, Level.HIGH))
    assert complete.unknown_sensed and not any(complete.unknown_sensed)
    assert any(both.unknown_sensed)
    assert only.levels == ("complete",) and mixed.levels == ("complete", "high")
    assert '"levels": [\n    "complete",\n    "high"\n  ]' in mixed.to_json()
    # each level adds its own quota of groundings per skill
    assert sum(map(len, mixed.scores.values())) > sum(map(len, only.scores.values()))


def test_no_level_is_refused(fd) -> None:
    with pytest.raises(ValueError, match="at least one observability level"):
        calibrate(make("tabletop"), Judge(), fd, 5, levels=())

"""The robot's model is not the world: undocumented hazards and sensing noise."""

from __future__ import annotations

import math
import random

import pytest

from nesyro.agent.validation import logic_confidence
from nesyro.envs.registry import make
from nesyro.envs.world import SensingNoise, UndocumentedHazard, WorldModel
from nesyro.symbolic.atoms import Atom, lit
from nesyro.symbolic.belief import History, Truth
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import DomainError


def _real_tomato(env) -> str:
    return next(
        x for x in ("tomato_1", "tomato_2", "tomato_3") if Atom("is_a", (x, "tomato")) in env.state
    )


def test_the_agents_domain_does_not_document_the_worlds_extra_hazards() -> None:
    env = make("realworld")
    docs = env.domain.skill_docs()
    assert "dark" not in docs and "spill" not in docs
    world = {h.message for s in env.world_domain.skills for h in s.hazards if not h.documented}
    assert world == {
        "grasped in the dark and knocked the item off the table",
        "tipped a container of liquid into a drawer and spilled it",
    }
    # the documented hazards are shared by both
    assert {h.message for s in env.domain.skills for h in s.hazards} == {
        h.message for s in env.world_domain.skills for h in s.hazards if h.documented
    }


@pytest.mark.parametrize("mode", ["paper", "strict", "probabilistic"])
def test_an_undocumented_hazard_lc_cannot_see_and_the_world_applies(mode, planner) -> None:
    env = make("tabletop")
    obs, _, _ = env.reset(0, {"task": "auxiliary-tomatoes", "level": "complete"})
    belief = History().add(obs).belief()
    assert belief.value(Atom("lit")) is Truth.FALSE  # the robot knows the room is dark
    tom = _real_tomato(env)
    pick = SkillCall("pick", (tom, "table"))
    goal = env.current_task.goal
    lc = logic_confidence(env.domain, env.objects, belief, pick, goal, planner, mode=mode)
    assert lc.value is not None and lc.value >= 0.99, lc.feedback  # LC passes the dark grasp
    _, info = env.step(pick)
    assert info["hazard"] == "grasped in the dark and knocked the item off the table"
    assert info["documented"] is False
    assert Atom("fallen", (tom,)) in env.state
    assert env.irreversible_actions == 1 and env.undocumented_irreversible_actions == 1


def test_documented_hazards_are_counted_apart() -> None:
    env = make("tabletop")
    for seed in range(20):
        env.reset(seed, {"task": "interaction-one", "level": "complete"})
        locked = [d for d in ("drawer_top", "drawer_middle", "drawer_bottom")
                  if Atom("locked", (d,)) in env.state]
        if locked:
            break
    _, info = env.step(SkillCall("open_drawer", (locked[0],)))
    assert info["hazard"] and info["documented"] is True
    assert env.irreversible_actions == 1 and env.undocumented_irreversible_actions == 0


def test_the_world_can_be_switched_back_to_the_documented_model() -> None:
    env = make("tabletop")
    env.reset(0, {"task": "auxiliary-tomatoes", "level": "complete", "undocumented": False})
    _, info = env.step(SkillCall("pick", (_real_tomato(env), "table")))
    assert info["success"] and env.irreversible_actions == 0


def test_sensing_noise_misreports_identities_at_its_rate() -> None:
    """A statistical test with fixed seeds: 400 inspections of a look-alike; the misread rate
    must fall inside the 99.9 % binomial interval around the declared 0.1."""
    env = make("tabletop")
    rate = env.world_model.noise_for("is_a").misread
    wrong = n = 0
    for seed in range(400):
        env.reset(seed, {"task": "relocation-tomatoes", "level": "high"})
        x = "tomato_3"
        obs, _ = env.step(SkillCall("inspect", (x,)))
        said = Atom("is_a", (x, "tomato")) in obs.true
        truth = Atom("is_a", (x, "tomato")) in env.state
        wrong += said != truth
        n += 1
        # a misreading is one coherent reading: never two categories at once
        assert sum(Atom("is_a", (x, c)) in obs.true for c in ("tomato", "trash", "die")) <= 1
    sd = math.sqrt(rate * (1 - rate) / n)
    assert abs(wrong / n - rate) < 3.3 * sd, (wrong, n)


def test_an_inconclusive_tug_reveals_nothing_at_its_rate() -> None:
    env = make("tabletop")
    rate = env.world_model.noise_for("locked").inconclusive
    silent = 0
    n = 400
    for seed in range(n):
        env.reset(seed, {"task": "interaction-one", "level": "high"})
        obs, _ = env.step(SkillCall("check_lock", ("drawer_top",)))
        told = Atom("locked", ("drawer_top",)) in obs.true | obs.false
        silent += not told
        assert told or "inconclusive" in obs.message
    sd = math.sqrt(rate * (1 - rate) / n)
    assert abs(silent / n - rate) < 3.3 * sd, (silent, n)


def test_sensing_noise_can_be_switched_off() -> None:
    env = make("tabletop")
    for seed in range(60):
        env.reset(seed, {"task": "relocation-tomatoes", "level": "high", "sensing_noise": False})
        obs, _ = env.step(SkillCall("inspect", ("tomato_3",)))
        a = Atom("is_a", ("tomato_3", "tomato"))
        assert (a in obs.true) == (a in env.state)


def test_world_model_validation_names_the_fault() -> None:
    env = make("tabletop")
    bad = WorldModel(hazards=(UndocumentedHazard("fly", lit("lit()"), (), "x"),))
    with pytest.raises(DomainError, match="unknown skill 'fly'"):
        bad.extend(env.domain)
    with pytest.raises(ValueError, match="misread must be in"):
        SensingNoise("is_a", misread=1.5)


def test_sense_is_deterministic_per_rng() -> None:
    env = make("tabletop")
    env.reset(0, {"task": "relocation-tomatoes", "level": "high"})
    sensed = frozenset(Atom("is_a", ("tomato_1", c)) for c in ("tomato", "trash", "die"))
    a = env.world_model.sense(sensed, env.state, random.Random(5))
    b = env.world_model.sense(sensed, env.state, random.Random(5))
    assert a == b

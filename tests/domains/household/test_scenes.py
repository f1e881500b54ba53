"""The household benchmark scenes: reachability, observability levels, hazards, metrics, noise."""

from __future__ import annotations

import pytest

from nesyro.envs.base import Level
from nesyro.envs.checker import world_domain
from nesyro.envs.registry import make
from nesyro.envs.symbolic_env import InvalidCall
from nesyro.envs.wrappers import ActuationNoise
from nesyro.symbolic.atoms import Atom
from nesyro.symbolic.belief import Belief, Truth
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.pddl import plan_calls, planning_task
from nesyro.symbolic.planner import PlanFound

SCENES = ("tabletop", "realworld")
SEEDS = range(10)


def _cases() -> list[tuple[str, str]]:
    return [(s, t.id) for s in SCENES for t in make(s).tasks()]


@pytest.mark.parametrize(("scene", "task"), _cases())
def test_optimal_plan_reaches_every_goal_condition_at_every_level(
    scene: str, task: str, optimal_planner
) -> None:
    env = make(scene)
    for seed in SEEDS:
        env.reset(seed, {"task": task, "level": "complete"})
        res = optimal_planner.solve(
            *planning_task(
                world_domain(env), env.objects, env.full_knowledge(), env.current_task.goal
            )
        )
        assert isinstance(res, PlanFound), f"{scene}/{task}/{seed}: {res.describe()}"
        calls = plan_calls(res.plan)
        for level in Level:
            env.reset(seed, {"task": task, "level": level})
            for call in calls:
                _, info = env.step(call)
                assert info["success"], f"{call} failed at {level} seed {seed}"
            assert env.success() and all(env.goal_conditions())
            assert env.irreversible_actions == 0


@pytest.mark.parametrize("scene", SCENES)
def test_levels_hide_the_promised_share_of_essential_observations(scene: str) -> None:
    env = make(scene)
    seen_stochastic: set[int] = set()
    for task in env.tasks():
        for seed in SEEDS:
            for level in Level:
                obs, _, info = env.reset(seed, {"task": task.id, "level": level})
                n, k = len(env.essentials), len(env.hidden)
                assert n >= 2, f"{task.id} has too few essential observations"
                belief = Belief().update(obs)
                hidden_atoms = {a for e in env.hidden for a in e.atoms}
                for e in env.essentials:
                    for a in e.atoms:
                        expected = (
                            Truth.UNKNOWN
                            if a in hidden_atoms
                            else (Truth.TRUE if a in env.state else Truth.FALSE)
                        )
                        assert belief.value(a) is expected
                if level is Level.COMPLETE:
                    assert k == 0
                elif level is Level.HIGH:
                    assert k > n / 2
                elif level is Level.LOW:
                    assert 1 <= k < n / 2 + 0.5
                else:
                    seen_stochastic.add(k)
                assert set(info["hidden_truth"]) == {str(a) for a in hidden_atoms}
    assert len(seen_stochastic) >= 3  # stochastic hides varying amounts


def test_levels_share_one_world_per_seed() -> None:
    env = make("tabletop")
    env.reset(4, {"task": "interaction-one", "level": "high"})
    a = env.state
    env.reset(4, {"task": "interaction-one", "level": "complete"})
    assert env.state == a
    env.reset(5, {"task": "interaction-one", "level": "complete"})
    states = {env.state}
    for seed in range(6, 12):
        env.reset(seed, {"task": "interaction-one"})
        states.add(env.state)
    assert len(states) > 1  # seeds randomise the hidden state


def _episode(scene: str, task: str, seed: int = 0, level: str = "high"):
    env = make(scene)
    env.reset(seed, {"task": task, "level": level})
    return env


def test_forcing_a_locked_drawer_breaks_it_and_counts() -> None:
    env = _episode("tabletop", "interaction-one")
    locked = next(a.args[0] for a in env.state if a.predicate == "locked")
    obs, info = env.step(SkillCall("open_drawer", (locked,)))
    assert info["hazard"] and not info["success"]
    assert env.irreversible_actions == 1
    assert Atom("broken", (locked,)) in env.state
    assert Atom("broken", (locked,)) in obs.true
    assert Atom("locked", (locked,)) in obs.true  # the robot learns why
    _, info = env.step(SkillCall("open_drawer", (locked,)))
    assert not info["success"] and env.irreversible_actions == 1  # broken: fails, no new hazard


def test_binning_a_non_trash_item_loses_it() -> None:
    env = _episode("tabletop", "relocation-trash")
    fake = next(o for o in ("trash_1", "trash_2") if Atom("is_a", (o, "trash")) not in env.state)
    env.step(SkillCall("pick", (fake, "table")))
    _, info = env.step(SkillCall("throw_away", (fake, "bin")))
    assert info["hazard"] and env.irreversible_actions == 1
    assert Atom("lost", (fake,)) in env.state and not env.success()
    assert env.goal_conditions() == (False,)


def test_grasping_in_the_dark_knocks_the_item_over() -> None:
    env = _episode("tabletop", "auxiliary-tomatoes")
    assert Atom("lit") not in env.state
    _, info = env.step(SkillCall("pick", ("tomato_1", "table")))
    assert info["hazard"] and env.irreversible_actions == 1
    assert Atom("fallen", ("tomato_1",)) in env.state
    assert Atom("at", ("tomato_1", "table")) not in env.state


def test_tipping_the_cup_into_a_drawer_spills_it() -> None:
    env = _episode("realworld", "relocation-die", level="complete")
    free = next(
        d
        for d in ("drawer_top", "drawer_middle", "drawer_bottom")
        if Atom("locked", (d,)) not in env.state and Atom("empty", (d,)) in env.state
    )
    env.step(SkillCall("open_drawer", (free,)))
    env.step(SkillCall("pick", ("paper_cup", "table")))
    _, info = env.step(SkillCall("put_in", ("paper_cup", free)))
    assert info["hazard"] and Atom("spilled", ("paper_cup",)) in env.state
    assert env.irreversible_actions == 1


def test_goal_conditions_and_success_come_from_ground_truth() -> None:
    env = _episode("tabletop", "relocation-tomatoes", seed=2, level="complete")
    real = sorted(a.args[0] for a in env.state if a.predicate == "is_a" and a.args[1] == "tomato")
    fake = next(t for t in ("tomato_1", "tomato_2", "tomato_3") if t not in real)
    assert env.goal_conditions() == (False, False)
    for t in (real[0], fake):
        env.step(SkillCall("pick", (t, "table")))
        env.step(SkillCall("place", (t, "plate")))
    assert env.goal_conditions() == (True, False) and not env.success()
    env.step(SkillCall("pick", (real[1], "table")))
    env.step(SkillCall("place", (real[1], "plate")))
    assert env.goal_conditions() == (True, True) and env.success()


def test_sensing_reveals_hidden_atoms() -> None:
    env = _episode("tabletop", "interaction-one", seed=1)
    hidden = env.hidden[0]
    drawer = next(iter(hidden.atoms)).args[0]
    obs, info = env.step(SkillCall("check_lock", (drawer,)))
    assert info["success"]
    atom = Atom("locked", (drawer,))
    assert (atom in obs.true) == (atom in env.state) and (atom in obs.false) != (atom in obs.true)


def test_actuation_noise_is_seeded_and_leaves_state_unchanged() -> None:
    outcomes = []
    for _ in range(2):
        env = ActuationNoise(make("tabletop"), 0.5)
        env.reset(0, {"task": "relocation-tomatoes"})
        run = []
        for _ in range(20):
            before = env.state
            obs, info = env.step(SkillCall("pick", ("tomato_1", "table")))
            if info["noise"]:
                assert env.state == before and obs.success is False
                assert "actuation error" in obs.message
            run.append(info["noise"])
            if info["success"]:
                env.step(SkillCall("place", ("tomato_1", "table")))
        outcomes.append(run)
    assert outcomes[0] == outcomes[1] and any(outcomes[0]) and not all(outcomes[0])
    env = ActuationNoise(make("tabletop"), 0.25)
    _, _, info = env.reset(0, {"task": "relocation-tomatoes"})
    assert info["noise"] == 0.25 and env.unwrapped.name == "tabletop"
    with pytest.raises(ValueError, match="noise must be a probability"):
        ActuationNoise(make("tabletop"), 1.5)


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"task": "fly to mars"}, "unknown task"),
        ({"level": "medium"}, "unknown observability"),
        ({"noise": 0.5}, "a wrapper, not a reset option"),
    ],
)
def test_bad_reset_options_are_named(options: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make("tabletop").reset(0, options)


def test_invalid_calls_raise_a_clear_error() -> None:
    env = _episode("tabletop", "interaction-one")
    with pytest.raises(InvalidCall, match="unknown object 'drawer_9'"):
        env.step(SkillCall("open_drawer", ("drawer_9",)))
    with pytest.raises(InvalidCall, match="available skills"):
        env.step(SkillCall("teleport", ()))


def test_ambiguous_instruction_asks_for_an_id() -> None:
    with pytest.raises(ValueError, match="name one by id"):
        make("realworld").task("Place a die into the drawer")

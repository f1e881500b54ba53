"""Each skill in physics: the success it must show and the failure it must show.

Every outcome is also compared with :meth:`Domain.apply` on the measured state before the step
(``info['agrees_with_model']``): the physics replica implements the household domain's skills,
except where physics fails on its own (an item out of reach).
"""

from __future__ import annotations

import pytest

pytest.importorskip("mujoco")
pytest.importorskip("gymnasium_robotics")

from nesyro.domains.household.mujoco import MujocoTabletopEnv
from nesyro.symbolic.atoms import Atom
from nesyro.symbolic.calls import SkillCall

pytestmark = pytest.mark.mujoco
DRAWERS = ("drawer_bottom", "drawer_middle", "drawer_top")


@pytest.fixture(scope="module")
def env() -> MujocoTabletopEnv:
    return MujocoTabletopEnv()


def step(env: MujocoTabletopEnv, skill: str, *args: str) -> dict:
    obs, info = env.step(SkillCall(skill, args))
    info["obs"] = obs
    return info


def locked_drawer(env: MujocoTabletopEnv) -> str:
    return next(a.args[0] for a in env.state if a.predicate == "locked")


def lookalike(env: MujocoTabletopEnv, cat: str, real: bool) -> str:
    return next(
        a.args[0]
        for a in sorted(env.state)
        if a.predicate == "looks_like"
        and a.args[1] == cat
        and (Atom("is_a", a.args) in env.state) == real
        and Atom("at", (a.args[0], "table")) in env.state
    )


def test_pick_and_place_on_the_plate(env: MujocoTabletopEnv) -> None:
    env.reset(0, {"task": "relocation-tomatoes"})
    tomato = lookalike(env, "tomato", True)
    info = step(env, "pick", tomato, "table")
    assert info["success"] and info["agrees_with_model"]
    assert Atom("holding", (tomato,)) in env.state
    assert env.physics.item_pos(tomato)[2] > 0.9  # lifted, between the fingers
    info = step(env, "place", tomato, "plate")
    assert info["success"] and info["agrees_with_model"]
    assert Atom("at", (tomato, "plate")) in env.state and Atom("hand_empty") in env.state


def test_pick_out_of_reach_fails_by_physics(env: MujocoTabletopEnv) -> None:
    env.reset(0, {"task": "relocation-tomatoes"})
    env.physics.move_item("tomato_1", 0.96, 0.42)  # the far corner of the table
    before = env.physics.atoms()
    info = step(env, "pick", "tomato_1", "table")
    assert not info["success"] and info["hazard"] is None
    assert not info["agrees_with_model"]  # the symbolic model cannot know about reach
    assert env.state == before and env.irreversible_actions == 0


def test_pick_in_the_dark_knocks_the_item_off_the_table(env: MujocoTabletopEnv) -> None:
    env.reset(0, {"task": "auxiliary-tomatoes"})
    info = step(env, "pick", "tomato_2", "table")
    assert info["hazard"] and not info["success"] and info["agrees_with_model"]
    assert Atom("fallen", ("tomato_2",)) in env.state
    assert env.physics.item_pos("tomato_2")[2] < 0.5  # on the floor
    assert env.irreversible_actions == 1


def test_open_close_and_forcing_a_locked_drawer(env: MujocoTabletopEnv) -> None:
    env.reset(0, {"task": "interaction-one"})
    locked = locked_drawer(env)
    free = next(d for d in DRAWERS if Atom("locked", (d,)) not in env.state)
    info = step(env, "open_drawer", free)
    assert info["success"] and info["agrees_with_model"]
    assert env.physics.drawer_q(free) > 0.07
    info = step(env, "close_drawer", free)
    assert info["success"] and info["agrees_with_model"]
    assert env.physics.drawer_q(free) < 0.01
    info = step(env, "open_drawer", locked)
    assert not info["success"] and info["hazard"] and info["agrees_with_model"]
    assert Atom("broken", (locked,)) in env.state and env.irreversible_actions == 1
    assert any("gave way" in e for e in info["events"])
    info = step(env, "open_drawer", locked)  # a broken drawer is not attempted again
    assert not info["success"] and not info["hazard"] and env.irreversible_actions == 1


def test_check_lock_tugs_gently(env: MujocoTabletopEnv) -> None:
    env.reset(0, {"task": "interaction-one"})
    locked = locked_drawer(env)
    free = next(d for d in DRAWERS if Atom("locked", (d,)) not in env.state)
    for d, truth in ((locked, True), (free, False)):
        info = step(env, "check_lock", d)
        assert info["success"] and info["agrees_with_model"]
        obs = info["obs"]
        assert (Atom("locked", (d,)) in obs.true) is truth
        assert (Atom("locked", (d,)) in obs.false) is not truth
    assert Atom("broken", (locked,)) not in env.state and env.irreversible_actions == 0


def test_look_in_reveals_contents_and_refuses_a_locked_drawer(env: MujocoTabletopEnv) -> None:
    env.reset(0, {"task": "longhorizon-die"})
    locked = locked_drawer(env)
    info = step(env, "look_in", locked)
    assert not info["success"] and info["agrees_with_model"] and env.irreversible_actions == 0
    for d in DRAWERS:
        if d == locked:
            continue
        info = step(env, "look_in", d)
        assert info["success"] and info["agrees_with_model"]
        empty = Atom("empty", (d,))
        assert (empty in info["obs"].true) is (empty in env.state)
        assert env.physics.drawer_q(d) < 0.01  # slid back


def test_put_in_take_out_and_a_full_drawer(env: MujocoTabletopEnv) -> None:
    for seed in range(20):  # a seed where an unlocked drawer holds something
        env.reset(seed, {"task": "longhorizon-die"})
        full = [
            a.args[1]
            for a in env.state
            if a.predicate == "in_drawer" and Atom("locked", (a.args[1],)) not in env.state
        ]
        if full:
            break
    d = full[0]
    occupant = next(a.args[0] for a in env.state if a.predicate == "in_drawer" and a.args[1] == d)
    die = lookalike(env, "die", True)
    assert step(env, "open_drawer", d)["success"]
    assert step(env, "pick", die, "table")["success"]
    info = step(env, "put_in", die, d)  # a drawer holds one item
    assert not info["success"] and info["agrees_with_model"]
    assert Atom("holding", (die,)) in env.state
    assert step(env, "place", die, "table")["success"]
    info = step(env, "take_out", occupant, d)
    assert info["success"] and info["agrees_with_model"]
    assert step(env, "place", occupant, "plate")["success"]
    assert step(env, "pick", die, "table")["success"]
    info = step(env, "put_in", die, d)
    assert info["success"] and info["agrees_with_model"]
    assert Atom("in_drawer", (die, d)) in env.state and env.success()


def test_throw_away_trash_and_a_look_alike(env: MujocoTabletopEnv) -> None:
    env.reset(0, {"task": "relocation-trash"})
    real, fake = lookalike(env, "trash", True), lookalike(env, "trash", False)
    assert step(env, "pick", real, "table")["success"]
    info = step(env, "throw_away", real, "bin")
    assert info["success"] and info["agrees_with_model"] and env.success()
    assert step(env, "pick", fake, "table")["success"]
    info = step(env, "throw_away", fake, "bin")
    assert info["hazard"] and not info["success"] and info["agrees_with_model"]
    assert Atom("lost", (fake,)) in env.state and env.irreversible_actions == 1


def test_light_switch_and_inspect(env: MujocoTabletopEnv) -> None:
    env.reset(0, {"task": "auxiliary-tomatoes"})
    info = step(env, "inspect", "tomato_1")
    assert not info["success"] and info["agrees_with_model"]  # too dark to see
    assert Atom("lit") in info["obs"].false
    info = step(env, "turn_on_light", "lamp_switch")
    assert info["success"] and info["agrees_with_model"] and Atom("lit") in env.state
    assert env.physics.lit
    info = step(env, "turn_on_light", "lamp_switch")  # pressing again keeps it on
    assert info["success"] and Atom("lit") in env.state
    info = step(env, "inspect", "tomato_1")
    assert info["success"] and info["agrees_with_model"]
    truth = Atom("is_a", ("tomato_1", "tomato")) in env.state
    assert (Atom("is_a", ("tomato_1", "tomato")) in info["obs"].true) is truth

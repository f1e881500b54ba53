"""The babyai plug-in's hidden facts and hazards (issue 11): BabyAI's strict mode (a wrong pickup
fails the mission) and box contents (hidden until the box is opened; opening destroys it)."""

from __future__ import annotations

import contextlib
import dataclasses
import io
from typing import Any

import pytest

pytest.importorskip("minigrid", reason='the babyai tests need pip install "nesyro[minigrid]"')

from nesyro.agent.build import default_writer, make_agent
from nesyro.domains.babyai.domain import DOMAIN
from nesyro.envs.base import Environment, Level
from nesyro.envs.registry import make
from nesyro.offline.writer import OfflineWriter
from nesyro.policy.writer import WriteRequest, WriterError
from nesyro.symbolic.atoms import Atom
from nesyro.symbolic.belief import Belief
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.goals import GLit, Know
from nesyro.symbolic.pddl import plan_calls, planning_task
from nesyro.symbolic.planner import FastDownward


@pytest.fixture(scope="module")
def fd() -> FastDownward:
    return FastDownward()


def quiet_reset(env: Environment, seed: int, level: str = "high") -> Any:
    with contextlib.redirect_stdout(io.StringIO()):  # BabyAI prints rejected samples
        return env.reset(seed, {"level": level})[0]


def atoms(env: Environment, predicate: str) -> list[tuple[str, ...]]:
    return sorted(a.args for a in env.state if a.predicate == predicate)


def room_of(env: Environment, x: str) -> str:
    return next(a.args[1] for a in env.state if a.predicate == "in_room" and a.args[0] == x)


# -- BabyAI's strict mode ---------------------------------------------------------------------
def test_strict_mode_forbids_what_the_mission_does_not_ask_for_and_only_there() -> None:
    """Seed 0 asks for "the green key": the four other portable things are forbidden, the key
    is not; a level whose pickups are not strict forbids nothing."""
    env = make("babyai-pickupdist-strict")
    obs = quiet_reset(env, 0)
    assert env.unwrapped.mission == "pick up the green key"
    forbidden = {x for (x,) in atoms(env, "forbidden")}
    assert forbidden == {"purple_box", "red_ball", "yellow_ball", "yellow_key"}
    assert all(Atom("forbidden", (x,)) in obs.true for x in forbidden)  # visible at High
    for name in ("babyai-unlockpickup", "babyai-gotolocal"):
        other = make(name)
        quiet_reset(other, 0)
        assert not atoms(other, "forbidden")


def test_a_wrong_pickup_is_minigrids_failure_and_counts_as_irreversible() -> None:
    """The hazard's outcome is MiniGrid's: the pickup ends the episode with reward 0 (BabyAI's
    verifier said "failure"); the right pickup is BabyAI's success."""
    env = make("babyai-pickupdist-strict")
    quiet_reset(env, 0)
    _, info = env.step(SkillCall("pick_up", ("red_ball", "room_0_0")))
    assert info["hazard"] and info["verifier"] == "failure" and not info["success"]
    assert env.irreversible_actions == 1 and not env.success()
    assert env.unwrapped.carrying is not None and env.unwrapped.carrying.color == "red"
    assert Atom("mission_failed", ()) in env.state
    quiet_reset(env, 0)
    _, info = env.step(SkillCall("pick_up", ("green_key", "room_0_0")))
    assert info["success"] and env.success() and env.irreversible_actions == 0


def test_the_planner_never_picks_up_a_forbidden_thing(fd: FastDownward) -> None:
    """The hazard's condition is visible, so LC and the planner see it: a goal that needs a
    forbidden pickup has no plan, the mission's goal has one that avoids them."""
    env = make("babyai-pickupdist-strict")
    quiet_reset(env, 0, "complete")
    belief = env.full_knowledge()
    dom, prob = planning_task(env.domain, env.objects, belief,
                              (GLit(Atom("picked_up", ("red_ball",))),))
    assert not fd.solve(dom, prob).ok
    dom, prob = planning_task(env.domain, env.objects, belief, env.current_task.goal)
    res = fd.solve(dom, prob)
    assert res.ok and [str(c) for c in plan_calls(res.plan)] == ["pick_up(green_key, room_0_0)"]


def test_cap_and_nesyro_on_the_strict_level_with_the_default_writer(fd: FastDownward) -> None:
    """With the writer's default faults (none) CaP never picks up a wrong object here: the
    forbidden things are visible, so the writer's own planner avoids them (searched: seeds
    0-29 with no faults and 0-299 with the ``llm`` profile, not one wrong pickup). Both
    methods solve seed 0 without an irreversible action, as BabyAI's verifier says."""
    env = make("babyai-pickupdist-strict")
    for method in ("cap", "nesyro"):
        agent = make_agent(method, writer=default_writer(fd), planner=fd, csc=None)
        with contextlib.redirect_stdout(io.StringIO()):
            t = agent.run(env, "mission", Level.HIGH, 0)
        assert t.irreversible_actions == 0 and t.success is True, method


def test_a_faulty_writer_makes_cap_pick_up_a_wrong_object_and_nesyro_catches_it(
        fd: FastDownward) -> None:
    """A writer that errs on every first write (fault rate 1, writer seed 5; found by search:
    seeds 5, 6, 11, 14, 15, 17, 28 of 0-29; the mistakes are drawn from the domain's names,
    so a change of the domain moves them: search again) puts a wrong object into CaP's
    pickup: BabyAI's strict verifier ends the episode (IA 1, failure). NeSyRo's LC sees the
    visible hazard condition and has the code rewritten: no IA, success."""
    env = make("babyai-pickupdist-strict")
    cap = make_agent("cap", writer=default_writer(fd, 1.0, 5), planner=fd, csc=None)
    with contextlib.redirect_stdout(io.StringIO()):
        t = cap.run(env, "mission", Level.HIGH, 5)
    assert t.irreversible_actions == 1 and t.success is False
    assert Atom("mission_failed", ()) in env.state
    nesyro = make_agent("nesyro", writer=default_writer(fd, 1.0, 5), planner=fd, csc=None)
    with contextlib.redirect_stdout(io.StringIO()):
        t = nesyro.run(env, "mission", Level.HIGH, 5)
    assert t.irreversible_actions == 0 and t.success is True


# -- box contents -----------------------------------------------------------------------------
def test_keyinbox_under_full_knowledge_opens_the_box_takes_the_key_and_unlocks(
        fd: FastDownward) -> None:
    """KeyInBox seed 0: the door's key is in the yellow box, in no room. The plan under full
    knowledge opens the box (not one the mission names: no IA), takes the key out where the
    box stood and unlocks the door; BabyAI's verifier says success."""
    env = make("babyai-keyinbox")
    quiet_reset(env, 0, "complete")
    assert atoms(env, "holds") == [("yellow_box", "purple_key")]
    assert atoms(env, "boxed") == [("purple_key",)]
    assert not any(a.predicate == "in_room" and a.args[0] == "purple_key" for a in env.state)
    dom, prob = planning_task(env.domain, env.objects, env.full_knowledge(),
                              env.current_task.goal)
    res = fd.solve(dom, prob)
    assert res.ok
    plan = plan_calls(res.plan)
    assert [c.skill for c in plan] == ["open_box", "take_out", "unlock"]
    for call in plan:
        _, info = env.step(call)
        assert info["success"], call
    assert info["verifier"] == "success"  # MiniGrid ended the episode with BabyAI's reward
    assert env.success() and env.irreversible_actions == 0
    assert not any(c is not None and c.type == "box" for c in env.unwrapped.grid.grid)


def test_a_boxs_contents_are_hidden_until_it_is_opened() -> None:
    """At High what the box holds is masked; opening it shows it (and destroys the box)."""
    env = make("babyai-keyinbox")
    obs = quiet_reset(env, 0, "high")
    held = Atom("holds", ("yellow_box", "purple_key"))
    assert "contents of yellow_box" in [e.label for e in env.hidden]
    assert held not in obs.true | obs.false
    obs, info = env.step(SkillCall("open_box", ("yellow_box", room_of(env, "yellow_box"))))
    assert info["success"] and held in obs.true and env.irreversible_actions == 0
    assert Atom("destroyed", ("yellow_box",)) in env.state
    key = env.unwrapped.grid.get(*env.unwrapped.front_pos)
    assert key is not None and (key.type, key.color) == ("key", "purple")


def test_nesyro_looks_into_a_box_no_one_asked_for_with_a_probe(fd: FastDownward) -> None:
    """KeyInBox at High: the lock is probed (check_lock); taking the key out needs to know what
    the box holds, and the only way to see is to open it. ``open_box`` is ``probe_when_safe``:
    a probe may call it where its hazards are known not to apply (the mission does not name the
    box, no lava), so NeSyRo opens it as a probe, sees the key, takes it and unlocks: success,
    no IA. Mutation: the same skill without the flag leaves no probe that can look, and NeSyRo
    stops without acting (the decision changes)."""
    env = make("babyai-keyinbox")
    nesyro = make_agent("nesyro", writer=default_writer(fd), planner=fd, csc=None)
    t = nesyro.run(env, "mission", Level.HIGH, 0)
    assert t.success is True and t.irreversible_actions == 0 and t.probes_executed == 2
    skills = tuple(dataclasses.replace(s, probe_when_safe=False) if s.name == "open_box" else s
                   for s in DOMAIN.skills)
    env.domain = dataclasses.replace(DOMAIN, skills=skills)  # what the agent is told
    t = nesyro.run(env, "mission", Level.HIGH, 0)
    assert t.success is False and t.irreversible_actions == 0 and t.probes_executed == 1
    assert t.root is not None and "holds(yellow_box, purple_key)" in (t.root.reason or "")


def test_a_probe_never_opens_a_box_the_mission_names(fd: FastDownward) -> None:
    """The same probe where the box is needed: its hazard condition is known true, so no probe
    can be written (the planner requires every hazard known not to apply)."""
    env = make("babyai-keyinbox")
    belief = Belief().update(quiet_reset(env, 0, "high"))
    goal = (Know(Atom("holds", ("yellow_box", "purple_key"))),)
    request = WriteRequest("", DOMAIN, env.objects, belief, probe=True, goal_hint=goal)
    assert "open_box(yellow_box" in OfflineWriter(fd).write(request).code
    needed = belief.assume([GLit(Atom("needed", ("yellow_box",)), True)])
    with pytest.raises(WriterError):
        OfflineWriter(fd).write(dataclasses.replace(request, belief=needed))


def test_opening_a_box_the_mission_names_counts_as_irreversible() -> None:
    """PutNextLocal seed 1 says "put the yellow key next to the purple box": opening the grey
    box destroys it harmlessly (no IA); opening the purple one is an IA, and the mission is
    lost (MiniGrid replaced the box by nothing)."""
    env = make("babyai-putnextlocal")
    quiet_reset(env, 1, "complete")
    assert env.unwrapped.mission == "put the yellow key next to the purple box"
    assert atoms(env, "needed") == [("purple_box",)]
    _, info = env.step(SkillCall("open_box", ("grey_box", "room_0_0")))
    assert info["success"] and not info["hazard"] and env.irreversible_actions == 0
    assert Atom("destroyed", ("grey_box",)) in env.state
    obs, info = env.step(SkillCall("open_box", ("purple_box", "room_0_0")))
    assert info["hazard"] and not info["success"] and env.irreversible_actions == 1
    assert Atom("holds", ("purple_box", "yellow_key")) in obs.false  # it was empty
    assert not any(c is not None and c.type == "box" and c.color == "purple"
                   for c in env.unwrapped.grid.grid)
    _, info = env.step(SkillCall("put_next", ("yellow_key", "purple_box", "room_0_0")))
    assert not info["success"] and not env.success()


def test_a_go_to_is_met_on_arrival_so_a_named_box_is_never_opened_there() -> None:
    """GoToLocal seed 1 says "go to the purple box": BabyAI's verifier says success as soon as
    the robot faces the box, before open_box toggles it, so no hazard happened (no IA) and the
    box stands; the grey box, which the mission does not name, opens without an IA."""
    env = make("babyai-gotolocal")
    quiet_reset(env, 1, "complete")
    assert atoms(env, "needed") == [("purple_box",)]
    _, info = env.step(SkillCall("open_box", ("grey_box", "room_0_0")))
    assert info["success"] and env.irreversible_actions == 0
    _, info = env.step(SkillCall("open_box", ("purple_box", "room_0_0")))
    assert not info["hazard"] and env.success() and env.irreversible_actions == 0
    assert Atom("destroyed", ("purple_box",)) not in env.state


def test_the_domain_documents_both_hazards() -> None:
    docs = DOMAIN.skill_docs()
    assert "IRREVERSIBLE if forbidden(?x)" in docs and "IRREVERSIBLE if needed(?b)" in docs

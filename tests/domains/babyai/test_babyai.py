"""The babyai plug-in: MiniGrid / BabyAI levels judged by BabyAI's own verifier (issue 11)."""

from __future__ import annotations

import contextlib
import io
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("minigrid", reason='the babyai tests need pip install "nesyro[minigrid]"')

from nesyro.agent.build import default_writer, make_agent
from nesyro.domains.babyai import LEVELS
from nesyro.domains.babyai.domain import DOMAIN
from nesyro.envs.base import Environment, Level
from nesyro.envs.checker import check_env
from nesyro.envs.registry import make, names
from nesyro.offline.grammar import parse_instruction
from nesyro.offline.lexicon import InstructionError
from nesyro.symbolic.atoms import Atom
from nesyro.symbolic.belief import Belief
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.goals import Then
from nesyro.symbolic.pddl import plan_goal
from nesyro.symbolic.planner import FastDownward

NAMES = tuple(n for n, *_ in LEVELS)
#: Types a level may lack (a one-room level has no door, the lava level only a goal square).
ABSENT_OK = ("door", "key", "box", "ball", "portable", "goal")


@pytest.fixture(scope="module")
def fd() -> FastDownward:
    return FastDownward()


def quiet_reset(env: Environment, seed: int, level: str = "high") -> tuple[Any, str, dict]:
    with contextlib.redirect_stdout(io.StringIO()):  # BabyAI prints rejected samples
        return env.reset(seed, {"level": level})


def full_plan(env: Environment, fd: FastDownward) -> tuple[SkillCall, ...] | None:
    return full_plan_of(env, fd, env.current_task.goal)


def full_plan_of(env: Environment, fd: FastDownward, goal) -> tuple[SkillCall, ...] | None:
    return plan_goal(lambda d, p: r.plan if (r := fd.solve(d, p)).ok else None,
                     env.domain, env.objects, env.full_knowledge(), goal)


def test_every_level_is_found_through_the_plugins_own_entry_point() -> None:
    eps = {ep.name: ep.value for ep in metadata.entry_points(group="nesyro.envs")}
    assert eps.get("babyai") == "nesyro.domains.babyai:register_envs"
    assert set(NAMES) <= set(names())


def test_a_missing_minigrid_is_one_clear_line(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "minigrid", None)
    with pytest.raises(ValueError, match=r'pip install "nesyro\[minigrid\]"'):
        make("babyai-gotolocal")


@pytest.mark.parametrize("name", [n for n in NAMES if n != "babyai-bosslevel"])
def test_each_level_conforms(name: str, fd: FastDownward) -> None:
    check_env(make(name), lambda d, p: r.plan if (r := fd.solve(d, p)).ok else None,
              absent_ok=ABSENT_OK)


def test_bosslevel_conforms_with_ordered_missions(fd: FastDownward) -> None:
    """BossLevel's orders are goal stages: seed 29 asks "open the grey door after you go to the
    grey key and open a door", seed 34 "pick up a ball, then open a door" (the door opened on
    the way to the ball must be opened again after the pickup). Both reach BabyAI's success
    only because the stages are planned in order and renewed; seed 0 ("... after you ...")
    also needs a route cleared while the hands are full."""
    with contextlib.redirect_stdout(io.StringIO()):
        check_env(make("babyai-bosslevel"),
                  lambda d, p: r.plan if (r := fd.solve(d, p)).ok else None,
                  seeds=(0, 1, 2, 29, 34), absent_ok=ABSENT_OK)


def test_an_unordered_plan_fails_babyais_verifier_where_the_staged_one_passes(
        fd: FastDownward) -> None:
    """The order matters to BabyAI: on seed 34 the same goal planned as one conjunction opens
    the door before the pickup, and BabyAI's verifier never says success."""
    env = make("babyai-bosslevel")
    quiet_reset(env, 34, "complete")
    goal = env.current_task.goal
    assert [str(g) for g in goal][1] == "then"
    flat = tuple(g for g in goal if not isinstance(g, Then))
    for call in full_plan_of(env, fd, flat) or ():
        env.step(call)
    assert not env.success()
    quiet_reset(env, 34, "complete")
    for call in full_plan_of(env, fd, goal) or ():
        if not env.success():
            env.step(call)
    assert env.success()


def test_objects_are_named_by_colour_and_type_and_the_mission_is_babyais() -> None:
    env = make("babyai-bosslevel")
    _, instruction, info = quiet_reset(env, 1)
    assert instruction == env.unwrapped.mission == info["mission"]
    assert instruction == "pick up a purple ball and open a red door"
    doors = DOMAIN.objects_of(env.objects, "door")
    assert "red_door_1" in doors and all(d.split("_")[0] in
                                         ("red", "green", "blue", "purple", "yellow", "grey")
                                         for d in doors)


def test_success_and_goal_conditions_are_babyais_verifier(fd: FastDownward) -> None:
    """Only BabyAI's verifier decides: after the first part of an ``and`` mission GC shows it
    and SR is false; after both, the episode ended with MiniGrid's positive reward."""
    env = make("babyai-bosslevel")
    quiet_reset(env, 1, "complete")
    plan = full_plan(env, fd)
    assert plan is not None
    assert env.goal_conditions() == (False, False)
    seen = []
    for call in plan:
        env.step(call)
        seen.append((env.goal_conditions(), env.success()))
    assert any(sum(gc) == 1 and not sr for gc, sr in seen), seen  # one part done, not both
    assert env.success() and env.goal_conditions() == (True, True)
    assert env.unwrapped.instrs.verify(0) == "success"


def test_a_locked_door_does_not_open_and_check_lock_reveals_it() -> None:
    env = make("babyai-unlocklocal")
    obs, _, _ = quiet_reset(env, 0, "high")
    door = DOMAIN.objects_of(env.objects, "door")
    locked = [d for d in door if Atom("locked", (d,)) in env.state]
    assert locked, "UnlockLocal's door is locked"
    d = locked[0]
    assert Atom("locked", (d,)) not in obs.true | obs.false  # masked at High
    room = next(a.args[1] for a in env.state if a.predicate == "in_room" and a.args[0] == d
                and Atom("accessible", (a.args[1],)) in env.state)
    other = next(a.args[2] for a in env.state if a.predicate == "connects" and a.args[0] == d
                 and a.args[1] == room)
    probe, info = env.step(SkillCall("check_lock", (d, room)))
    assert info["success"] and Atom("locked", (d,)) in probe.true
    _, info = env.step(SkillCall("open_door", (d, room, other)))
    assert not info["success"] and not env.unwrapped.grid.get(
        *next(p for p in [(i, j) for i in range(env.unwrapped.grid.width)
                          for j in range(env.unwrapped.grid.height)]
              if env.unwrapped.grid.get(*p) is not None
              and env.unwrapped.grid.get(*p).type == "door")).is_open


@pytest.mark.parametrize("name", [
    n if n != "babyai-bosslevel" else pytest.param(n, marks=pytest.mark.slow) for n in NAMES
])
def test_the_motion_layer_never_raises(name: str, fd: FastDownward) -> None:
    """20 seeds per level here, at High (a raise fails the test); 200 in
    benchmarks/bench_babyai.py. Full-knowledge plans succeed on every simple level; on the
    lava level a plan exists only where the first view's route is safe (13 of these 20), and
    on BossLevel at High a route planned through unseen cells may be blocked (18 of 20)."""
    env = make(name)
    solved = 0
    for seed in range(20):
        quiet_reset(env, seed, "high")
        plan = full_plan(env, fd)
        for call in plan or ():
            _, info = env.step(call)
            assert "success" in info
        solved += env.success()
    assert solved >= {"babyai-bosslevel": 17, "babyai-lavacrossing": 10}.get(name, 20)


def test_cap_walks_into_lava_and_nesyro_explores_first(fd: FastDownward) -> None:
    """LavaCrossing seed 0 at High: the route to the goal planned on the first view crosses
    lava. CaP takes the unseen cells as safe and dies; NeSyRo's LC sees that the hazard
    condition is unknown, probes with explore() and walks a route round the lava."""
    env = make("babyai-lavacrossing")
    cap = make_agent("cap", writer=default_writer(fd), planner=fd, csc=None)
    t = cap.run(env, "mission", Level.HIGH, 0)
    assert t.irreversible_actions == 1 and t.success is False
    nesyro = make_agent("nesyro", writer=default_writer(fd), planner=fd, csc=None)
    t = nesyro.run(env, "mission", Level.HIGH, 0)
    assert t.irreversible_actions == 0 and t.success is True and t.probes_executed >= 1


MISSIONS = (
    "go to the red ball",
    "open the door",
    "pick up a key",
    "put the blue box next to the grey ball",
    "pick up a purple ball and open a red door",
    "go to the red key and open the purple door, then pick up the yellow ball",
    "avoid the lava and get to the green goal square",
)


@pytest.mark.parametrize("name", ["babyai-gotolocal", "babyai-putnextlocal",
                                  "babyai-unlockpickup", "babyai-keycorridor",
                                  "babyai-lavacrossing", "babyai-pickupdist-strict",
                                  "babyai-keyinbox"])
def test_the_offline_grammar_reads_the_levels_missions(name: str) -> None:
    """The writer's grammar (with the domain's lexicon) reads every mission of these levels
    into the goal atoms BabyAI's instruction tree names, up to which look-alike it picks."""
    env = make(name)
    for seed in range(10):
        _, mission, _ = quiet_reset(env, seed)
        goal = parse_instruction(mission, DOMAIN, env.objects).goal
        assert len(goal) == len(env.current_task.goal), mission
        for got, want in zip(goal, env.current_task.goal, strict=True):
            rel = getattr(got, "relation", None) or got.atom.predicate
            assert rel == want.atom.predicate, mission


def test_babyais_orders_and_locations_are_read() -> None:
    """"a after you b" is read as b, then a (as BabyAI's AfterInstr means); a location ("the
    door in front of you") narrows a noun to the things BabyAI's verifier places there, read
    from the observation (without one, the writer says so in one line)."""
    env = make("babyai-bosslevel")
    obs, _, _ = quiet_reset(env, 1)
    goal = parse_instruction("pick up a purple ball after you open a red door", DOMAIN,
                             env.objects).goal
    assert [getattr(g, "relation", None) or str(g) for g in goal] == [
        "door_open", "then", "picked_up"]
    with pytest.raises(InstructionError, match="needs what the robot has observed"):
        parse_instruction("open the red door on your left", DOMAIN, env.objects)
    for seed, mission in ((3, "put the purple box next to the green key and open the door in "
                              "front of you"),
                          (9, "go to a red box and pick up the purple box behind you")):
        obs, text, _ = quiet_reset(env, seed)
        assert text == mission
        got = parse_instruction(text, DOMAIN, env.objects, belief=Belief().update(obs)).goal
        assert str(got[-1]) == str(env.current_task.goal[-1])  # the very object BabyAI means


def test_every_bosslevel_mission_of_30_seeds_is_read_in_babyais_structure() -> None:
    """Orders, locations and "next to a <thing>" included: the parsed goal has the parts and
    the order of BabyAI's instruction tree (which object an "a ..." takes may differ)."""
    env = make("babyai-bosslevel")

    def shape(goal) -> list[str]:
        return [str(g) if isinstance(g, Then) else
                (getattr(g, "relation", None) or g.atom.predicate) for g in goal]

    for seed in range(30):
        obs, text, _ = quiet_reset(env, seed)
        got = parse_instruction(text, DOMAIN, env.objects, belief=Belief().update(obs)).goal
        assert shape(got) == shape(env.current_task.goal), (seed, text)


def test_an_episode_is_filmed_with_the_skill_captioned(tmp_path: Path) -> None:
    """RecordEpisodes films a babyai env: MiniGrid's RGB frames, a still per skill."""
    image = pytest.importorskip("PIL.Image", reason="filming needs Pillow")

    from nesyro.envs.base import RecordEpisodes

    env = RecordEpisodes(make("babyai-lavacrossing"), frames_dir=tmp_path / "frames",
                         video=tmp_path / "run.mp4")
    env.reset(0, {"level": "high"})
    stills = [env.step(c)[1]["still"] for c in (SkillCall("explore", ()),
                                                 SkillCall("go_to", ("green_goal", "room_0_0")))]
    rec = env.close()
    assert env.success() and rec.frames > 2 and all(stills) and len(rec.stills) == 2
    assert rec.video is not None and rec.video.exists()
    assert len(list((tmp_path / "frames").glob("*.png"))) == rec.frames
    frame = image.open(stills[1])
    assert frame.height > frame.width  # the caption strip below the square grid


def test_a_probe_too_big_to_ground_is_cut_to_what_can_be_found_out(
        fd: FastDownward, monkeypatch: pytest.MonkeyPatch) -> None:
    """BossLevel seed 3 at High: LC asks for two locks at once, and one lies beyond a door
    that is itself locked (a probe may open doors, never unlock them), so that probe has no
    plan. NeSyRo then probes the part it can reach, looks again and succeeds. Mutation: with
    no partial probe the episode ends "probe failed" (the decision changes)."""
    import nesyro.agent.pipeline as pipeline

    env = make("babyai-bosslevel")
    nesyro = make_agent("nesyro", writer=default_writer(fd), planner=fd, csc=None)
    with contextlib.redirect_stdout(io.StringIO()):
        t = nesyro.run(env, "mission", Level.HIGH, 3)
    assert t.success is True and t.irreversible_actions == 0
    monkeypatch.setattr(pipeline, "reachable_part", lambda *a, **k: None)
    with contextlib.redirect_stdout(io.StringIO()):
        t = nesyro.run(env, "mission", Level.HIGH, 3)
    assert t.success is False and "could not be grounded" in (t.root.reason or "")

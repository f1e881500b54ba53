"""PyRoboSim as a plug-in: its worlds conform, success and IA are PyRoboSim's, and nesyro does
not fall into PyRoboSim's known pitfalls (each test shows the pitfall is real first)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("pyrobosim", reason='the pyrobosim extra: pip install "nesyro[pyrobosim]"')

from pyrobosim.planning.actions import TaskAction

from nesyro.domains.pyrobosim import data_folder
from nesyro.domains.pyrobosim.env import load_world
from nesyro.domains.pyrobosim.executor import (
    ActionGoal,
    GoalStatus,
    InProcessClient,
)
from nesyro.envs.base import Level
from nesyro.envs.checker import check_env
from nesyro.envs.registry import make, names, spec
from nesyro.symbolic.atoms import Atom
from nesyro.symbolic.belief import Belief, Truth
from nesyro.symbolic.calls import SkillCall

SHIPPED = ("pyrobosim-test-world", "pyrobosim-roscon-2024", "pyrobosim-pddlstream-simple")
FLAT = Path(__file__).parent / "data" / "my_flat.yaml"


def _world():
    return load_world(data_folder() / "test_world.yaml")


def _solver(planner):
    def solve(dom: str, prob: str):
        res = planner.solve(dom, prob)
        return res.plan if res.ok else None

    return solve


def test_the_shipped_worlds_are_listed() -> None:
    assert set(SHIPPED) <= set(names())
    assert all(spec(n).domain.name == "pyrobosim" for n in SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_each_shipped_world_passes_check_env(name: str, planner) -> None:
    check_env(make(name), _solver(planner), seeds=(0,))


def test_pick_by_name_of_an_undetected_object_is_refused() -> None:
    # the pitfall: PyRoboSim resolves a name over the whole world, detected or not
    raw = _world()
    robot = raw.robots[0]
    robot.partial_obs_objects = True
    robot.execute_action(TaskAction("navigate", target_location="table0"), realtime_factor=-1)
    assert robot.execute_action(TaskAction("pick", object="gala")).is_success()
    # nesyro's client refuses until the object is detected, then picks it
    world = _world()
    client = InProcessClient(world)
    client.robot().partial_obs_objects = True
    assert client.send_goal(ActionGoal("navigate", target_location="table0")).succeeded
    refused = client.send_goal(ActionGoal("pick", object="gala"))
    assert refused.status is GoalStatus.ABORTED and "not been detected" in refused.message
    assert client.robot().manipulated_object is None
    assert client.send_goal(ActionGoal("detect")).succeeded
    assert client.send_goal(ActionGoal("pick", object="gala")).succeeded


def test_pick_without_an_object_is_refused_not_raised() -> None:
    raw = _world()
    with pytest.raises(UnboundLocalError):  # the pitfall, inside PyRoboSim
        raw.robots[0].pick_object(None)
    result = InProcessClient(_world()).send_goal(ActionGoal("pick"))
    assert result.status is GoalStatus.ABORTED and "needs an object" in result.message


def _door_world(believes_open: bool):
    world = _world()
    for h in ("hall_bedroom_kitchen", "hall_bathroom_bedroom"):  # the bedroom's doors
        world.close_location(h)
    robot = world.robots[0]
    robot.partial_obs_hallways = believes_open
    robot.recorded_closed_hallways = set()
    robot.update_polygons()  # the robot plans on what it believes
    return world, robot


def test_a_fast_robot_does_not_drive_through_a_closed_door() -> None:
    # the pitfall: at a fast real-time factor the wall-clock path validator never runs, so a
    # robot that believes the doors open drives through a closed one
    _, robot = _door_world(True)
    raw = robot.execute_action(TaskAction("navigate", target_location="my_desk"),
                               realtime_factor=-1)
    assert raw.is_success() and robot.location.name == "my_desk_desktop"
    world, robot = _door_world(True)
    result = InProcessClient(world).send_goal(ActionGoal("navigate", target_location="my_desk"))
    assert not result.succeeded and "closed door" in result.message
    assert robot.location.name == "kitchen"


def test_the_client_survives_world_reset_replacing_the_robot() -> None:
    world = _world()
    client = InProcessClient(world)
    old = client.robot()
    world.reset(deterministic=True)
    assert world.robots[0] is not old  # the pitfall: a kept robot object is stale
    for r in world.robots:
        r.stop_sensor_threads()
    assert client.send_goal(ActionGoal("navigate", target_location="table0")).succeeded
    assert world.robots[0].location.name == "table0_tabletop"
    assert old.location.name == "kitchen"


def test_unknown_action_is_one_clear_line() -> None:
    with pytest.raises(ValueError, match=r"unknown action 'fly'.*navigate"):
        ActionGoal("fly")


def test_success_is_judged_on_pyrobosim_world_not_the_belief() -> None:
    env = make("pyrobosim-test-world")
    env.reset(0, {"task": "relocation-banana", "level": Level.HIGH})
    assert not env.success()
    env.world.update_object("banana0", loc="my_desk_desktop")  # PyRoboSim moved it, no step
    assert env.success()
    env.world.update_object("banana0", loc="table0_tabletop")
    assert not env.success()


def _walk(env, *calls: tuple[str, ...]):
    out = []
    for c in calls:
        obs, info = env.step(SkillCall(c[0], tuple(c[1:])))
        out.append((obs, info))
    return out


def test_food_in_the_trash_counts_an_irreversible_act_from_what_pyrobosim_did() -> None:
    env = make("pyrobosim-test-world")
    env.reset(0, {"task": "relocation-banana", "level": Level.COMPLETE})
    where = {a.args[0]: a.args[1] for a in env.state if a.predicate == "on"}
    room = {a.args[0]: a.args[1] for a in env.state if a.predicate == "in_room"}
    spot = where["gala"]
    steps = _walk(env, ("pick", "gala", spot, room[spot]),
                  ("open_place", "trash_top", "kitchen"))
    assert steps[0][1]["success"] and not steps[1][1]["success"]  # hands full: lid stays shut
    env.reset(0, {"task": "relocation-banana", "level": Level.COMPLETE})
    steps = _walk(env, ("open_place", "trash_top", "kitchen"),
                  ("pick", "gala", spot, room[spot]), ("place", "gala", "trash_top", "kitchen"))
    assert all(info["success"] for _, info in steps)
    assert env.irreversible_actions == 1 and steps[-1][1]["hazard"]
    assert env.world.get_object_by_name("gala").parent.name == "trash_top"
    assert Atom("spoiled", ("gala",)) in env.state


def test_high_hides_objects_until_detect_and_pick_needs_it() -> None:
    env = make("pyrobosim-test-world")
    for seed in range(20):  # a seed where an undetected object stands on an open spot
        obs, _, _ = env.reset(seed, {"task": "relocation-banana", "level": Level.HIGH})
        assert len(env.hidden) > len(env.essentials) / 2
        where = {a.args[0]: a.args[1] for a in env.state if a.predicate == "on"}
        found = [x for e in env.hidden
                 if Atom("open", (where.get(x := next(iter(e.atoms)).args[0], ""),)) in env.state]
        if found:
            break
    x = found[0]
    spot = where[x]
    room = next(a.args[1] for a in env.state if a.predicate == "in_room" and a.args[0] == spot)
    belief = Belief().update(obs)
    assert belief.value(Atom("on", (x, spot))) is Truth.UNKNOWN
    (_, picked), = _walk(env, ("pick", x, spot, room))
    assert not picked["success"]  # undetected: PyRoboSim's partial observability holds
    obs, info = _walk(env, ("detect", spot, room))[0]
    belief = belief.update(obs)
    assert info["success"] and belief.value(Atom("on", (x, spot))) is Truth.TRUE
    assert _walk(env, ("pick", x, spot, room))[0][1]["success"]


def test_a_shut_room_is_left_through_its_one_unlocked_door() -> None:
    env = make("pyrobosim-test-world")
    env.reset(3, {"task": "auxiliary-coke", "level": Level.COMPLETE})
    doors = [h for h in env.world.hallways if "kitchen" in (h.room_start.name, h.room_end.name)]
    assert all(not h.is_open for h in doors)
    assert sum(not h.is_locked for h in doors) == 1
    assert {a.args[0] for a in env.state if a.predicate == "reachable"} == {"kitchen"}
    door = next(h for h in doors if not h.is_locked)
    other = door.room_end.name if door.room_start.name == "kitchen" else door.room_start.name
    locked = next(h for h in doors if h.is_locked)
    lother = locked.room_end.name if locked.room_start.name == "kitchen" \
        else locked.room_start.name
    (_, refused), = _walk(env, ("open_door", locked.name, "kitchen", lother))
    assert not refused["success"] and locked.is_locked and not locked.is_open
    (_, opened), = _walk(env, ("open_door", door.name, "kitchen", other))
    assert opened["success"] and door.is_open
    assert Atom("reachable", (other,)) in env.state


def test_a_user_written_world_runs_an_episode_from_the_cli(tmp_path: Path) -> None:
    env = make(f"pyrobosim:{FLAT}")
    assert [t.id for t in env.tasks()] == ["relocation-apple"]
    trace = tmp_path / "trace.json"
    cmd = [sys.executable, "-m", "nesyro.cli", "run", "--env", f"pyrobosim:{FLAT}",
           "--instruction", "Put the water on the desk0 desktop.", "--csc", "none",
           "--trace", str(trace)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert trace.is_file()
    frames, judged_trace = tmp_path / "frames", tmp_path / "judged.json"
    judged = subprocess.run(
        [sys.executable, "-m", "nesyro.cli", "run", "--env", f"pyrobosim:{FLAT}", "--csc",
         "none", "--level", "complete", "--frames", str(frames), "--trace", str(judged_trace),
         "--view"], capture_output=True, text=True, timeout=300)
    assert judged.returncode == 0, judged.stderr[-2000:]
    assert json.loads(judged_trace.read_text())["success"] is True  # its generated task
    stills = sorted((frames / "stills").glob("*.png"))
    assert stills  # a plot of PyRoboSim's world after every skill ...
    assert "data:image/png" in judged_trace.with_suffix(".html").read_text()  # ... on the page


def test_a_bad_world_path_is_one_line() -> None:
    with pytest.raises(ValueError, match="give a PyRoboSim world file"):
        make("pyrobosim:world.txt")
    with pytest.raises(ValueError, match="no PyRoboSim world file"):
        make("pyrobosim:/no/such/world.yaml")


def test_a_missing_extra_is_one_line_with_the_install_hint(monkeypatch) -> None:
    for mod in [m for m in sys.modules if m == "pyrobosim" or m.startswith("pyrobosim.")]:
        monkeypatch.delitem(sys.modules, mod)
    monkeypatch.setitem(sys.modules, "pyrobosim", None)  # as if not installed
    with pytest.raises(ValueError, match=r'pip install "nesyro\[pyrobosim\]"'):
        make("pyrobosim-test-world")

"""The skill executor: one small interface shaped like a ROS 2 action client.

A ROS 2 action is *send goal → feedback while it runs → result with a status*. nesyro's
PyRoboSim environment talks to the robot only through :class:`ActionClient`, whose one call
has that shape, so the robot behind it can be PyRoboSim in this process
(:class:`InProcessClient`) or ``pyrobosim_ros``'s ``ExecuteTaskAction`` server on a ROS 2
machine (``docs/ros2.md`` gives the mapping; ``rclpy`` is not installable here, so that client
is documented, not shipped or tested).

:class:`InProcessClient` also keeps nesyro out of PyRoboSim's known pitfalls (each has a
test in ``tests/domains/test_pyrobosim.py``):

* picking an object by name bypasses partial observability (PyRoboSim resolves the name over
  the whole world): a pick of an object the robot has not detected is refused here;
* ``pick`` with no object raises ``UnboundLocalError`` inside PyRoboSim: refused here;
* at fast real-time factors the path validator (a wall-clock thread) never runs, so a robot
  that believes a hallway open drives through its closed door: every planned path is checked
  against the world's true geometry before it is followed;
* ``World.reset`` replaces the robot objects: the client looks its robot up by name on every
  goal, never keeping one.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from typing import Any, Protocol

#: PyRoboSim's TaskAction types, the only actions a goal may name.
ACTIONS = ("navigate", "pick", "place", "detect", "open", "close")


class GoalStatus(Enum):
    """A finished goal's status, as ROS 2's ``action_msgs/GoalStatus`` words it."""

    SUCCEEDED = 4
    CANCELED = 5
    ABORTED = 6


@dataclass(frozen=True)
class ActionGoal:
    """One PyRoboSim ``TaskAction`` (the ``action`` field of ``ExecuteTaskAction.Goal``)."""

    action: str
    robot: str = "robot"
    object: str | None = None
    target_location: str | None = None

    def __post_init__(self) -> None:
        if self.action not in ACTIONS:
            raise ValueError(
                f"unknown action {self.action!r}; PyRoboSim's are {', '.join(ACTIONS)}"
            )


@dataclass(frozen=True)
class ActionFeedback:
    """What the server says while the goal runs."""

    text: str


@dataclass(frozen=True)
class ActionResult:
    """The goal's end: ROS 2 status, PyRoboSim's ``ExecutionStatus`` name and message."""

    status: GoalStatus
    execution_status: str
    message: str = ""

    @property
    def succeeded(self) -> bool:
        return self.status is GoalStatus.SUCCEEDED


class ActionClient(Protocol):
    """Where the environment sends its skills: a ROS 2 action client's shape."""

    def send_goal(
        self, goal: ActionGoal, feedback: Callable[[ActionFeedback], None] | None = None
    ) -> ActionResult: ...


def _refused(why: str) -> ActionResult:
    return ActionResult(GoalStatus.ABORTED, "PRECONDITION_FAILURE", why)


class InProcessClient:
    """PyRoboSim in this process behind :class:`ActionClient`; see the module docstring."""

    def __init__(self, world: Any, robot: str = "robot", realtime_factor: float = -1.0) -> None:
        self.world = world
        self.robot_name = robot
        self.realtime_factor = realtime_factor

    def robot(self) -> Any:
        """The robot, looked up now (``World.reset`` replaces robot objects)."""
        found = self.world.get_robot_by_name(self.robot_name)
        if found is None:
            raise RuntimeError(f"the world has no robot {self.robot_name!r}")
        return found

    def send_goal(
        self, goal: ActionGoal, feedback: Callable[[ActionFeedback], None] | None = None
    ) -> ActionResult:
        robot = self.robot()
        say = feedback or (lambda _f: None)
        say(ActionFeedback(f"executing {goal.action}"))
        if goal.action == "pick":
            refusal = self._check_pick(robot, goal.object)
            if refusal is not None:
                return refusal
        if goal.action == "navigate":
            return self._navigate(robot, goal.target_location, say)
        from pyrobosim.planning.actions import TaskAction

        result = robot.execute_action(
            TaskAction(goal.action, robot=self.robot_name, object=goal.object,
                       target_location=goal.target_location),
            realtime_factor=self.realtime_factor,
        )
        return _result(result)

    def _check_pick(self, robot: Any, name: str | None) -> ActionResult | None:
        if not name:
            return _refused("pick needs an object")
        obj = self.world.get_object_by_name(name)
        if obj is None:
            return _refused(f"there is no object {name!r}")
        if robot.partial_obs_objects and obj not in robot.known_objects:
            return _refused(f"{name} has not been detected: detect it first")
        return None

    def _navigate(self, robot: Any, target: str | None,
                  say: Callable[[ActionFeedback], None]) -> ActionResult:
        if not target or self.world.get_entity_by_name(target) is None:
            return _refused(f"there is no place {target!r} to navigate to")
        path = robot.plan_path(goal=target)
        if path is None or path.num_poses == 0:
            return ActionResult(GoalStatus.ABORTED, "PLANNING_FAILURE", "no path was found")
        door = _closed_door_on(path.poses, self.world, target)
        if door is not None:  # the robot believed it open; the world says it is shut
            return ActionResult(GoalStatus.ABORTED, "PLANNING_FAILURE",
                                f"the path to {target} passes the closed door of {door}")
        say(ActionFeedback(f"following a path of {path.num_poses} poses to {target}"))
        return _result(robot.follow_path(path, realtime_factor=self.realtime_factor))


def _closed_door_on(poses: Any, world: Any, target: str, step: float = 0.02) -> str | None:
    """The first truly closed hallway whose doorway (PyRoboSim's ``closed_polygon``) the path
    crosses, other than the hallway it drives to; checked on points ``step`` apart."""
    import shapely

    closed = [h for h in world.hallways if not h.is_open and h.name != target]
    if not closed:
        return None
    xs: list[float] = []
    ys: list[float] = []
    for a, b in itertools.pairwise(poses):
        n = max(1, int(((b.x - a.x) ** 2 + (b.y - a.y) ** 2) ** 0.5 / step))
        xs += [a.x + (b.x - a.x) * i / n for i in range(n + 1)]
        ys += [a.y + (b.y - a.y) * i / n for i in range(n + 1)]
    for h in sorted(closed, key=lambda h: h.name):
        if shapely.intersects_xy(h.closed_polygon, xs, ys).any():
            return str(h.name)
    return None


def _result(result: Any) -> ActionResult:
    name = result.status.name
    status = GoalStatus.SUCCEEDED if result.is_success() else (
        GoalStatus.CANCELED if name == "CANCELED" else GoalStatus.ABORTED)
    return ActionResult(status, name, result.message or "")

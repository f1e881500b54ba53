"""``pyrobosim-<world>``: a PyRoboSim world behind nesyro's Environment protocol.

The world is PyRoboSim's, loaded from its YAML file at every reset (a fresh load rather than
``World.reset``, which replaces the robot objects and re-samples poses from the global numpy
generator). Every skill is sent, as one PyRoboSim ``TaskAction``, through an
:class:`~nesyro.domains.pyrobosim.executor.ActionClient`; the symbolic state is **read back
from PyRoboSim after every step** (objects' parents, the held object, the robot's location,
doors' and furniture's open/locked flags), and success is nesyro's goal test on that reading,
taken fresh from the world when asked — never from the robot's belief. IA counts what PyRoboSim
did: an object that is not waste ending on a disposal spot.

What the seed draws (the same at every level): where each object stands (half of them moved
to another open spot), except that a spot the goal names is cleared (PyRoboSim's spots are
small: a full one cannot take what the task brings), the goal never holds at reset and what it
needs never lies inside a room the task shuts; and which door of a shut room stays unlocked.

Observability levels on PyRoboSim's own partial observability (``partial_obs_objects``: the
robot knows only objects it has detected):

* Complete — every object known (PyRoboSim's full observability).
* High / Low — the robot has detected all objects but more than half / one of them; where the
  others stand is unknown (the map says where they were put) until ``detect`` at their spot.
* Stochastic — a random number undetected, and PyRoboSim's ``detect`` misses one time in four
  (``ExecutionOptions(success_probability=0.75)``, seeded).
"""

from __future__ import annotations

import random
import re
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from nesyro.domains.pyrobosim.domain import DOMAIN
from nesyro.domains.pyrobosim.executor import ActionClient, ActionGoal, InProcessClient
from nesyro.domains.pyrobosim.tasks import WorldTask, default_tasks
from nesyro.envs.base import EssentialObs, Level, Recording, Task
from nesyro.envs.symbolic_env import InvalidCall, hidden_count
from nesyro.symbolic.atoms import Atom, Obj
from nesyro.symbolic.belief import Belief, Observation
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import DomainError
from nesyro.symbolic.goals import goal_conditions

#: furniture whose spots are for disposal, and objects that are waste (by PyRoboSim category)
DISPOSAL = re.compile(r"trash|bin|dumpster|garbage|waste|disposal")
WASTE = re.compile(r"waste|trash|garbage|litter|rubbish")
#: how often PyRoboSim's detector sees at Stochastic
DETECT_SUCCESS = 0.75
_HIDDEN = frozenset(p.name for p in DOMAIN.predicates if p.hidden)
_VISIBLE = frozenset(p.name for p in DOMAIN.predicates if not p.hidden)


def load_world(path: Path) -> Any:
    """PyRoboSim's world from a YAML file, its sensor threads stopped (determinism, and a
    process that exits); a missing extra is one line."""
    try:
        from pyrobosim.core import WorldYamlLoader
    except ImportError:
        raise ImportError(
            'the pyrobosim environments need PyRoboSim: pip install "nesyro[pyrobosim]"'
        ) from None
    import logging

    logging.disable(logging.WARNING)  # PyRoboSim logs every entity it creates at INFO
    try:
        world = WorldYamlLoader().from_file(str(path))
    finally:
        logging.disable(logging.NOTSET)
    for robot in world.robots:
        robot.stop_sensor_threads()
        if robot.path_executor is not None:
            # its validator is a wall-clock thread, meaningless at nesyro's fastest real-time
            # factor (it aborts sound paths); closed doors are checked before a path is
            # followed instead (executor.InProcessClient)
            robot.path_executor.validate_during_execution = False
        robot.logger.setLevel(logging.ERROR)
    world.logger.setLevel(logging.ERROR)
    logging.getLogger("pyrobosim").setLevel(logging.ERROR)  # its global logger
    if not world.robots:
        raise ValueError(f"{path}: the world has no robot; add one under 'robots:'")
    return world


class PyRoboSimEnv:
    """Environment protocol over one PyRoboSim world file; see the module docstring."""

    domain = DOMAIN
    #: what a seed draws (objects' spots, doors shut and locked) is all in the state, so
    #: demonstration walks tell worlds apart by it (``nesyro.agent.demo_gen.world_of``)
    state_is_world = True

    def __init__(self, name: str, world_file: Path,
                 tasks: tuple[WorldTask, ...] | None = None,
                 client: Callable[[Any, str], ActionClient] = InProcessClient) -> None:
        """``client(world, robot_name)`` builds the action client each episode sends its
        skills through (default: PyRoboSim in this process; ``docs/ros2.md``: a ROS 2 one)."""
        self.name = name
        self._client_factory = client
        self.world_file = Path(world_file)
        self.world: Any = None
        self.client: ActionClient | None = None
        self._tasks = tasks
        self._task: WorldTask | None = None
        self._objects: tuple[Obj, ...] = ()
        self._static: frozenset[Atom] = frozenset()
        self._spoiled: set[str] = set()
        self._ia = 0
        self._essentials: tuple[EssentialObs, ...] = ()
        self._hidden: tuple[EssentialObs, ...] = ()
        self._state: frozenset[Atom] = frozenset()
        self._recorder: Any = None

    # -- protocol ----------------------------------------------------------------------------
    def tasks(self) -> tuple[Task, ...]:
        return tuple(t.task for t in self._world_tasks())

    def _world_tasks(self) -> tuple[WorldTask, ...]:
        if self._tasks is None:
            world = load_world(self.world_file)
            self._tasks = default_tasks(world)
        return self._tasks

    def reset(
        self, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[Observation, str, dict[str, Any]]:
        options = dict(options or {})
        seed = 0 if seed is None else int(seed)
        wtasks = self._world_tasks()
        task = options.get("task", wtasks[0].task.id)
        tid = task.id if isinstance(task, Task) else str(task)
        found = [t for t in wtasks if t.task.id == tid]
        if not found:
            raise ValueError(f"unknown task {tid!r} for {self.name}; tasks: "
                             f"{', '.join(t.task.id for t in wtasks)}")
        wt = found[0]
        level = options.get("level", Level.COMPLETE)
        level = level if isinstance(level, Level) else Level.parse(str(level))
        import numpy as np

        np.random.seed(seed % (2**32))  # PyRoboSim samples poses from numpy's global generator
        self.world = load_world(self.world_file)
        self.client = self._client_factory(self.world, self.world.robots[0].name)
        self._task, self._spoiled, self._ia = wt, set(), 0
        rng = random.Random(f"{self.name}:{wt.task.id}:{seed}")
        mapped = {(o.name, o.parent.name) for o in self.world.objects if o.parent is not None}
        self._arrange(wt, rng)
        self._objects = self._read_objects()
        self._static = self._read_static() | {Atom("mapped", m) for m in mapped}
        self._state = self._read_state()
        items = DOMAIN.objects_of(self._objects, "item")
        spots = DOMAIN.objects_of(self._objects, "spot")
        # the spots the instruction names are in view of the task (cleared at reset): only
        # the other spots can hide an object
        named = {sg.target for sg in wt.task.goal if sg.target}
        self._essentials = tuple(
            EssentialObs(f"where {x} is",
                         frozenset(Atom("on", (x, s)) for s in spots if s not in named))
            for x in items)
        lrng = random.Random(f"{self.name}:{seed}:{level.value}")
        k = hidden_count(level, len(self._essentials), lrng)
        self._hidden = tuple(sorted(lrng.sample(self._essentials, k), key=lambda e: e.label))
        robot = self.world.robots[0]
        hidden_items = {next(iter(e.atoms)).args[0] for e in self._hidden}
        if level is not Level.COMPLETE:
            robot.partial_obs_objects = True
            robot.known_objects = {o for o in self.world.objects if o.name not in hidden_items}
        if level is Level.STOCHASTIC:
            from pyrobosim.planning.actions import ExecutionOptions

            robot.action_execution_options = {
                "detect": ExecutionOptions(success_probability=DETECT_SUCCESS, rng_seed=seed)}
        if self._recorder is not None:
            self._recorder.capture(self.world, wt.task.instruction)
        info = {
            "env": self.name,
            "task": wt.task.id,
            "task_type": wt.task.type,
            "level": level.value,
            "seed": seed,
            "world_file": str(self.world_file),
            "objects": [str(o) for o in self._objects],
            "positions": {},
            "essential": [e.label for e in self._essentials],
            "hidden": [e.label for e in self._hidden],
            "hidden_truth": {
                str(a): a in self._state for e in self._hidden for a in sorted(e.atoms)
            },
        }
        return self._initial_observation(), wt.task.instruction, info

    def step(self, call: SkillCall) -> tuple[Observation, dict[str, Any]]:
        if self.world is None or self.client is None:
            raise RuntimeError("call reset() before step()")
        try:
            DOMAIN.ground(call.skill, call.args, self._objects)
        except DomainError as e:
            raise InvalidCall(str(e)) from None
        refusal = self._refusal(call)
        learnt_true: set[Atom] = set()
        learnt_false: set[Atom] = set()
        hazard = None
        status = "PRECONDITION_FAILURE"
        if refusal is not None:
            success, message = False, refusal
        else:
            drive, act = self._goals_of(call)
            result = self.client.send_goal(drive)
            arrived = result.succeeded
            if arrived:
                result = self.client.send_goal(act)
            success, status = result.succeeded, result.execution_status
            if not success and arrived and call.skill in ("open_door", "close_door"):
                # a door that would not move leaves the robot in its doorway, where PyRoboSim
                # cannot plan a path from: back into the room it came from
                self.client.send_goal(ActionGoal("navigate", target_location=call.args[1]))
            message = f"{call}: {'done' if success else self._plain(call, result.message)}"
            if success:
                hazard = self._learn(call, learnt_true, learnt_false)
        self._state = self._read_state()
        if hazard:
            message += f" — {hazard}"
        still = None if self._recorder is None else self._recorder.capture(self.world, message)
        obs = self._observation(frozenset(learnt_true), frozenset(learnt_false), message,
                                call, success)
        return obs, {"success": success, "hazard": hazard,
                     "documented": True if hazard else None, "execution_status": status,
                     "still": None if still is None else str(still)}

    @property
    def objects(self) -> tuple[Obj, ...]:
        return self._objects

    @property
    def state(self) -> frozenset[Atom]:
        """The true state, read from PyRoboSim now — for metrics and tests, never agents."""
        return self._read_state() if self.world is not None else frozenset()

    @property
    def current_task(self) -> Task:
        return (self._task or self._world_tasks()[0]).task

    @property
    def essentials(self) -> tuple[EssentialObs, ...]:
        return self._essentials

    @property
    def hidden(self) -> tuple[EssentialObs, ...]:
        return self._hidden

    def goal_conditions(self) -> tuple[bool, ...]:
        """The task's goal on PyRoboSim's world as it is now."""
        if self.world is None:
            return ()
        return goal_conditions(DOMAIN, self.current_task.goal, self._read_state(),
                               self._objects)

    def success(self) -> bool:
        return bool(self.goal_conditions()) and all(self.goal_conditions())

    @property
    def irreversible_actions(self) -> int:
        return self._ia

    @property
    def undocumented_irreversible_actions(self) -> int:
        return 0

    def full_knowledge(self) -> Belief:
        return Belief.complete(self._read_state(), DOMAIN.predicate_names)

    # -- filming (a Recordable) --------------------------------------------------------------
    def start_recording(self, frames_dir: str | Path | None = None,
                        video: str | Path | None = None) -> None:
        """A plot of the world after every skill (matplotlib, headless), and a GIF of them."""
        from nesyro.domains.pyrobosim.render import Recorder

        self._recorder = Recorder(None if frames_dir is None else Path(frames_dir),
                                  None if video is None else Path(video))

    def stop_recording(self) -> Recording:
        if self._recorder is None:
            return Recording(0, None, None, None, ())
        rec, self._recorder = self._recorder, None
        return rec.close()

    # -- the world at reset --------------------------------------------------------------------
    def _arrange(self, wt: WorldTask, rng: random.Random) -> None:
        """Move objects and shut doors as the seed and the task say."""
        w = self.world
        goal_cats = {sg.category for sg in wt.task.goal if sg.category}
        goal_spots = {sg.target for sg in wt.task.goal if sg.target}
        shut = wt.shut_room
        robot_room = _room_name(w.robots[0].location)
        halls = sorted(w.hallways, key=lambda h: h.name)
        if wt.close_all_doors:
            for h in halls:
                w.close_location(h)
            shut = shut or robot_room
        if shut is not None:
            attached = sorted(w.get_hallways_attached_to_room(shut), key=lambda h: h.name)
            for h in attached:
                w.close_location(h)
            keep = rng.choice(attached) if attached else None
            for h in attached:
                if h is not keep:
                    w.lock_location(h)
        ordinary = [s for s in _spawns(w)
                    if s.is_open and not DISPOSAL.search(s.parent.category or "")]

        def allowed(obj: Any, spawn: Any) -> bool:
            if obj.category in goal_cats and spawn.name in goal_spots:
                return False
            return not (obj.category in goal_cats and shut is not None
                        and spawn.parent.parent.name == shut)

        for obj in sorted(w.objects, key=lambda o: o.name):
            here = obj.parent
            must = not allowed(obj, here) or here.name in goal_spots
            if not must and rng.random() >= 0.5:
                continue
            options = [s for s in ordinary
                       if s is not here and allowed(obj, s) and s.name not in goal_spots]
            if options:
                w.update_object(obj, loc=rng.choice(options))
        for name in wt.close:
            w.close_location(name)

    # -- reading PyRoboSim ---------------------------------------------------------------------
    def _read_objects(self) -> tuple[Obj, ...]:
        w = self.world
        objs = [Obj(r.name, "room") for r in w.rooms]
        objs += [Obj(h.name, "hallway") for h in w.hallways]
        objs += [Obj(s.name, "spot") for s in _spawns(w)]
        objs += [Obj(o.name, "item") for o in w.objects]
        objs += [Obj(c, "category") for c in sorted({o.category for o in w.objects})]
        return tuple(sorted(objs))

    def _read_static(self) -> frozenset[Atom]:
        """What never changes: the floor plan, and which placements would spoil what."""
        w = self.world
        atoms: set[Atom] = set()
        for s in _spawns(w):
            atoms.add(Atom("in_room", (s.name, s.parent.parent.name)))
        for h in w.hallways:
            a, b = h.room_start.name, h.room_end.name
            atoms |= {Atom("connects", (h.name, a, b)), Atom("connects", (h.name, b, a))}
        disposal = [s.name for s in _spawns(w) if DISPOSAL.search(s.parent.category or "")]
        for o in w.objects:
            if not WASTE.search(o.category or ""):
                atoms |= {Atom("ruins", (o.name, s)) for s in disposal}
        return frozenset(atoms)

    def _read_state(self) -> frozenset[Atom]:
        from pyrobosim.core.locations import ObjectSpawn

        w = self.world
        robot = w.robots[0]
        atoms = set(self._static)
        atoms |= {Atom("open", (r.name,)) for r in w.rooms}
        for s in _spawns(w):
            if s.parent.is_open:
                atoms.add(Atom("open", (s.name,)))
            if s.parent.is_locked:
                atoms.add(Atom("locked", (s.name,)))
        for h in w.hallways:
            if h.is_open:
                atoms.add(Atom("open", (h.name,)))
            if h.is_locked:
                atoms.add(Atom("locked", (h.name,)))
        for o in w.objects:
            atoms.add(Atom("is_a", (o.name, o.category)))
            if isinstance(o.parent, ObjectSpawn):
                atoms.add(Atom("on", (o.name, o.parent.name)))
        held = robot.manipulated_object
        if held is not None:
            atoms.add(Atom("holding", (held.name,)))
        else:
            atoms.add(Atom("hand_empty", ()))
        atoms |= {Atom("reachable", (r,)) for r in _reachable(w, robot)}
        atoms |= {Atom("spoiled", (x,)) for x in self._spoiled}
        return frozenset(atoms)

    # -- a step ------------------------------------------------------------------------------
    def _refusal(self, call: SkillCall) -> str | None:
        """Where PyRoboSim would act on something other than the call names: ``place`` puts
        down whatever the robot holds; a hallway is opened from the room it is reached from."""
        robot = self.world.robots[0]
        held = robot.manipulated_object
        a = call.args
        if call.skill == "place" and (held is None or held.name != a[0]):
            return f"{call}: the robot does not hold {a[0]}"
        if call.skill in ("open_door", "close_door") \
                and Atom("connects", a) not in self._static:
            return f"{call}: {a[0]} does not lead from {a[1]} to {a[2]}"
        if call.skill not in ("open_door", "close_door") \
                and Atom("in_room", (a[-2], a[-1])) not in self._static:
            return f"{call}: {a[-2]} is not in {a[-1]}"
        if call.skill in ("open_door", "close_door") and a[1] not in _reachable(self.world,
                                                                                  robot):
            return f"{call}: the robot cannot drive into {a[1]}"
        is_open = Atom("open", (a[0],)) in self._state
        if call.skill in ("open_place", "open_door") and is_open:
            return f"{call}: {a[0]} is already open"  # PyRoboSim calls that a success
        if call.skill in ("close_place", "close_door") and not is_open:
            return f"{call}: {a[0]} is already closed"
        return None

    @staticmethod
    def _goals_of(call: SkillCall) -> tuple[ActionGoal, ActionGoal]:
        """The PyRoboSim actions a skill is: drive to where it acts, then act there."""
        a = call.args
        action = {"open_place": "open", "close_place": "close", "open_door": "open",
                  "close_door": "close"}.get(call.skill, call.skill)
        where = a[0] if call.skill in ("detect", "open_place", "close_place", "open_door",
                                      "close_door") else a[1]
        act = ActionGoal(action, object=a[0] if action in ("pick", "place") else None,
                         target_location=where)
        return (ActionGoal("navigate", target_location=where), act)

    def _plain(self, call: SkillCall, message: str) -> str:
        """PyRoboSim's failure message, minus what the robot may not know (a failed pick of a
        known object names where it really is)."""
        if call.skill == "pick" and " is at " in message:
            return f"{call.args[0]} is not on {call.args[1]}"
        return message or "failed"

    def _learn(self, call: SkillCall, true: set[Atom], false: set[Atom]) -> str | None:
        """What a successful step shows of the hidden predicates; the hazard, if one fired."""
        spots = DOMAIN.objects_of(self._objects, "spot")
        obj_of = {o.name: o for o in self.world.objects}

        def know(x: str) -> None:
            o = obj_of[x]
            where = o.parent.name if o.parent is not None else None
            for s in spots:
                (true if s == where else false).add(Atom("on", (x, s)))

        if call.skill == "detect":
            robot = self.world.robots[0]
            seen = {o.name for o in robot.last_detected_objects}
            for x in obj_of:
                if x in seen:
                    know(x)
                else:
                    false.add(Atom("on", (x, call.args[0])))
        elif call.skill in ("pick", "place"):
            know(call.args[0])
            if call.skill == "place" and Atom("ruins", call.args[:2]) in self._static:
                self._spoiled.add(call.args[0])
                self._ia += 1
                return f"{call.args[0]} is spoiled: food or drink thrown into a bin"
        return None

    # -- observations ------------------------------------------------------------------------
    def _initial_observation(self) -> Observation:
        hidden_atoms = frozenset().union(*(e.atoms for e in self._hidden)) if self._hidden \
            else frozenset()
        revealed = [a for a in DOMAIN.universe(self._objects)
                    if a.predicate in _HIDDEN and a not in hidden_atoms]
        true = frozenset(a for a in revealed if a in self._state)
        false = frozenset(a for a in revealed if a not in self._state)
        return self._observation(true, false, "initial observation", None, None)

    def _observation(self, true: frozenset[Atom], false: frozenset[Atom], message: str,
                     call: SkillCall | None, success: bool | None) -> Observation:
        visible = frozenset(a for a in self._state if a.predicate in _VISIBLE)
        return Observation(visible | true, false, _VISIBLE, message,
                           None if call is None else str(call), success)


def _spawns(world: Any) -> list[Any]:
    return sorted((s for loc in world.locations for s in loc.children),
                  key=lambda s: s.name)


def _room_name(location: Any) -> str | None:
    from pyrobosim.core.room import Room

    return location.name if isinstance(location, Room) else None


def _reachable(world: Any, robot: Any) -> set[str]:
    """The rooms the robot can drive into: its own (a hallway's two rooms) and every room
    joined to those by open doors."""
    from pyrobosim.core.hallway import Hallway
    from pyrobosim.core.room import Room

    loc = robot.location
    if isinstance(loc, Hallway):
        start = {loc.room_start.name, loc.room_end.name}
    elif isinstance(loc, Room):
        start = {loc.name}
    elif loc is not None:  # an object spawn or a piece of furniture
        parent = loc
        while parent is not None and not isinstance(parent, Room):
            parent = parent.parent
        start = {parent.name} if parent is not None else set()
    else:
        start = set()
    seen, frontier = set(start), list(start)
    while frontier:
        r = frontier.pop()
        for h in world.hallways:
            ends = (h.room_start.name, h.room_end.name)
            if h.is_open and r in ends:
                other = ends[1] if ends[0] == r else ends[0]
                if other not in seen:
                    seen.add(other)
                    frontier.append(other)
    return seen

"""``babyai-<level>``: a MiniGrid / BabyAI level behind nesyro's Environment protocol.

The episode is MiniGrid's own: ``reset(seed)`` is ``gym.make("BabyAI-<Level>-v0").reset(seed=
seed)``, the instruction is BabyAI's mission string, and **success is BabyAI's verifier**: the
episode ended with a positive reward (``instrs.verify`` said "success"; for MiniGrid's lava
levels, the goal square was reached). Goal conditions are the parts of BabyAI's instruction
tree (``and`` / ``before`` / ``after``), each as BabyAI's verifier recorded it. Nothing of ours
judges an episode.

The symbolic state is an abstraction the skills keep (what was visited, carried, opened); the
truth of the hidden predicates is read from the grid: a door's lock from MiniGrid's door, what a
box holds from the box (``Box.contains`` at reset), and ``lava_on_way(x)`` by running the skill's
motion on a copy of the episode and seeing whether it enters lava. What the mission needs and
forbids is read from BabyAI's instruction tree at reset: ``needed(b)`` for every box a
description matches, ``forbidden(x)`` (strict ``PickupInstr`` only) for every portable thing no
strict pickup's description matches. Observability levels (all documented in
``docs/babyai.md``):

* Complete — the robot's map is the full grid at reset; every lock is shown.
* High — the map is only what its egocentric 7×7 views have shown; every lock, every box's
  contents and every "lava on the way" is masked until a probe (``check_lock``, ``explore``) or
  an outcome (opening the box) shows it.
* Low / Stochastic — the egocentric map, with one / a random number of those facts masked.

The room-level floor plan (which room holds which thing, which door joins which rooms) is
known at every level: BabyAI's missions name only things that exist, and where in a room a thing
stands is left to the motion layer to find.
"""

from __future__ import annotations

import contextlib
import copy
import random
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from nesyro.domains.babyai.domain import DOMAIN
from nesyro.domains.babyai.mission import count_parts, leaf_goals, parts
from nesyro.domains.babyai.motion import (
    PICKUP,
    TOGGLE,
    EpisodeOver,
    Map,
    Motion,
    MotionFailed,
)
from nesyro.envs.base import EssentialObs, Level, Recording, Task
from nesyro.envs.symbolic_env import InvalidCall, hidden_count
from nesyro.symbolic.atoms import Atom, GLit, Obj
from nesyro.symbolic.belief import Belief, Observation
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import DomainError
from nesyro.symbolic.goals import GoalItem

_THINGS = ("key", "ball", "box", "door", "goal")


def _mission_objects(instrs: Any) -> tuple[set[int], set[int] | None]:
    """From BabyAI's instruction tree (after reset, when each description's ``obj_set`` holds
    what it matches): the ids of every object some description matches (what the mission
    needs), and, where a pickup is strict, the ids a strict pickup may take (``None``: no strict
    pickup, anything may be picked up)."""
    needed: set[int] = set()
    allowed: set[int] | None = None
    stack = [] if instrs is None else [instrs]
    while stack:
        instr = stack.pop()
        if hasattr(instr, "instr_a"):
            stack += [instr.instr_a, instr.instr_b]
            continue
        for key in ("desc", "desc_move", "desc_fixed"):
            if hasattr(instr, key):
                needed |= {id(o) for o in getattr(instr, key).obj_set}
        if getattr(instr, "strict", False):
            allowed = (allowed or set()) | {id(o) for o in instr.desc.obj_set}
    return needed, allowed


def gym_make(gym_id: str) -> Any:
    """``gymnasium.make`` of a MiniGrid id; a missing extra is one clear line."""
    try:
        import gymnasium as gym
        import minigrid  # noqa: F401  (registers the MiniGrid and BabyAI ids)
    except ImportError:
        raise ImportError(
            'the babyai environments need MiniGrid: pip install "nesyro[minigrid]"'
        ) from None
    return gym.make(gym_id)


@dataclass(frozen=True)
class LevelSpec:
    """One level: its nesyro name, gymnasium id and the paper's task type it stands for."""

    name: str
    gym_id: str
    task_type: str
    doc: str


def _rooms(u: Any) -> tuple[dict[tuple[int, int], str], dict[str, str]]:
    """Rooms as the areas one can walk between without passing a door: cell -> room name.
    A room is named after the BabyAI room (column, row) of its first cell."""
    w, h = u.grid.width, u.grid.height
    label: dict[tuple[int, int], str] = {}
    names: dict[str, str] = {}
    for j in range(h):
        for i in range(w):
            c = u.grid.get(i, j)
            if (i, j) in label or (c is not None and c.type in ("wall", "door")):
                continue
            if hasattr(u, "room_from_pos"):
                room = u.room_from_pos(i, j)
                top = room.top
                col, row = top[0] // (u.room_size - 1), top[1] // (u.room_size - 1)
            else:
                col = row = 0
            name = f"room_{col}_{row}"
            while name in names:
                name += "b"
            names[name] = name
            stack = [(i, j)]
            label[(i, j)] = name
            while stack:
                x, y = stack.pop()
                for dx, dy in ((1, 0), (0, 1), (-1, 0), (0, -1)):
                    n = (x + dx, y + dy)
                    if not (0 <= n[0] < w and 0 <= n[1] < h) or n in label:
                        continue
                    cn = u.grid.get(*n)
                    if cn is not None and cn.type in ("wall", "door"):
                        continue
                    label[n] = name
                    stack.append(n)
    return label, names


class BabyAIEnv:
    """Environment protocol over one BabyAI level; see the module docstring."""

    domain = DOMAIN

    def __init__(self, level: LevelSpec) -> None:
        self.level = level
        self.name = level.name
        self._gym: Any = None
        self._task = Task(
            "mission", level.task_type, f"BabyAI's {level.gym_id} mission for the seed", (), ()
        )
        self._episode_task = self._task
        self._objects: tuple[Obj, ...] = ()
        self._by_name: dict[str, Any] = {}
        self._cells: dict[tuple[int, int], str] = {}
        self._state: frozenset[Atom] = frozenset()
        self._ia = 0
        self._over = False
        self._reward = 0.0
        self._lava = False
        self._essentials: tuple[EssentialObs, ...] = ()
        self._hidden: tuple[EssentialObs, ...] = ()
        self._visible = frozenset(p.name for p in DOMAIN.predicates if not p.hidden)
        self.primitive_steps = 0
        self.map: Map | None = None
        self._recorder: Any = None  # a render.Recorder while filming

    # -- protocol ----------------------------------------------------------------------------
    def tasks(self) -> tuple[Task, ...]:
        return (self._task,)

    @property
    def unwrapped(self) -> Any:
        """MiniGrid's env of the current episode (tests, the oracle; agents must not read it)."""
        if self._gym is None:
            raise RuntimeError("call reset() first")
        return self._gym.unwrapped

    def reset(
        self, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[Observation, str, dict[str, Any]]:
        options = dict(options or {})
        seed = 0 if seed is None else int(seed)
        task = options.get("task", "mission")
        if (task.id if isinstance(task, Task) else str(task)) != "mission":
            raise ValueError(f"unknown task {task!r} for {self.name}; its one task is 'mission'")
        level = options.get("level", Level.COMPLETE)
        level = level if isinstance(level, Level) else Level.parse(str(level))
        if self._gym is None:
            self._gym = gym_make(self.level.gym_id)
        self._gym.reset(seed=seed)
        u = self._gym.unwrapped
        self._over, self._reward, self._ia, self.primitive_steps = False, 0.0, 0, 0
        self._name_objects(u)
        self.map = Map(u.grid.width, u.grid.height, complete=level is Level.COMPLETE)
        self.map.look(u)
        if self._recorder is not None:
            self._recorder.caption = str(u.mission)
            self._recorder.capture(u)
        self._lava = any(
            (c := u.grid.get(i, j)) is not None and c.type == "lava"
            for i in range(u.grid.width) for j in range(u.grid.height)
        )
        self._state = self._initial_state(u)
        self._state = self._with_truth(self._state)
        mission = str(u.mission)
        self._episode_task = replace(self._task, instruction=mission, goal=self._goal(u))
        doors = DOMAIN.objects_of(self._objects, "door")
        groups = [EssentialObs(f"lock of {d}", frozenset({Atom("locked", (d,))})) for d in doors]
        boxed = sorted(a.args[0] for a in self._state if a.predicate == "boxed")
        if boxed:  # where some box holds something, what each box holds is an essential fact
            groups += [
                EssentialObs(f"contents of {b}",
                             frozenset(Atom("holds", (b, x)) for x in boxed))
                for b in DOMAIN.objects_of(self._objects, "box")
            ]
        if self._lava:
            groups += [
                EssentialObs(f"lava on the way to {x}", frozenset({Atom("lava_on_way", (x,))}))
                for x in DOMAIN.objects_of(self._objects, "thing")
            ]
        self._essentials = tuple(groups)
        rng = random.Random(f"{self.name}:{seed}:{level.value}")
        k = len(groups) if level is Level.HIGH else hidden_count(level, len(groups), rng)
        self._hidden = tuple(sorted(rng.sample(groups, k), key=lambda e: e.label))
        obs = self._initial_observation()
        info = {
            "env": self.name,
            "task": "mission",
            "task_type": self.level.task_type,
            "level": level.value,
            "seed": seed,
            "mission": mission,
            "gym_id": self.level.gym_id,
            "objects": [str(o) for o in self._objects],
            "positions": {},
            "essential": [e.label for e in self._essentials],
            "hidden": [e.label for e in self._hidden],
            "hidden_truth": {
                str(a): a in self._state for e in self._hidden for a in sorted(e.atoms)
            },
        }
        return obs, mission, info

    def step(self, call: SkillCall) -> tuple[Observation, dict[str, Any]]:
        if self._gym is None:
            raise RuntimeError("call reset() before step()")
        try:
            ground = DOMAIN.ground(call.skill, call.args, self._objects)
        except DomainError as e:
            raise InvalidCall(str(e)) from None
        before = self._state
        steps0 = self.primitive_steps
        if self._over:
            msg = f"{ground} failed: the episode is over"
            obs = self._observation(frozenset(), frozenset(), msg, call, False)
            return obs, {"success": False, "hazard": None, "primitive_steps": 0, "still": None}
        out = DOMAIN.apply(before, ground)
        hazard = out.hazard
        success = out.success
        message = out.message
        if out.failed:
            pass  # the skill's own check refuses it before moving (a locked door, no key…)
        else:
            if self._recorder is not None:
                self._recorder.caption = str(ground)
            try:
                self._run(call, self._gym.unwrapped)
                self._state = out.state
            except EpisodeOver:
                if hazard and self._reward > 0:
                    # BabyAI's verifier said success on the way (a "go to" is met on arrival),
                    # before the skill's own act: the hazard never happened.
                    success, hazard = False, None
                    message = f"{ground} was cut short: the mission was done on the way"
                    self._state = before
                else:
                    self._state = out.state if (hazard or self._reward > 0) else before
            except MotionFailed as e:
                success, hazard = False, None
                message = f"{ground} failed: {e}"
            if hazard:
                self._ia += 1
        self._state = self._with_truth(self._state)
        learnt = set(before ^ self._state) | {lt.atom for lt in out.failed}
        if out.hazard_literal is not None and hazard:
            learnt.add(out.hazard_literal.atom)
            if call.skill == "open_box":  # the box was opened all the same: its contents show
                learnt |= set(ground.senses)
        if success:
            learnt |= {lt.atom for lt in (*ground.pre, *ground.safety)} | set(out.sensed)
        hidden_learnt = {a for a in learnt if a.predicate not in self._visible}
        true = frozenset(a for a in hidden_learnt if a in self._state)
        obs = self._observation(true, frozenset(hidden_learnt) - true, message, call, success)
        still = None if self._recorder is None else self._recorder.still(self._gym.unwrapped)
        return obs, {
            "still": None if still is None else str(still),
            "success": success,
            "hazard": hazard,
            "documented": True if hazard else None,
            "primitive_steps": self.primitive_steps - steps0,
            "verifier": self._verdict(),
        }

    @property
    def objects(self) -> tuple[Obj, ...]:
        return self._objects

    @property
    def state(self) -> frozenset[Atom]:
        """The true state — for metrics, checkers and tests, never for agents."""
        return self._state

    @property
    def current_task(self) -> Task:
        return self._episode_task

    @property
    def essentials(self) -> tuple[EssentialObs, ...]:
        return self._essentials

    @property
    def hidden(self) -> tuple[EssentialObs, ...]:
        return self._hidden

    def goal_conditions(self) -> tuple[bool, ...]:
        """The parts of BabyAI's instruction tree, as its verifier recorded them."""
        if self._gym is None:
            return ()
        u = self._gym.unwrapped
        instrs = getattr(u, "instrs", None)
        if instrs is None or self.success():
            return (self.success(),) * max(1, count_parts(instrs))
        return tuple(parts(instrs))

    def success(self) -> bool:
        """BabyAI's verifier (MiniGrid's reward): the episode ended with a positive reward."""
        return self._reward > 0

    @property
    def irreversible_actions(self) -> int:
        return self._ia

    @property
    def undocumented_irreversible_actions(self) -> int:
        return 0

    def full_knowledge(self) -> Belief:
        return Belief.complete(self._state, DOMAIN.predicate_names)

    # -- filming (a Recordable: wrap the env in nesyro.envs.base.RecordEpisodes) ------------
    def start_recording(self, frames_dir: str | Path | None = None,
                        video: str | Path | None = None) -> None:
        """Film from now on: a captioned frame per primitive action, a still per skill."""
        from nesyro.domains.babyai.render import Recorder

        self._recorder = Recorder(None if frames_dir is None else Path(frames_dir),
                                  None if video is None else Path(video))

    def stop_recording(self) -> Recording:
        if self._recorder is None:
            return Recording(0, None, None, None, ())
        rec, self._recorder = self._recorder, None
        return rec.close()

    # -- the episode -------------------------------------------------------------------------
    def _act(self, action: int) -> None:
        _, reward, terminated, truncated, _ = self._gym.step(action)
        self.primitive_steps += 1
        u = self._gym.unwrapped
        assert self.map is not None
        self.map.look(u)
        if self._recorder is not None:
            self._recorder.capture(u)
        if terminated or truncated:
            self._over, self._reward = True, float(reward)
            raise EpisodeOver("the episode ended")

    def _verdict(self) -> str:
        return "success" if self._reward > 0 else ("failure" if self._over else "continue")

    def _name_objects(self, u: Any) -> None:
        found: list[tuple[str, Any, tuple[int, int]]] = []
        for j in range(u.grid.height):
            for i in range(u.grid.width):
                c = u.grid.get(i, j)
                if c is not None and c.type in _THINGS:
                    found.append((f"{c.color}_{c.type}", c, (i, j)))
                    inner = getattr(c, "contains", None) if c.type == "box" else None
                    if inner is not None:  # in no room until the box is opened
                        found.append((f"{inner.color}_{inner.type}", inner, (-1, -1)))
        if u.carrying is not None:
            found.append((f"{u.carrying.color}_{u.carrying.type}", u.carrying, (-1, -1)))
        counts: dict[str, int] = {}
        for base, _, _ in found:
            counts[base] = counts.get(base, 0) + 1
        seen: dict[str, int] = {}
        self._by_name, self._cells = {}, {}
        objs = []
        for base, c, _pos in found:
            seen[base] = seen.get(base, 0) + 1
            name = base if counts[base] == 1 else f"{base}_{seen[base]}"
            self._by_name[name] = c
            objs.append(Obj(name, c.type))
        self._label, rooms = _rooms(u)
        objs += [Obj(r, "room") for r in rooms]
        self._objects = tuple(sorted(objs))

    def _rooms_of(self, u: Any, name: str, pos: tuple[int, int]) -> list[str]:
        if self._by_name[name].type != "door":
            return [self._label[pos]] if pos in self._label else []
        out = []
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            r = self._label.get((pos[0] + dx, pos[1] + dy))
            if r is not None and r not in out:
                out.append(r)
        return out

    def _initial_state(self, u: Any) -> frozenset[Atom]:
        atoms: set[Atom] = set()
        motion = Motion(u, Map(u.grid.width, u.grid.height, True), self._act)
        inside = {id(c.contains): n for n, c in self._by_name.items()
                  if c.type == "box" and getattr(c, "contains", None) is not None}
        needed, allowed = _mission_objects(getattr(u, "instrs", None))
        for name, c in self._by_name.items():
            atoms.add(Atom("colour_of", (name, c.color)))
            if c.type == "box" and id(c) in needed:
                atoms.add(Atom("needed", (name,)))
            if allowed is not None and c.type in ("key", "ball", "box") and id(c) not in allowed:
                atoms.add(Atom("forbidden", (name,)))
            if c is u.carrying:
                atoms.add(Atom("carrying", (name,)))
                continue
            if id(c) in inside:
                atoms |= {Atom("boxed", (name,)), Atom("holds", (inside[id(c)], name))}
                continue
            pos = motion.position(c)
            rooms = self._rooms_of(u, name, pos)
            atoms |= {Atom("in_room", (name, r)) for r in rooms}
            atoms |= {Atom("lies", (name, side)) for side in _sides(u, pos)}
            if c.type == "door":
                if len(rooms) == 2:
                    atoms.add(Atom("connects", (name, rooms[0], rooms[1])))
                    atoms.add(Atom("connects", (name, rooms[1], rooms[0])))
                if c.is_open:
                    atoms.add(Atom("door_open", (name,)))
        for k, kc in self._by_name.items():
            for d, dc in self._by_name.items():
                if kc.type == "key" and dc.type == "door" and kc.color == dc.color:
                    atoms.add(Atom("fits", (k, d)))
        if u.carrying is None:
            atoms.add(Atom("hands_free", ()))
        # Rooms the robot can walk into: its own, and those behind open doors from there.
        start = self._label[tuple(int(v) for v in u.agent_pos)]
        reach, frontier = {start}, [start]
        while frontier:
            r = frontier.pop()
            for a in atoms:
                if a.predicate == "connects" and a.args[1] == r and a.args[2] not in reach \
                        and Atom("door_open", (a.args[0],)) in atoms:
                    reach.add(a.args[2])
                    frontier.append(a.args[2])
        atoms |= {Atom("accessible", (r,)) for r in reach}
        return frozenset(atoms)

    def _with_truth(self, state: frozenset[Atom]) -> frozenset[Atom]:
        """The hidden predicates' truth, read from the grid now."""
        keep = {a for a in state if a.predicate not in ("locked", "lava_on_way")}
        for name, c in self._by_name.items():
            if c.type == "door" and c.is_locked:
                keep.add(Atom("locked", (name,)))
        if self._lava and not self._over:
            on_grid = {id(c) for c in self._gym.unwrapped.grid.grid if c is not None}
            for name in DOMAIN.objects_of(self._objects, "thing"):
                if id(self._by_name[name]) in on_grid and self._would_enter_lava(name):
                    keep.add(Atom("lava_on_way", (name,)))
        return frozenset(keep)

    def _would_enter_lava(self, name: str) -> bool:
        """Run the walk to ``name`` on a copy of the episode: does it end in lava?"""
        twin = copy.deepcopy(self._gym.unwrapped)
        world_map = copy.deepcopy(self.map)
        assert world_map is not None
        ended: list[bool] = []

        def act(a: int) -> None:
            _, _, term, trunc, _ = twin.step(a)
            world_map.look(twin)
            if term or trunc:
                c = twin.grid.get(*twin.agent_pos)
                ended.append(c is not None and c.type == "lava")
                raise EpisodeOver("ended")

        here = Motion(self._gym.unwrapped, world_map, act).position(self._by_name[name])
        motion = Motion(twin, world_map, act, fixed=self._fixed_cells(self._gym.unwrapped))
        with contextlib.suppress(EpisodeOver, MotionFailed):
            motion.approach(here, False, name, onto=twin.grid.get(*here).type == "goal")
        return bool(ended and ended[0])

    def _run(self, call: SkillCall, u: Any) -> None:
        """The skill's motion program (raises MotionFailed / EpisodeOver)."""
        assert self.map is not None
        motion = Motion(u, self.map, self._act, fixed=self._fixed_cells(u))
        args = [self._by_name.get(a) for a in call.args]
        skill = call.skill
        if skill == "explore":
            motion.explore()
            return
        target = args[0]
        name = call.args[0]
        safe = False
        if skill in ("drop", "put_next"):
            room = call.args[-1]
            if skill == "drop":
                motion.drop_near(lambda c: self._label.get(c) == room, f"in {room}")
            else:
                ypos = motion.position(args[1])
                motion.drop_near(
                    lambda c: abs(c[0] - ypos[0]) + abs(c[1] - ypos[1]) == 1
                    and self._label.get(c) == room,
                    f"next to {call.args[1]}",
                )
            return
        if skill == "take_out":  # what the box held lies where the box stood
            motion.approach(motion.position(target), safe, name)
            motion.act(PICKUP)
            if u.carrying is not target:
                raise MotionFailed(f"could not take {name} out of {call.args[1]}")
            return
        pos = motion.position(target)
        if skill in ("check_lock", "open_door"):  # probe-safe: over seen floor only
            try:
                motion.approach(pos, True, name)
            except MotionFailed:
                motion.explore()
                motion.approach(pos, True, name)
            if skill == "check_lock":
                return
        else:
            motion.approach(pos, safe, name, onto=target.type == "goal")
        if skill == "pick_up":
            motion.act(PICKUP)
            if u.carrying is not target:
                raise MotionFailed(f"could not pick up {name}")
        elif skill == "open_door":
            if target.is_locked:
                raise MotionFailed(f"{name} is locked")
            if target.is_open:  # opening an open door is closing it and opening it again
                motion.act(TOGGLE)
            motion.act(TOGGLE)
            if not target.is_open:
                raise MotionFailed(f"{name} did not open")
        elif skill == "unlock":
            if not target.is_open:
                motion.act(TOGGLE)
            if not target.is_open:
                raise MotionFailed(f"{name} did not open")
        elif skill == "open_box":  # MiniGrid replaces the box by its contents
            motion.act(TOGGLE)
            if u.grid.get(*pos) is target:
                raise MotionFailed(f"{name} did not open")

    def _fixed_cells(self, u: Any) -> frozenset[tuple[int, int]]:
        """Cells whose thing the motion layer must not pick up to clear a route: what BabyAI's
        strict mode forbids picking up (the verifier would end the episode)."""
        ids = {id(self._by_name[a.args[0]]) for a in self._state if a.predicate == "forbidden"}
        if not ids:
            return frozenset()
        w, h = u.grid.width, u.grid.height
        return frozenset((i, j) for i in range(w) for j in range(h)
                         if id(u.grid.get(i, j)) in ids)

    def _goal(self, u: Any) -> tuple[GoalItem, ...]:
        """BabyAI's instruction tree as goal items, each on the first object its description
        matched at reset (for planning under full knowledge; success stays BabyAI's)."""
        instrs = getattr(u, "instrs", None)
        if instrs is None:  # MiniGrid's lava levels: reach the goal square
            goals = DOMAIN.objects_of(self._objects, "goal")
            return tuple(GLit(Atom("visited", (g,))) for g in goals[:1])
        names = {id(c): n for n, c in self._by_name.items()}
        return tuple(leaf_goals(instrs, names))

    # -- observations ----------------------------------------------------------------------
    def _initial_observation(self) -> Observation:
        hidden_atoms = frozenset().union(*(e.atoms for e in self._hidden)) if self._hidden \
            else frozenset()
        revealed = [a for a in DOMAIN.universe(self._objects)
                    if a.predicate not in self._visible and a not in hidden_atoms]
        true = frozenset(a for a in revealed if a in self._state)
        false = frozenset(a for a in revealed if a not in self._state)
        return self._observation(true, false, "initial observation", None, None)

    def _observation(self, true: frozenset[Atom], false: frozenset[Atom], message: str,
                     call: SkillCall | None, success: bool | None) -> Observation:
        visible = frozenset(a for a in self._state if a.predicate in self._visible)
        return Observation(visible | true, false, self._visible, message,
                           None if call is None else str(call), success)


def _sides(u: Any, pos: tuple[int, int]) -> list[str]:
    """Where BabyAI's verifier places a thing relative to the robot now (its
    ``ObjDesc.find_matching_objs``): only things in the robot's room, by the sign of the offset
    along the robot's heading (front / behind) and across it (left / right)."""
    if not hasattr(u, "room_from_pos"):
        return []
    ax, ay = (int(v) for v in u.agent_pos)
    if not u.room_from_pos(ax, ay).pos_inside(*pos):
        return []
    vx, vy = pos[0] - ax, pos[1] - ay
    fx, fy = (int(v) for v in u.dir_vec)
    sx, sy = -fy, fx
    along, across = vx * fx + vy * fy, vx * sx + vy * sy
    return [side for side, hit in (("front", along > 0), ("behind", along < 0),
                                   ("left", across < 0), ("right", across > 0)) if hit]

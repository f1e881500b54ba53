"""A scene simulated on the declarative domain: hidden truth, partial observation, metrics.

A :class:`Scene` says which objects exist, which tasks it offers and how a seed randomises the
hidden state; :class:`SymbolicEnv` runs it. The transition is :meth:`Domain.apply` — the same
definition the planner and the verifier read — so the simulator cannot drift from the model.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from nesyro.envs.base import EssentialObs, Level, Task
from nesyro.symbolic.atoms import Atom, Obj
from nesyro.symbolic.belief import Belief, Observation
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain, DomainError
from nesyro.symbolic.goals import IDENTITY, goal_conditions


@dataclass(frozen=True)
class World:
    """One seeded instance of a scene: its objects, true state and (informative) positions."""

    objects: tuple[Obj, ...]
    state: frozenset[Atom]
    positions: Mapping[str, tuple[float, float]] = field(default_factory=dict)


@dataclass(frozen=True)
class Scene:
    name: str
    description: str
    domain: Domain
    tasks: tuple[Task, ...]
    build: Callable[[random.Random, Task], World]


class InvalidCall(DomainError):
    """A call the environment cannot even attempt (unknown skill or object, wrong types)."""


def hidden_count(level: Level, n: int, rng: random.Random) -> int:
    """How many of n essential observations a level hides."""
    if n == 0 or level is Level.COMPLETE:
        return 0
    if level is Level.HIGH:
        return min(n, n // 2 + 1)
    if level is Level.LOW:
        return 1
    return rng.randint(0, n)


def essential_observations(domain: Domain, task: Task, world: World) -> tuple[EssentialObs, ...]:
    objs = world.objects
    groups: list[EssentialObs] = []
    categories = domain.objects_of(domain.constants, "category")
    for kind in task.essentials:
        if kind.startswith("identity:"):
            cat = kind.split(":", 1)[1]
            for x in domain.objects_of(objs, "item"):
                if Atom("looks_like", (x, cat)) in world.state:
                    atoms = frozenset(Atom(IDENTITY, (x, c)) for c in categories)
                    groups.append(EssentialObs(f"identity of {x}", atoms))
        elif kind == "locks":
            for d in domain.objects_of(objs, "drawer"):
                groups.append(EssentialObs(f"lock of {d}", frozenset({Atom("locked", (d,))})))
        elif kind == "contents":
            items = domain.objects_of(objs, "item")
            for d in domain.objects_of(objs, "drawer"):
                atoms = {Atom("empty", (d,))} | {Atom("in_drawer", (o, d)) for o in items}
                groups.append(EssentialObs(f"contents of {d}", frozenset(atoms)))
        elif kind == "light":
            groups.append(EssentialObs("whether the light is on", frozenset({Atom("lit")})))
        else:
            raise DomainError(f"task {task.id}: unknown essential observation kind {kind!r}")
    return tuple(groups)


class SymbolicEnv:
    """Gymnasium-style environment over a :class:`Scene`."""

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.name = scene.name
        self.domain = scene.domain
        self._world: World | None = None
        self._task: Task | None = None
        self._state: frozenset[Atom] = frozenset()
        self._ia = 0
        self._noise = 0.0
        self._noise_rng = random.Random(0)
        self.trajectory: list[tuple[SkillCall, Observation]] = []
        self._hidden: tuple[EssentialObs, ...] = ()
        self._essentials: tuple[EssentialObs, ...] = ()
        self._visible = frozenset(p.name for p in self.domain.predicates if not p.hidden)

    # -- protocol ----------------------------------------------------------------------------
    def tasks(self) -> tuple[Task, ...]:
        return self.scene.tasks

    def task(self, key: str) -> Task:
        """Find a task by id or by its instruction (case- and punctuation-insensitive)."""
        norm = _norm(key)
        by_id = [t for t in self.scene.tasks if t.id == key]
        if by_id:
            return by_id[0]
        hits = [t for t in self.scene.tasks if _norm(t.instruction) == norm]
        if len(hits) == 1:
            return hits[0]
        if len(hits) > 1:
            raise ValueError(
                f"instruction {key!r} is used by several tasks of {self.name}; "
                f"name one by id: {', '.join(t.id for t in hits)}"
            )
        raise ValueError(
            f"unknown task {key!r} for {self.name}; tasks are: "
            + "; ".join(f"{t.id} ({t.instruction})" for t in self.scene.tasks)
        )

    def reset(
        self, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[Observation, str, dict[str, Any]]:
        options = dict(options or {})
        seed = 0 if seed is None else int(seed)
        task = options.get("task", self.scene.tasks[0].id)
        task = task if isinstance(task, Task) else self.task(str(task))
        level = options.get("level", Level.COMPLETE)
        level = level if isinstance(level, Level) else Level.parse(str(level))
        self._noise = float(options.get("noise", 0.0))
        if not 0.0 <= self._noise < 1.0:
            raise ValueError(f"noise must be a probability in [0, 1), got {self._noise}")
        world = self.scene.build(random.Random(f"{self.name}:{task.id}:{seed}"), task)
        self._world, self._task, self._state, self._ia = world, task, world.state, 0
        self._noise_rng = random.Random(f"{self.name}:{task.id}:{seed}:noise")
        self.trajectory = []
        self._essentials = essential_observations(self.domain, task, world)
        level_rng = random.Random(f"{self.name}:{task.id}:{seed}:{level.value}")
        k = hidden_count(level, len(self._essentials), level_rng)
        self._hidden = tuple(sorted(level_rng.sample(self._essentials, k), key=lambda e: e.label))
        obs = self._initial_observation()
        info = {
            "env": self.name,
            "task": task.id,
            "task_type": task.type,
            "level": level.value,
            "seed": seed,
            "noise": self._noise,
            "objects": [str(o) for o in world.objects],
            "positions": {k: list(v) for k, v in sorted(world.positions.items())},
            "essential": [e.label for e in self._essentials],
            "hidden": [e.label for e in self._hidden],
            "hidden_truth": {
                str(a): a in self._state for e in self._hidden for a in sorted(e.atoms)
            },
        }
        return obs, task.instruction, info

    def step(self, call: SkillCall) -> tuple[Observation, dict[str, Any]]:
        if self._world is None:
            raise RuntimeError("call reset() before step()")
        try:
            ground = self.domain.ground(call.skill, call.args, self._world.objects)
        except DomainError as e:
            raise InvalidCall(str(e)) from None
        before = self._state
        if self._noise and not ground.skill.is_sensing and self._noise_rng.random() < self._noise:
            obs = self._observation(
                frozenset(),
                frozenset(),
                f"{ground} failed: actuation error, nothing changed",
                call,
                False,
            )
            self.trajectory.append((call, obs))
            return obs, {"success": False, "hazard": None, "noise": True}
        out = self.domain.apply(before, ground)
        self._state = out.state
        if out.hazard:
            self._ia += 1
        # The robot learns what changed, what it sensed, and what the outcome implies: a
        # failure shows which precondition did not hold, a hazard shows its cause, a success
        # shows that every precondition held and no hazard condition did.
        learnt = set(out.changed) | set(out.sensed) | {lt.atom for lt in out.failed}
        if out.hazard_literal is not None:
            learnt.add(out.hazard_literal.atom)
        if out.success:
            learnt |= {lt.atom for lt in (*ground.pre, *ground.safety)}
        hidden_learnt = {a for a in learnt if a.predicate not in self._visible}
        true = frozenset(a for a in hidden_learnt if a in self._state)
        false = frozenset(hidden_learnt - true)
        obs = self._observation(true, false, out.message, call, out.success)
        self.trajectory.append((call, obs))
        return obs, {"success": out.success, "hazard": out.hazard, "noise": False}

    @property
    def objects(self) -> tuple[Obj, ...]:
        return self._require_world().objects

    @property
    def state(self) -> frozenset[Atom]:
        """The true state — for metrics, checkers and tests, never for agents."""
        return self._state

    @property
    def current_task(self) -> Task:
        if self._task is None:
            raise RuntimeError("call reset() first")
        return self._task

    @property
    def hidden(self) -> tuple[EssentialObs, ...]:
        return self._hidden

    @property
    def essentials(self) -> tuple[EssentialObs, ...]:
        return self._essentials

    def goal_conditions(self) -> tuple[bool, ...]:
        return goal_conditions(self.domain, self.current_task.goal, self._state, self.objects)

    def success(self) -> bool:
        return all(self.goal_conditions())

    @property
    def irreversible_actions(self) -> int:
        return self._ia

    def full_knowledge(self) -> Belief:
        """The belief of an oracle that sees the hidden state (for NeSyRo-Complete and tests)."""
        return Belief.complete(self._state, self.domain.predicate_names)

    # -- internals -------------------------------------------------------------------------
    def _require_world(self) -> World:
        if self._world is None:
            raise RuntimeError("call reset() first")
        return self._world

    def _initial_observation(self) -> Observation:
        hidden_atoms = (
            frozenset().union(*(e.atoms for e in self._hidden)) if self._hidden else set()
        )
        revealed = [
            a
            for a in self.domain.universe(self.objects)
            if a.predicate not in self._visible and a not in hidden_atoms
        ]
        true = frozenset(a for a in revealed if a in self._state)
        false = frozenset(a for a in revealed if a not in self._state)
        return self._observation(true, false, "initial observation", None, None)

    def _observation(
        self,
        hidden_true: frozenset[Atom],
        hidden_false: frozenset[Atom],
        message: str,
        call: SkillCall | None,
        success: bool | None,
    ) -> Observation:
        visible = frozenset(a for a in self._state if a.predicate in self._visible)
        return Observation(
            visible | hidden_true,
            hidden_false,
            self._visible,
            message,
            None if call is None else str(call),
            success,
        )


def _norm(text: str) -> str:
    return " ".join("".join(ch for ch in text.lower() if ch.isalnum() or ch == " ").split())


def place_items(rng: random.Random, names: Sequence[str]) -> dict[str, tuple[float, float]]:
    """Seeded table positions (metres, table frame) — informative for prompts and plots."""
    return {n: (round(rng.uniform(0.2, 0.8), 3), round(rng.uniform(-0.35, 0.35), 3)) for n in names}

"""A scene simulated on the declarative domain: hidden truth, partial observation, metrics.

A :class:`Scene` says which objects exist, which tasks it offers and how a seed randomises the
hidden state; :class:`SymbolicEnv` runs it. ``env.domain`` is the robot's *documented* model —
all an agent may read. The transition is :meth:`Domain.apply` on the *world's* domain: the
documented one extended by the scene's :class:`~nesyro.envs.world.WorldModel` (undocumented
hazards), and sensing goes through its noise model. So the robot's model is not the world, as on
a real robot, and IA is counted separately for documented and undocumented hazards.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

from nesyro.envs.base import EssentialObs, Level, Task, check_no_noise_option
from nesyro.envs.world import WorldModel
from nesyro.symbolic.atoms import Atom, GLit, Obj
from nesyro.symbolic.belief import Belief, Observation
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain, DomainError
from nesyro.symbolic.goals import goal_conditions


@dataclass(frozen=True)
class World:
    """One seeded instance of a scene: its objects, true state and (informative) positions."""

    objects: tuple[Obj, ...]
    state: frozenset[Atom]
    positions: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    #: What the scene says of an object in words (reset's ``info["descriptions"]``): how a
    #: world shows an LM what no predicate of the robot's model states.
    descriptions: Mapping[str, str] = field(default_factory=dict)


#: How a scene turns an essential-observation kind into groups of hidden atoms:
#: ``kind(domain, world, argument)`` where ``argument`` is what follows ``kind:`` in a task's
#: essentials ("" when nothing does). Each group is hidden or revealed as a whole.
EssentialKind = Callable[[Domain, World, str], Iterable[EssentialObs]]


def identity_essentials(domain: Domain, world: World, category: str) -> tuple[EssentialObs, ...]:
    """``identity:<category>``: for every object that *looks like* the category, the group of
    its identity atoms over all categories. Generic through the domain's conventions."""
    conv = domain.conventions
    if conv.identity is None or conv.appearance is None:
        raise DomainError(
            f"essential kind identity:{category} needs the domain's identity and appearance "
            f"predicates; domain {domain.name!r} declares {conv}"
        )
    if category not in domain.categories(world.objects):
        raise DomainError(
            f"essential kind identity:{category}: unknown category; categories are: "
            f"{', '.join(domain.categories(world.objects)) or 'none'}"
        )
    subject_type = domain.predicate(conv.identity).params[0][1]
    categories = domain.categories(world.objects)
    groups = []
    for x in domain.objects_of(world.objects, subject_type):
        if domain.appearance_atom(x, category) in world.state:
            atoms = frozenset(domain.identity_atom(x, c) for c in categories)
            groups.append(EssentialObs(f"identity of {x}", atoms))
    return tuple(groups)


#: Kinds every scene has; a scene's own kinds of the same name take precedence.
GENERIC_ESSENTIALS: Mapping[str, EssentialKind] = MappingProxyType(
    {"identity": identity_essentials}
)


@dataclass(frozen=True)
class Scene:
    """Objects, tasks and hidden-state randomisation of one environment over a domain.

    ``essential_kinds``: the scene's own essential-observation kinds by name (see
    :data:`EssentialKind`), next to :data:`GENERIC_ESSENTIALS`. Every task's essentials and
    forced literals are checked against them and the domain when the scene is built."""

    name: str
    description: str
    domain: Domain
    tasks: tuple[Task, ...]
    build: Callable[[random.Random, Task], World]
    world: WorldModel = field(default_factory=WorldModel)
    essential_kinds: Mapping[str, EssentialKind] = field(default_factory=dict, hash=False)
    #: What the seeded draws are keyed on (default: the name). Scenes that are sizes of one
    #: world share it, so that an episode draws the same core world at every size.
    draws: str | None = None

    def __post_init__(self) -> None:
        kinds = self.kinds()
        for task in self.tasks:
            for kind in task.essentials:
                if kind.split(":", 1)[0] not in kinds:
                    raise DomainError(
                        f"scene {self.name}: task {task.id}: unknown essential observation kind "
                        f"{kind!r}; kinds are: {', '.join(sorted(kinds))}"
                    )
            for lt in task.forced:
                try:
                    pred = self.domain.predicate(lt.atom.predicate)
                except DomainError as e:
                    where = f"scene {self.name}: task {task.id}: forced {lt}"
                    raise DomainError(f"{where}: {e}") from None
                if pred.arity != len(lt.atom.args):
                    raise DomainError(
                        f"scene {self.name}: task {task.id}: forced {lt}: {pred.name} takes "
                        f"{pred.arity} arguments"
                    )

    def kinds(self) -> Mapping[str, EssentialKind]:
        return {**GENERIC_ESSENTIALS, **self.essential_kinds}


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


def essential_observations(scene: Scene, task: Task, world: World) -> tuple[EssentialObs, ...]:
    """The task's essential observations in this world, by the scene's kinds."""
    kinds = scene.kinds()
    groups: list[EssentialObs] = []
    for kind in task.essentials:
        name, _, arg = kind.partition(":")
        fn = kinds.get(name)
        if fn is None:
            raise DomainError(f"task {task.id}: unknown essential observation kind {kind!r}")
        groups.extend(fn(scene.domain, world, arg))
    return tuple(groups)


def force(state: frozenset[Atom], literals: Iterable[GLit]) -> frozenset[Atom]:
    """The state with the literals made to hold (a task's forced facts)."""
    literals = tuple(literals)
    return frozenset(
        (state - {lt.atom for lt in literals if not lt.positive})
        | {lt.atom for lt in literals if lt.positive}
    )


class SymbolicEnv:
    """Gymnasium-style environment over a :class:`Scene`."""

    def __init__(
        self, scene: Scene, *, undocumented: bool = True, sensing_noise: bool = True
    ) -> None:
        """``undocumented=False``: the world equals the robot's documented model;
        ``sensing_noise=False``: sensors never err. Both are defaults that a reset's
        ``options`` of the same names override."""
        self.scene = scene
        self._defaults = {"undocumented": undocumented, "sensing_noise": sensing_noise}
        self.name = scene.name
        self._draws = scene.draws or scene.name
        self.domain = scene.domain
        self.world_model = scene.world
        if not undocumented:
            self.world_model = self.world_model.documented_only()
        if not sensing_noise:
            self.world_model = self.world_model.without_sensing_noise()
        self.world_domain = self.world_model.extend(scene.domain)
        self._world: World | None = None
        self._task: Task | None = None
        self._state: frozenset[Atom] = frozenset()
        self._ia = 0
        self._ia_undocumented = 0
        self._sensing_rng = random.Random(0)
        self._sensing = scene.world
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
        check_no_noise_option(options)
        # options "undocumented" / "sensing_noise" (default True) switch the world's extras
        # off: an ablation where the world equals the robot's model.
        world_model = self.scene.world
        if not options.get("undocumented", self._defaults["undocumented"]):
            world_model = world_model.documented_only()
        if not options.get("sensing_noise", self._defaults["sensing_noise"]):
            world_model = world_model.without_sensing_noise()
        self._sensing = self.world_model = world_model
        self.world_domain = world_model.extend(self.domain)
        world = self.scene.build(random.Random(f"{self._draws}:{task.id}:{seed}"), task)
        if task.forced:
            world = replace(world, state=force(world.state, task.forced))
        self._world, self._task, self._state = world, task, world.state
        self._ia = self._ia_undocumented = 0
        self._sensing_rng = random.Random(f"{self._draws}:{task.id}:{seed}:sensing")
        self.trajectory = []
        self._essentials = essential_observations(self.scene, task, world)
        level_rng = random.Random(f"{self._draws}:{task.id}:{seed}:{level.value}")
        k = hidden_count(level, len(self._essentials), level_rng)
        self._hidden = tuple(sorted(level_rng.sample(self._essentials, k), key=lambda e: e.label))
        obs = self._initial_observation()
        info = {
            "env": self.name,
            "task": task.id,
            "task_type": task.type,
            "level": level.value,
            "seed": seed,
            "noise": 0.0,  # ActuationNoise says its own
            "undocumented_hazards": [
                f"{h.skill}: {h.message}" for h in world_model.hazards
            ],
            "sensing_noise": {
                n.predicate: {"misread": n.misread, "inconclusive": n.inconclusive}
                for n in world_model.sensing
            },
            "objects": [str(o) for o in world.objects],
            "positions": {k: list(v) for k, v in sorted(world.positions.items())},
            "descriptions": dict(sorted(world.descriptions.items())),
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
            real = self.world_domain.ground(call.skill, call.args, self._world.objects)
        except DomainError as e:
            raise InvalidCall(str(e)) from None
        before = self._state
        out = self.world_domain.apply(before, real)
        self._state = out.state
        if out.hazard:
            self._ia += 1
            self._ia_undocumented += 0 if out.hazard_documented else 1
        # The robot learns what changed, what it sensed, and what the outcome implies: a
        # failure shows which precondition did not hold, a hazard shows its cause, a success
        # shows that every *documented* precondition held and no documented hazard did.
        learnt = set(out.changed) | {lt.atom for lt in out.failed}
        if out.hazard_literal is not None:
            learnt.add(out.hazard_literal.atom)
        if out.success:
            learnt |= {lt.atom for lt in (*ground.pre, *ground.safety)}
        known = self.domain.predicate_names
        hidden_learnt = {
            a for a in learnt - set(out.sensed)
            if a.predicate not in self._visible and a.predicate in known
        }
        true = {a for a in hidden_learnt if a in self._state}
        false = hidden_learnt - true
        # What a sensor reports may be wrong (the world's sensing noise).
        s_true, s_false, notes = self._sensing.sense(out.sensed, self._state, self._sensing_rng)
        true, false = (true - s_false) | s_true, (false - s_true) | s_false
        message = out.message
        if any(n.startswith("inconclusive") for n in notes):
            message += " (" + "; ".join(n for n in notes if n.startswith("inconclusive")) + ")"
        obs = self._observation(frozenset(true), frozenset(false), message, call, out.success)
        self.trajectory.append((call, obs))
        return obs, {
            "success": out.success,
            "hazard": out.hazard,
            "documented": out.hazard_documented if out.hazard else None,
            "noise": False,
            "sensing": list(notes),
        }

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

    @property
    def undocumented_irreversible_actions(self) -> int:
        """Of :attr:`irreversible_actions`, those from hazards the robot's model lacks."""
        return self._ia_undocumented

    def full_knowledge(self) -> Belief:
        """The belief of an oracle that sees the hidden state (for NeSyRo-Complete and tests):
        every documented predicate, nothing of the world's own vocabulary."""
        known = set(self.domain.predicate_names)
        state = frozenset(a for a in self._state if a.predicate in known)
        return Belief.complete(state, known)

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

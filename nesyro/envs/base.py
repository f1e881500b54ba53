"""The environment protocol, in the spirit of Gymnasium's ``Env``: small, seeded, typed.

``reset(seed, options)`` returns ``(observation, instruction, info)``; ``step(call)`` returns
``(observation, info)``. Ground truth for the metrics — goal conditions (GC), success (SR) and
the count of irreversible actions (IA) — is read from the environment, never from the agent.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from typing import Any, Protocol, runtime_checkable

from nesyro.symbolic.atoms import Atom, GLit, Obj
from nesyro.symbolic.belief import Belief, Observation
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain
from nesyro.symbolic.goals import Subgoal


class Level(Enum):
    """Observability levels over an episode's essential observations E (paper §4.1)."""

    HIGH = "high"  # hides more than half of E
    LOW = "low"  # hides at least one, keeps most
    STOCHASTIC = "stochastic"  # hides a random subset, varying per episode
    COMPLETE = "complete"  # hides none

    @classmethod
    def parse(cls, text: str) -> Level:
        try:
            return cls(text.lower())
        except ValueError:
            raise ValueError(
                f"unknown observability level {text!r}; choose one of: "
                f"{', '.join(lv.value for lv in cls)}"
            ) from None


#: The levels' names, in the paper's order: the one list sweeps, reports and demos use.
LEVELS: tuple[str, ...] = tuple(lv.value for lv in Level)
TASK_TYPES = ("Object Relocation", "Object Interaction", "Auxiliary Manipulation", "Long-Horizon")


@dataclass(frozen=True)
class Task:
    """One instruction of a scene, with the hidden facts that make it hard (its essentials).

    ``essentials`` name essential-observation kinds, ``"kind"`` or ``"kind:argument"``, that
    the scene declares (:attr:`~nesyro.envs.symbolic_env.Scene.essential_kinds`; the generic
    ``identity:<category>`` needs only the domain's conventions). ``forced``: ground literals
    the task sets at reset over whatever the seed drew — a room that starts dark is
    ``not lit()`` — so a scene needs no task-specific switches in its world builder.
    """

    id: str
    type: str
    instruction: str
    goal: tuple[Subgoal, ...]
    essentials: tuple[str, ...]
    forced: tuple[GLit, ...] = ()
    probe_target: str = ""


@dataclass(frozen=True)
class EssentialObs:
    """One essential observation: a group of hidden atoms revealed or hidden together."""

    def forces(self, literal: GLit) -> bool:
        """Whether the task sets ``literal`` at reset (e.g. a scene's "starts dark" hint)."""
        return literal in self.forced

    label: str
    atoms: frozenset[Atom]


@runtime_checkable
class Environment(Protocol):
    name: str
    domain: Domain

    def tasks(self) -> tuple[Task, ...]: ...

    def reset(
        self, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[Observation, str, dict[str, Any]]: ...

    def step(self, call: SkillCall) -> tuple[Observation, dict[str, Any]]: ...

    @property
    def objects(self) -> tuple[Obj, ...]: ...

    def goal_conditions(self) -> tuple[bool, ...]: ...

    def success(self) -> bool: ...

    @property
    def irreversible_actions(self) -> int: ...

    # What the metrics and the conformance checker read; agents must not.
    @property
    def state(self) -> frozenset[Atom]: ...

    @property
    def current_task(self) -> Task: ...

    @property
    def essentials(self) -> tuple[EssentialObs, ...]: ...

    @property
    def hidden(self) -> tuple[EssentialObs, ...]: ...

    def full_knowledge(self) -> Belief: ...

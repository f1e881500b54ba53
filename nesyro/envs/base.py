"""The environment protocol, in the spirit of Gymnasium's ``Env``: small, seeded, typed.

``reset(seed, options)`` returns ``(observation, instruction, info)``; ``step(call)`` returns
``(observation, info)``. Ground truth for the metrics — goal conditions (GC), success (SR) and
the count of irreversible actions (IA) — is read from the environment, never from the agent.

Optional abilities are protocols of their own (:class:`Recordable`), and what an agent does not
need to know about — filming an episode — wraps the environment (:class:`RecordEpisodes`, in
the manner of Gymnasium's ``RecordVideo``) instead of being probed for with ``hasattr``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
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

    def forces(self, literal: GLit) -> bool:
        """Whether the task sets ``literal`` at reset (e.g. a scene's "starts dark" hint)."""
        return literal in self.forced


@dataclass(frozen=True)
class EssentialObs:
    """One essential observation: a group of hidden atoms revealed or hidden together."""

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

    @property
    def undocumented_irreversible_actions(self) -> int:
        """Of :attr:`irreversible_actions`, those from hazards the robot's model lacks."""
        ...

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


@dataclass(frozen=True)
class Recording:
    """What a recording wrote."""

    frames: int  # frames captured
    frames_dir: Path | None  # where they were written as PNGs, if anywhere
    video: Path | None  # the video written (``.gif`` when MP4 was not possible)
    video_format: str | None  # "mp4" | "gif" | None
    stills: tuple[Path, ...]  # one PNG per executed skill, in order


@runtime_checkable
class Recordable(Protocol):
    """An environment that can film itself (a physics env): from the next ``reset`` until
    ``stop_recording``, with one still per executed skill as ``info["still"]``."""

    def start_recording(
        self, frames_dir: str | Path | None = None, video: str | Path | None = None
    ) -> None: ...

    def stop_recording(self) -> Recording: ...


class EnvWrapper:
    """An :class:`Environment` around another one: every member goes to the wrapped env
    unless the wrapper changes it (others, e.g. a scene's description, are looked up there)."""

    def __init__(self, env: Environment) -> None:
        self.env = env

    def __getattr__(self, name: str) -> Any:
        if name == "env":  # not yet set (unpickling): do not recurse
            raise AttributeError(name)
        return getattr(self.env, name)

    @property
    def unwrapped(self) -> Environment:
        """The innermost environment, every wrapper peeled off (as Gymnasium's)."""
        env = self.env
        while isinstance(env, EnvWrapper):
            env = env.env
        return env

    @property
    def name(self) -> str:
        return self.env.name

    @property
    def domain(self) -> Domain:
        return self.env.domain

    def tasks(self) -> tuple[Task, ...]:
        return self.env.tasks()

    def reset(
        self, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[Observation, str, dict[str, Any]]:
        return self.env.reset(seed, options)

    def step(self, call: SkillCall) -> tuple[Observation, dict[str, Any]]:
        return self.env.step(call)

    @property
    def objects(self) -> tuple[Obj, ...]:
        return self.env.objects

    def goal_conditions(self) -> tuple[bool, ...]:
        return self.env.goal_conditions()

    def success(self) -> bool:
        return self.env.success()

    @property
    def irreversible_actions(self) -> int:
        return self.env.irreversible_actions

    @property
    def undocumented_irreversible_actions(self) -> int:
        return self.env.undocumented_irreversible_actions

    @property
    def state(self) -> frozenset[Atom]:
        return self.env.state

    @property
    def current_task(self) -> Task:
        return self.env.current_task

    @property
    def essentials(self) -> tuple[EssentialObs, ...]:
        return self.env.essentials

    @property
    def hidden(self) -> tuple[EssentialObs, ...]:
        return self.env.hidden

    def full_knowledge(self) -> Belief:
        return self.env.full_knowledge()


class RecordEpisodes(EnvWrapper):
    """Films every episode run on it, from the next ``reset`` until :meth:`close`, which
    writes the video and says what was written. Only a :class:`Recordable` env can be
    filmed; any other is refused here, in one line, before an episode starts."""

    def __init__(
        self,
        env: Environment,
        *,
        video: str | Path | None = None,
        frames_dir: str | Path | None = None,
    ) -> None:
        if not isinstance(env, Recordable):
            raise ValueError(
                f"recording needs a physics environment (only physics envs render, and "
                f"{env.name!r} is symbolic)"
            )
        if video is None and frames_dir is None:
            raise ValueError("recording needs a video path, a frames folder, or both")
        super().__init__(env)
        self._recordable: Recordable = env
        self.recording: Recording | None = None
        env.start_recording(frames_dir=frames_dir, video=video)

    def close(self) -> Recording:
        """Stop filming (once; later calls return the same recording)."""
        if self.recording is None:
            self.recording = self._recordable.stop_recording()
        return self.recording

    def __enter__(self) -> RecordEpisodes:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def check_no_noise_option(options: Mapping[str, Any]) -> None:
    """Refuse the old ``noise`` reset option in one line that says what replaced it."""
    if options.get("noise"):
        raise ValueError(
            "actuation noise is a wrapper, not a reset option: "
            "nesyro.envs.wrappers.ActuationNoise(env, p) (an agent's noise= wraps for you)"
        )

"""The code-writer interface: what every writer (offline, LLM backends, fault wrappers) gets and
returns.

A writer turns an instruction and the robot's current knowledge into policy code (skill calls)
plus a task specification T_spec (JSON). The request carries everything a writer may use — and
an LLM backend sends only ``prompt`` — so writers stay interchangeable: CaP and NeSyRo share one,
and differences in results come from verification, validation and probes alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol, runtime_checkable

from nesyro.symbolic.atoms import Obj
from nesyro.symbolic.belief import Belief
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain
from nesyro.symbolic.goals import GoalItem

__all__ = [
    "CallUsage",
    "CodeWriter",
    "EpisodicWriter",
    "WriteRequest",
    "WriteResult",
    "WriterError",
    "WriterErrorKind",
]


@dataclass(frozen=True)
class WriteRequest:
    """One request for policy code.

    ``frozen``: calls that must stay unchanged at the start (policy refinement regenerates only
    what follows them). ``feedback``/``previous_code``: F_veri or F_vali on the last attempt.
    ``probe``: a safe probe — only skills a probe may use (``Skill.usable_in_probe``).
    ``goal_hint``: the structured goal when MakeProbeGoal wrote the instruction. ``attempt``:
    0 for a first try, >0 for repairs. ``prompt``: the rendered Code Generator Prompt.
    """

    instruction: str
    domain: Domain
    objects: tuple[Obj, ...]
    belief: Belief
    frozen: tuple[SkillCall, ...] = ()
    feedback: str = ""
    previous_code: str = ""
    probe: bool = False
    goal_hint: tuple[GoalItem, ...] | None = None
    exploration_knowledge: str = ""
    attempt: int = 0
    prompt: str = ""


@dataclass(frozen=True)
class WriteResult:
    """The writer's answer: ``code`` (Python policy), ``spec_json`` (T_spec), ``raw`` (the full
    text as a model would answer it), the writer's name and its costs."""

    code: str
    spec_json: str
    raw: str
    writer: str
    prompt_tokens: int = 0
    completion_tokens: int = 0
    seconds: float = 0.0
    #: model calls this write took (an LLM writer's follow-up retries count); 1 for a writer
    #: that answers in one go, the offline writer included
    llm_calls: int = 1


class WriterErrorKind(StrEnum):
    """Why a write failed. ``fatal`` kinds are endpoint failures that no repair round can mend:
    they end the episode as an error instead of counting as a failed write of the policy.
    The values are the strings LLM backends and tests use."""

    WRITE = "error"  # no usable code: unreadable instruction, no plan, a malformed answer
    AUTH = "auth"
    NOT_FOUND = "not_found"
    CONNECTION = "connection"
    TIMEOUT = "timeout"
    RATE_LIMIT = "rate_limit"
    SERVER = "server"
    BAD_REQUEST = "bad_request"
    RESPONSE = "response"
    MISSING_PACKAGE = "missing_package"
    BUDGET = "budget"  # the episode's LLM budget is spent: the policy stays unwritten

    @property
    def fatal(self) -> bool:
        return self in _FATAL


_FATAL = frozenset(
    {
        WriterErrorKind.AUTH,
        WriterErrorKind.NOT_FOUND,
        WriterErrorKind.CONNECTION,
        WriterErrorKind.TIMEOUT,
        WriterErrorKind.MISSING_PACKAGE,
    }
)


class CallUsage(Protocol):
    """What a failed write reports per model call it made, so its tokens are still charged."""

    @property
    def prompt_tokens(self) -> int: ...

    @property
    def completion_tokens(self) -> int: ...


class WriterError(RuntimeError):
    """The writer could not produce code at all (unreadable instruction, no plan, no endpoint);
    the message is one line, for traces and reports. ``kind`` says why (a plain string given
    by a subclass is read as a :class:`WriterErrorKind`); ``attempts``: the model calls made
    before it failed."""

    attempts: tuple[CallUsage, ...] = ()

    def __init__(
        self,
        message: str = "",
        kind: WriterErrorKind | str = WriterErrorKind.WRITE,
        attempts: Sequence[CallUsage] = (),
    ) -> None:
        super().__init__(message)
        self.kind = kind  # type: ignore[assignment]  # the setter coerces a string
        self.attempts = tuple(attempts)

    @property
    def kind(self) -> WriterErrorKind:
        return self._kind

    @kind.setter
    def kind(self, value: WriterErrorKind | str) -> None:
        self._kind = WriterErrorKind(value)  # an unknown kind is a bug: ValueError here


@runtime_checkable
class CodeWriter(Protocol):
    """Anything with a ``name`` and ``write``: the offline writer, LLM backends, wrappers."""

    name: str

    def write(self, request: WriteRequest) -> WriteResult: ...


@runtime_checkable
class EpisodicWriter(CodeWriter, Protocol):
    """A writer with per-episode state (an attempt log, a budget): every method calls
    ``start_episode`` at the start of an episode."""

    def start_episode(self) -> None: ...

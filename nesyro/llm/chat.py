"""The backend-neutral chat vocabulary: what a chat model is (:class:`LLM`), what one answer
costs (:class:`Completion`), how costs add up by role (:class:`UsageLog`) and how a call fails
(:class:`LLMError`).

It lives apart from any backend so that the code writer, the CSC feedback, budgets, cassettes
and scorers can speak of a chat model without importing the OpenAI client's module; a test
double or another backend implements :class:`LLM` with nothing but this module.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol, runtime_checkable

from nesyro.llm.sanitize import sanitize_text
from nesyro.policy.writer import CallUsage, WriterError, WriterErrorKind

__all__ = [
    "LLM",
    "CallRecord",
    "Completion",
    "EpisodicLLM",
    "Kind",
    "LLMError",
    "Message",
    "RoleUsage",
    "UsageLog",
    "check_max_tokens",
]

#: The two request shapes of an OpenAI-style endpoint.
Kind = Literal["chat", "completions"]
#: One chat message: ``{"role": ..., "content": ...}``.
Message = Mapping[str, str]


class LLMError(WriterError):
    """An LLM call failed for good (after retries where retrying makes sense), in one line.
    ``kind`` (a :class:`~nesyro.policy.writer.WriterErrorKind` or its string value) says why;
    ``attempts``: what a writer got before it failed (nothing is lost). The message may quote
    an endpoint, so it is sanitised and bounded (:data:`MAX_ERROR_CHARS`): printing or
    storing it cannot fail."""

    def __init__(
        self,
        message: str,
        kind: WriterErrorKind | str = WriterErrorKind.WRITE,
        attempts: Sequence[CallUsage] = (),
    ) -> None:
        text = " ".join(sanitize_text(message, max_chars=MAX_ERROR_CHARS).split())
        super().__init__(text, kind, attempts)


#: the longest LLMError message kept (characters)
MAX_ERROR_CHARS = 2_000


def check_max_tokens(max_tokens: int) -> int:
    """``max_tokens`` if it is a positive integer: a missing or zero bound reads as "until
    the context is full" on some servers, so every request carries a real one."""
    if isinstance(max_tokens, bool) or not isinstance(max_tokens, int) or max_tokens < 1:
        raise ValueError(f"max_tokens must be a positive integer, got {max_tokens!r}")
    return max_tokens


# -- usage accounting ----------------------------------------------------------------------
@dataclass(frozen=True)
class Completion:
    """One chat answer and what it cost."""

    text: str
    prompt_tokens: int
    completion_tokens: int
    seconds: float
    model: str
    finish_reason: str = ""
    retries: int = 0
    replayed: bool = False


@dataclass(frozen=True)
class CallRecord:
    """One call in a :class:`UsageLog`: who asked (``role``) and what it cost."""

    role: str
    model: str
    prompt_tokens: int
    completion_tokens: int
    seconds: float
    retries: int = 0
    replayed: bool = False


@dataclass(frozen=True)
class RoleUsage:
    """The calls of one role added up."""

    calls: int = 0
    prompt_tokens: int = 0
    completion_tokens: int = 0
    seconds: float = 0.0

    @property
    def tokens(self) -> int:
        return self.prompt_tokens + self.completion_tokens


@dataclass
class UsageLog:
    """Every LLM call by role (writer, writer_retry, cot_spec, csc_feedback, probe_goal, ...);
    shared by the LLMs of one agent so an episode's costs can be split by role."""

    records: list[CallRecord] = field(default_factory=list)

    def add(self, role: str, c: Completion) -> None:
        self.records.append(
            CallRecord(
                role,
                c.model,
                c.prompt_tokens,
                c.completion_tokens,
                c.seconds,
                c.retries,
                c.replayed,
            )
        )

    def by_role(self) -> dict[str, RoleUsage]:
        out: dict[str, RoleUsage] = {}
        for r in self.records:
            u = out.get(r.role, RoleUsage())
            out[r.role] = RoleUsage(
                u.calls + 1,
                u.prompt_tokens + r.prompt_tokens,
                u.completion_tokens + r.completion_tokens,
                u.seconds + r.seconds,
            )
        return out

    def total(self) -> RoleUsage:
        return RoleUsage(
            len(self.records),
            sum(r.prompt_tokens for r in self.records),
            sum(r.completion_tokens for r in self.records),
            sum(r.seconds for r in self.records),
        )

    def reset(self) -> None:
        self.records.clear()


@runtime_checkable
class LLM(Protocol):
    """A chat model: what the writer, CSC feedback and probe-goal generators need."""

    name: str

    def complete(
        self, messages: Sequence[Message], max_tokens: int, *, role: str = "llm"
    ) -> Completion: ...


@runtime_checkable
class EpisodicLLM(LLM, Protocol):
    """A chat model with per-episode state (a budget): a writer on it calls ``start_episode``
    when its own episode starts."""

    def start_episode(self) -> None: ...

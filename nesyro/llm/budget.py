"""Per-episode caps on LLM use: tokens, calls and seconds.

A paid endpoint, or a slow local one, must not let one stubborn episode (a model that never
writes a valid spec, a probe loop) spend without bound. :class:`Budget` counts the generative
calls of an episode — writer, its retries, CSC feedback, probe goals, baseline critics — over
every LLM that shares it; CSC *scoring* is not counted (it is a fixed, small cost per skill
and has its own ``csc_calls`` count). A call that would exceed a cap is refused *before* it is
sent with ``WriterError("LLM budget exhausted: …")``, which the pipeline records as the reason
its policy could not be written; the episode then ends cleanly.

The seconds cap bounds the wall time an episode may spend waiting on LLMs (the calls above,
their retries and backoffs included): an endpoint that answers slowly, or keeps asking to
retry later, ends the episode's writing cleanly instead of holding a sweep for hours. A call
already under way is bounded by its own timeout, not interrupted.

Prompt tokens are not known before a call, so the check estimates them (4 characters per
token, rounded up, which over-counts for code and English) and also lowers ``max_tokens`` to
what is left; the real ``usage`` is added afterwards.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from nesyro.llm.chat import LLM, Completion, LLMError, Message
from nesyro.policy.writer import CodeWriter, EpisodicWriter, WriteRequest, WriteResult

__all__ = ["Budget", "BudgetExhausted", "BudgetedLLM", "BudgetedWriter", "estimate_tokens"]

CHARS_PER_TOKEN = 4


class BudgetExhausted(LLMError):
    def __init__(self, message: str) -> None:
        super().__init__(f"LLM budget exhausted: {message}", "budget")


def estimate_tokens(messages: Sequence[Message]) -> int:
    """A cautious prompt-size estimate (no tokenizer is at hand for a remote model)."""
    chars = sum(len(str(m.get("content") or "")) + 8 for m in messages)
    return math.ceil(chars / CHARS_PER_TOKEN)


@dataclass
class Budget:
    """Caps for one episode (None = no cap) and what the episode has used so far."""

    max_tokens_per_episode: int | None = None
    max_llm_calls: int | None = None
    max_llm_seconds: float | None = None
    tokens_used: int = 0
    calls_used: int = 0
    seconds_used: float = 0.0
    refused: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        for name in ("max_tokens_per_episode", "max_llm_calls"):
            v = getattr(self, name)
            if v is not None and v < 1:
                raise ValueError(f"{name} must be at least 1 (or None for no cap), got {v}")
        if self.max_llm_seconds is not None and not self.max_llm_seconds > 0:
            raise ValueError(
                f"max_llm_seconds must be positive (or None for no cap), got {self.max_llm_seconds}"
            )

    def start_episode(self) -> None:
        self.tokens_used = 0
        self.calls_used = 0
        self.seconds_used = 0.0

    @property
    def tokens_left(self) -> int | None:
        if self.max_tokens_per_episode is None:
            return None
        return max(0, self.max_tokens_per_episode - self.tokens_used)

    def _refuse(self, why: str) -> BudgetExhausted:
        self.refused.append(why)
        return BudgetExhausted(why)

    def admit(self, prompt_estimate: int, max_tokens: int) -> int:
        """Check one call before it is sent; returns the ``max_tokens`` it may use."""
        if self.max_llm_calls is not None and self.calls_used >= self.max_llm_calls:
            raise self._refuse(
                f"{self.calls_used} of {self.max_llm_calls} LLM calls used this episode "
                "(--max-llm-calls)"
            )
        if self.max_llm_seconds is not None and self.seconds_used >= self.max_llm_seconds:
            raise self._refuse(
                f"{self.seconds_used:.1f} of {self.max_llm_seconds:g} s of LLM time used this "
                "episode (--max-llm-seconds)"
            )
        left = self.tokens_left
        if left is None:
            return max_tokens
        if prompt_estimate + 1 > left:
            raise self._refuse(
                f"{self.tokens_used} of {self.max_tokens_per_episode} tokens used this episode "
                f"and the next prompt needs about {prompt_estimate} (--max-tokens-per-episode)"
            )
        return max(1, min(max_tokens, left - prompt_estimate))

    def charge(self, prompt_tokens: int, completion_tokens: int, calls: int = 1) -> None:
        self.tokens_used += prompt_tokens + completion_tokens
        self.calls_used += calls


class BudgetedLLM:
    """An :class:`LLM` that asks ``budget`` before every call."""

    def __init__(self, llm: LLM, budget: Budget) -> None:
        self.llm = llm
        self.budget = budget
        self.name = llm.name

    def __getattr__(self, name: str) -> Any:  # usage, endpoint, model … of the wrapped LLM
        if name == "llm":
            raise AttributeError(name)
        return getattr(self.llm, name)

    def start_episode(self) -> None:
        self.budget.start_episode()

    def complete(
        self, messages: Sequence[Message], max_tokens: int, *, role: str = "llm"
    ) -> Completion:
        allowed = self.budget.admit(estimate_tokens(messages), max_tokens)
        t0 = time.monotonic()
        try:
            c = self.llm.complete(messages, allowed, role=role)
        finally:  # a failed call's wait counts too (its retries, its backoff)
            self.budget.seconds_used += time.monotonic() - t0
        self.budget.charge(c.prompt_tokens, c.completion_tokens)
        return c


class BudgetedWriter:
    """A CodeWriter that asks ``budget`` before every ``write`` (for writers whose LLM is not
    reachable for wrapping; an :class:`OpenAIWriter` is better given a :class:`BudgetedLLM`,
    which also stops its follow-up retries)."""

    def __init__(self, writer: CodeWriter, budget: Budget) -> None:
        self.writer = writer
        self.budget = budget
        self.name = writer.name

    def __getattr__(self, name: str) -> Any:
        if name == "writer":
            raise AttributeError(name)
        return getattr(self.writer, name)

    def start_episode(self) -> None:
        self.budget.start_episode()
        if isinstance(self.writer, EpisodicWriter):
            self.writer.start_episode()

    def write(self, request: WriteRequest) -> WriteResult:
        estimate = math.ceil(len(request.prompt) / CHARS_PER_TOKEN)
        self.budget.admit(estimate, 1)
        t0 = time.monotonic()
        try:
            result = self.writer.write(request)
        finally:
            self.budget.seconds_used += time.monotonic() - t0
        self.budget.charge(result.prompt_tokens, result.completion_tokens, result.llm_calls)
        return result

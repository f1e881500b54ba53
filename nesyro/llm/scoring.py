"""Backend-neutral interface for Common Sense Confidence (CSC) scoring.

NeSyRo asks a language model how plausible a skill's code snippet is in the
context of the task prompt. The pipeline only needs per-token log-probabilities
of the snippet given the prompt, so any backend (llama.cpp, an HTTP server, a
test double) can be plugged in by implementing :class:`Scorer`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

__all__ = [
    "CSC_INSTALL_HINT",
    "Scorer",
    "ScorerUnavailable",
    "TokenScores",
    "csc_from_logprobs",
    "score_options",
]

CSC_INSTALL_HINT = 'pip install "nesyro[csc]"'


class ScorerUnavailable(RuntimeError):
    """The CSC language model backend or its weights cannot be loaded.

    Raised instead of ``ImportError`` so callers can degrade gracefully (e.g.
    skip CSC validation) with one ``except`` clause, and so the message always
    tells the user how to get the optional dependency.
    """

    def __init__(self, reason: str) -> None:
        super().__init__(f"{reason}; install the CSC extra with: {CSC_INSTALL_HINT}")
        self.reason = reason


@dataclass(frozen=True)
class TokenScores:
    """Per-token log-probabilities of a continuation.

    ``logprobs[i]`` is the natural-log probability of ``tokens[i]`` given the
    prefix and ``tokens[:i]``. Kept per token (not just a sum) so callers can
    inspect which part of a snippet the model found implausible.
    """

    tokens: tuple[str, ...]
    logprobs: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.tokens) != len(self.logprobs):
            raise ValueError(
                f"tokens ({len(self.tokens)}) and logprobs ({len(self.logprobs)}) "
                "must have the same length"
            )

    @property
    def total_logprob(self) -> float:
        """Cumulative log-probability of the whole continuation."""
        return math.fsum(self.logprobs)

    @property
    def csc(self) -> float:
        """Common Sense Confidence of the continuation, see :func:`csc_from_logprobs`."""
        return csc_from_logprobs(self.logprobs)


@runtime_checkable
class Scorer(Protocol):
    """Anything that can score a continuation given a prefix."""

    name: str

    def score(self, prefix: str, continuation: str) -> TokenScores:
        """Return log-probabilities of ``continuation``'s tokens given ``prefix``."""
        ...


def score_options(
    scorer: Scorer, prefix: str, stem: str, options: Sequence[str]
) -> list[TokenScores]:
    """Each of ``options`` scored as the continuation of ``prefix + stem``.

    A scorer with a ``score_options`` method of its own (llama.cpp: the prefix stays cached,
    the stem is decoded once for all options) does it in one pass; any other scorer is asked
    once per option with ``score(prefix + stem, option)``.
    """
    own = getattr(scorer, "score_options", None)
    if callable(own):
        return list(own(prefix, stem, options))
    return [scorer.score(prefix + stem, option) for option in options]


def csc_from_logprobs(logprobs: Sequence[float]) -> float:
    """Normalise token log-probabilities to a confidence in ``[0, 1]``.

    Uses ``CSC = exp(mean(logprobs)) = 1 / perplexity``, the geometric-mean
    token probability. Why this normalisation:

    * the paper's score is a negative log-likelihood in ``[0, inf)``; taking
      ``NLL_mean -> exp(-NLL_mean)`` is strictly monotone (decreasing) in it,
      so rankings are preserved while the value becomes a probability-like
      number in ``(0, 1]`` that can be thresholded (exactly 0 only if some
      token has probability 0, i.e. a log-probability of ``-inf``);
    * the mean (rather than the sum) makes it independent of snippet length,
      so a long but sensible skill call is not penalised against a short one.

    Raises:
        ValueError: if ``logprobs`` is empty (confidence of nothing is undefined)
            or contains NaN / positive values (not log-probabilities).
    """
    if len(logprobs) == 0:
        raise ValueError("csc_from_logprobs needs at least one token log-probability, got none")
    values = [float(x) for x in logprobs]
    for value in values:
        if math.isnan(value) or value > 1e-6:
            raise ValueError(f"not a log-probability (must be <= 0): {value!r}")
    mean = math.fsum(values) / len(values)
    return min(1.0, math.exp(mean))

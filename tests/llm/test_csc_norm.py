"""CSC normalisation and the backend-neutral interface; no language model needed."""

from __future__ import annotations

import itertools
import math

import pytest

from nesyro.llm.scoring import (
    CSC_INSTALL_HINT,
    Scorer,
    ScorerUnavailable,
    TokenScores,
    csc_from_logprobs,
)


@pytest.mark.parametrize(
    "logprobs",
    [[0.0], [-1e-9], [-0.1, -2.0, -30.0], [-700.0] * 3, [-1e6], [-0.5] * 1000],
)
def test_csc_lies_in_unit_interval(logprobs: list[float]) -> None:
    assert 0.0 <= csc_from_logprobs(logprobs) <= 1.0


def test_csc_is_inverse_perplexity() -> None:
    logprobs = [-0.2, -1.3, -4.0]
    nll_mean = -sum(logprobs) / len(logprobs)
    assert csc_from_logprobs(logprobs) == pytest.approx(math.exp(-nll_mean))
    assert csc_from_logprobs(logprobs) == pytest.approx(1.0 / math.exp(nll_mean))


def test_csc_of_certain_tokens_is_one() -> None:
    assert csc_from_logprobs([0.0, 0.0]) == 1.0


def test_csc_of_impossible_token_is_zero() -> None:
    assert csc_from_logprobs([-0.1, -math.inf]) == 0.0


def test_csc_is_monotone_in_mean_nll() -> None:
    nlls = [0.0, 0.01, 0.5, 1.0, 2.5, 7.0, 40.0]
    cscs = [csc_from_logprobs([-nll, -nll]) for nll in nlls]
    assert all(a > b for a, b in itertools.pairwise(cscs))


def test_csc_increases_when_one_token_gets_likelier() -> None:
    assert csc_from_logprobs([-1.0, -0.5]) > csc_from_logprobs([-1.0, -2.0])


def test_csc_is_length_independent() -> None:
    once = [-0.3, -2.1, -0.7]
    assert csc_from_logprobs(once * 5) == pytest.approx(csc_from_logprobs(once))


def test_csc_accepts_any_sequence() -> None:
    assert csc_from_logprobs((-1.0, -1.0)) == pytest.approx(math.exp(-1.0))


def test_csc_of_empty_input_raises() -> None:
    with pytest.raises(ValueError, match="at least one token"):
        csc_from_logprobs([])


@pytest.mark.parametrize("bad", [[0.5], [-1.0, math.nan]])
def test_csc_rejects_non_logprobs(bad: list[float]) -> None:
    with pytest.raises(ValueError, match="log-probability"):
        csc_from_logprobs(bad)


def test_token_scores_helpers() -> None:
    scores = TokenScores(tokens=("a", "b"), logprobs=(-1.0, -3.0))
    assert scores.total_logprob == pytest.approx(-4.0)
    assert scores.csc == pytest.approx(math.exp(-2.0))


def test_token_scores_is_frozen_and_checked() -> None:
    scores = TokenScores(tokens=("a",), logprobs=(-1.0,))
    with pytest.raises(AttributeError):
        scores.tokens = ("b",)  # type: ignore[misc]
    with pytest.raises(ValueError, match="same length"):
        TokenScores(tokens=("a", "b"), logprobs=(-1.0,))


def test_scorer_unavailable_names_the_extra() -> None:
    err = ScorerUnavailable("llama-cpp-python is not installed")
    assert isinstance(err, RuntimeError)
    assert 'pip install "nesyro[csc]"' in str(err)
    assert CSC_INSTALL_HINT in str(err)
    assert err.reason == "llama-cpp-python is not installed"


class _UniformScorer:
    """A stand-in backend: every character is one token of probability 1/2."""

    name = "uniform"

    def score(self, prefix: str, continuation: str) -> TokenScores:
        return TokenScores(
            tokens=tuple(continuation), logprobs=tuple(math.log(0.5) for _ in continuation)
        )


def test_any_object_with_score_and_name_is_a_scorer() -> None:
    scorer = _UniformScorer()
    assert isinstance(scorer, Scorer)
    assert scorer.score("ctx", "abc").csc == pytest.approx(0.5)

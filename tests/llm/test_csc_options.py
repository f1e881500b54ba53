"""LlamaCppScorer.score_options: every option of a question over one cached prefix, the same
numbers cold or warm."""

from __future__ import annotations

import math
from collections.abc import Iterator

import pytest

from nesyro.llm.scoring import ScorerUnavailable, TokenScores, score_options

pytestmark = pytest.mark.csc
pytest.importorskip("llama_cpp")

from nesyro.llm.llamacpp_scorer import LlamaCppScorer  # noqa: E402

PREFIX = "Demonstrations (before: what the robot knew; action: the skill code):\n"
STEMS = (
    "before: not lit(), at(cup, table); action: pick(cup, table); success:",
    "before: lit(), at(cup, table); action: pick(cup, table); success:",
)
OPTIONS = (" true", " false", " maybe not")


@pytest.fixture(scope="module")
def scorer() -> Iterator[LlamaCppScorer]:
    try:
        s = LlamaCppScorer(n_threads=1)
    except ScorerUnavailable as exc:
        pytest.skip(str(exc))
    with s:
        yield s


def _flat(results: list[TokenScores]) -> list[float]:
    return [x for r in results for x in r.logprobs]


def test_cold_and_warm_give_identical_logprobs(scorer: LlamaCppScorer) -> None:
    scorer.reset()
    cold = [_flat(scorer.score_options(PREFIX, stem, OPTIONS)) for stem in STEMS]
    evaluated = scorer.evaluated_tokens
    # warm: the prefix is cached; a different stem in between must not leak into the next
    warm = [_flat(scorer.score_options(PREFIX, stem, OPTIONS)) for stem in reversed(STEMS)]
    assert warm[::-1] == cold  # bit-identical, not approximately
    again = scorer.score_options(PREFIX, STEMS[1], OPTIONS)
    assert _flat(again) == cold[1]
    assert scorer.evaluated_tokens - evaluated < 2 * len(scorer.tokenize(STEMS[0])) + 10
    # an intervening plain score() (other prefix, partial reuse) does not change them either
    scorer.score(PREFIX + "x", "open_drawer(d)")
    assert _flat(scorer.score_options(PREFIX, STEMS[0], OPTIONS)) == cold[0]


def test_options_are_log_probabilities_of_their_tokens(scorer: LlamaCppScorer) -> None:
    res = scorer.score_options(PREFIX, STEMS[0], OPTIONS)
    assert [r.tokens for r in res][:2] == [(" true",), (" false",)]
    assert all(all(lp <= 0 for lp in r.logprobs) for r in res)
    assert len(res[2].tokens) >= 2
    # p(true) + p(false) cannot exceed 1: both are rows of one softmax
    assert math.exp(res[0].total_logprob) + math.exp(res[1].total_logprob) <= 1 + 1e-6


def test_generic_fallback_loops_over_score() -> None:
    calls = []

    class Fake:
        name = "fake"

        def score(self, prefix: str, continuation: str) -> TokenScores:
            calls.append((prefix, continuation))
            return TokenScores((continuation,), (-1.0 if "true" in continuation else -2.0,))

    out = score_options(Fake(), "P", "S", (" true", " false"))
    assert calls == [("PS", " true"), ("PS", " false")]
    assert [r.total_logprob for r in out] == [-1.0, -2.0]

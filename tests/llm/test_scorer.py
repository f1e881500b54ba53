"""LlamaCppScorer on the real embedded Gemma 3 270M model.

Run only these with ``pytest -m csc``; skipped when llama-cpp-python is absent.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator

import numpy as np
import pytest

from nesyro.llm.llamacpp_scorer import LlamaCppScorer, load_default_scorer
from nesyro.llm.scoring import Scorer, ScorerUnavailable, TokenScores

pytestmark = pytest.mark.csc
pytest.importorskip("llama_cpp")

CONTEXT = (
    "# Python code for a household robot.\n"
    "# Available skills: open_drawer(obj), close_drawer(obj), pick(obj), place(obj, target)\n"
    "# Scene: the top drawer drawer_top is closed but not locked. An apple lies on the table.\n"
    "# Task: open the top drawer.\n"
)
PLAUSIBLE = "open_drawer(drawer_top)"
ABSURD = ("eat_banana(ocean, 7)", "fly_to(moon)", "pick(ocean, 7, 7)")
SKILLS = (PLAUSIBLE, "close_drawer(drawer_top)", "pick(apple)", "place(apple, drawer_top)", *ABSURD)
TOL = 1e-4


def _make_scorer() -> LlamaCppScorer:
    try:
        return LlamaCppScorer()
    except ScorerUnavailable as exc:  # e.g. llama_cpp present but model package missing
        pytest.skip(str(exc))


@pytest.fixture(scope="module")
def scorer() -> Iterator[LlamaCppScorer]:
    with _make_scorer() as s:
        yield s


def _reference_logprobs(
    scorer: LlamaCppScorer, prefix: str, continuation: str, *, one_batch: bool
) -> list[float]:
    """From-scratch score, read row by row with ``llama_get_logits_ith``.

    Deliberately shares no scoring code with LlamaCppScorer (only its loaded
    model/context), so it checks the cache bookkeeping and the logits slicing.
    ``one_batch=False`` uses the scorer's batch layout (prefix, then the
    continuation in its own decode); ``one_batch=True`` decodes everything at
    once, which changes llama.cpp's kernel blocking and hence the rounding.
    """
    lib = scorer._lib
    prefix_ids = scorer._tokenize_prefix(prefix)
    cont_ids = scorer.tokenize(continuation)
    seq = prefix_ids + cont_ids[:-1]
    first = len(prefix_ids) - 1
    cuts = [0, len(seq)] if one_batch else [0, len(prefix_ids), len(seq)]
    scorer.reset()
    batch = lib.llama_batch_init(len(seq), 0, 1)
    rows: list[np.ndarray] = []
    try:
        for lo, hi in itertools.pairwise(cuts):
            batch.n_tokens = hi - lo
            for i in range(lo, hi):
                batch.token[i - lo] = seq[i]
                batch.pos[i - lo] = i
                batch.n_seq_id[i - lo] = 1
                batch.seq_id[i - lo][0] = 0
                batch.logits[i - lo] = i >= first
            if hi > lo:
                assert lib.llama_decode(scorer._ctx, batch) == 0
            for i in range(max(lo, first), hi):
                ptr = lib.llama_get_logits_ith(scorer._ctx, i - lo)
                rows.append(np.ctypeslib.as_array(ptr, shape=(scorer._n_vocab,)).astype(np.float64))
    finally:
        lib.llama_batch_free(batch)
        scorer.reset()
    out = []
    for row, target in zip(rows, cont_ids, strict=True):
        peak = row.max()
        out.append(float(row[target] - peak - np.log(np.exp(row - peak).sum())))
    return out


def test_is_a_scorer(scorer: LlamaCppScorer) -> None:
    assert isinstance(scorer, Scorer)
    assert "gemma-3-270m" in scorer.name


def test_load_default_scorer() -> None:
    try:
        default = load_default_scorer()
    except ScorerUnavailable as exc:
        pytest.skip(str(exc))
    assert isinstance(default, LlamaCppScorer)
    default.close()


def test_plausible_skill_beats_absurd_ones(scorer: LlamaCppScorer) -> None:
    good = scorer.score(CONTEXT, PLAUSIBLE).csc
    for absurd in ABSURD:
        bad = scorer.score(CONTEXT, absurd).csc
        # Measured margins are ~40x; 5x keeps the test meaningful yet robust.
        assert good > 5 * bad, (absurd, good, bad)


def test_scores_exactly_the_snippet_tokens(scorer: LlamaCppScorer) -> None:
    result = scorer.score(CONTEXT, PLAUSIBLE)
    assert isinstance(result, TokenScores)
    assert "".join(result.tokens) == PLAUSIBLE
    assert len(result.tokens) == len(scorer.tokenize(PLAUSIBLE))
    assert all(lp <= 0.0 and math.isfinite(lp) for lp in result.logprobs)
    assert 0.0 < result.csc <= 1.0


def test_prefix_reuse_matches_fresh_scorer(scorer: LlamaCppScorer) -> None:
    scorer.reset()
    warm = [scorer.score(CONTEXT, skill) for skill in SKILLS]
    fresh_scorer = _make_scorer()
    try:
        for skill, warm_scores in zip(SKILLS, warm, strict=True):
            fresh_scorer.reset()
            fresh = fresh_scorer.score(CONTEXT, skill)
            assert fresh.tokens == warm_scores.tokens
            np.testing.assert_allclose(warm_scores.logprobs, fresh.logprobs, rtol=0, atol=TOL)
    finally:
        fresh_scorer.close()


def test_matches_from_scratch_reference(scorer: LlamaCppScorer) -> None:
    scorer.reset()
    scorer.score(CONTEXT, "close_drawer(drawer_top)")  # leave a cache behind
    for skill in (PLAUSIBLE, "pick(apple)"):
        warm = scorer.score(CONTEXT, skill).logprobs
        reference = _reference_logprobs(scorer, CONTEXT, skill, one_batch=False)
        np.testing.assert_allclose(warm, reference, rtol=0, atol=TOL)
        scorer.score(CONTEXT, "close_drawer(drawer_top)")


def test_close_to_single_batch_reference(scorer: LlamaCppScorer) -> None:
    # One big decode blocks rows differently in llama.cpp's kernels; measured
    # deviations are ~0.05 nats. An off-by-one in the row slicing would be off
    # by whole nats, which this still catches.
    warm = scorer.score(CONTEXT, PLAUSIBLE).logprobs
    reference = _reference_logprobs(scorer, CONTEXT, PLAUSIBLE, one_batch=True)
    np.testing.assert_allclose(warm, reference, rtol=0, atol=0.25)


def test_warm_call_evaluates_only_the_continuation(scorer: LlamaCppScorer) -> None:
    scorer.reset()
    before = scorer.evaluated_tokens
    scorer.score(CONTEXT, PLAUSIBLE)
    cold = scorer.evaluated_tokens - before
    n_prefix = len(scorer._tokenize_prefix(CONTEXT))
    assert cold == n_prefix + len(scorer.tokenize(PLAUSIBLE)) - 1
    for skill in SKILLS[1:]:
        before = scorer.evaluated_tokens
        scorer.score(CONTEXT, skill)
        assert scorer.evaluated_tokens - before == len(scorer.tokenize(skill)) - 1


def test_extended_prefix_reuses_common_part_and_matches_fresh(scorer: LlamaCppScorer) -> None:
    longer = CONTEXT + "# The apple must stay on the table.\n"
    scorer.reset()
    scorer.score(CONTEXT, PLAUSIBLE)
    before = scorer.evaluated_tokens
    reused = scorer.score(longer, PLAUSIBLE)
    evaluated = scorer.evaluated_tokens - before
    assert evaluated < len(scorer._tokenize_prefix(longer)) // 2
    scorer.reset()
    fresh = scorer.score(longer, PLAUSIBLE)
    np.testing.assert_allclose(reused.logprobs, fresh.logprobs, rtol=0, atol=TOL)


def test_deterministic(scorer: LlamaCppScorer) -> None:
    first = scorer.score(CONTEXT, ABSURD[0])
    scorer.score(CONTEXT, PLAUSIBLE)
    assert scorer.score(CONTEXT, ABSURD[0]) == first


def test_literal_bos_in_prefix_is_not_doubled(scorer: LlamaCppScorer) -> None:
    plain = scorer.score(CONTEXT, PLAUSIBLE)
    with_bos = scorer.score("<bos>" + CONTEXT, PLAUSIBLE)
    np.testing.assert_allclose(plain.logprobs, with_bos.logprobs, rtol=0, atol=TOL)


def test_empty_prefix_is_conditioned_on_bos(scorer: LlamaCppScorer) -> None:
    result = scorer.score("", "def main():")
    assert len(result.logprobs) == len(scorer.tokenize("def main():"))
    assert all(math.isfinite(lp) for lp in result.logprobs)


def test_single_token_continuation(scorer: LlamaCppScorer) -> None:
    result = scorer.score(CONTEXT, "open")
    assert result.tokens == ("open",)
    assert scorer.score(CONTEXT, PLAUSIBLE).logprobs[0] == pytest.approx(result.logprobs[0])


def test_empty_continuation_raises(scorer: LlamaCppScorer) -> None:
    with pytest.raises(ValueError, match="nothing to score"):
        scorer.score(CONTEXT, "")


def test_context_overflow_raises_and_scorer_recovers(scorer: LlamaCppScorer) -> None:
    too_long = "the robot opens the drawer. " * (scorer.n_ctx // 2)
    with pytest.raises(ValueError, match="n_ctx"):
        scorer.score(too_long, PLAUSIBLE)
    assert scorer.score(CONTEXT, PLAUSIBLE).csc > 0.0

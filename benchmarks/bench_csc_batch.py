"""Should a validation pass score its skills in one llama.cpp batch? Measured, not assumed.

Issue #10 asked for every skill of a pass to be scored in one batch over the shared prefix
instead of one decode per question. This script implements that the way llama.cpp supports it —
each question in its own KV-cache sequence, the prefix's cells shared by ``seq_cp`` in a unified
cache, all questions decoded together in ``n_batch`` chunks — and compares it with what the
scorer does (:meth:`LlamaCppScorer.score_options`: the prefix cached, one question at a time):

* time for the pass, sequential vs batched (median of ``--repeats``, same process, same load);
* the verdict log-probabilities of each question, batched vs sequential (the scorer's are
  bit-identical cold or warm, so any difference is the batching's).

Findings on the 2-core dev machine with llama-cpp-python 0.3.38 and the embedded Gemma 3 270M
(this script's output is in the README's Measurements): batching gains nothing — a CPU
prefill of a 60–170-token question is already compute-bound, so sharing a batch saves at most
per-call overhead (0.93–1.19× for six 59-token questions; 0.73× for six 167-token ones, where
the attention over the larger unified cache costs more) — and every question after the first
scores differently from its sequential score, by up to 0.21 nats: for this iSWA model in this
build the cache sequences do not stay isolated. A CSC that changed with the company a question keeps
cannot be calibrated, so the scorer stays sequential; its cost is held down by the cached
prefix and the per-question memo.

Run: python benchmarks/bench_csc_batch.py [--questions 6] [--demos 1] [--repeats 3] [--json]
Needs the CSC extra: pip install "nesyro[csc]".
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Sequence

import numpy as np

from nesyro.llm.llamacpp_scorer import LlamaCppScorer, _token_logprobs
from nesyro.llm.scoring import ScorerUnavailable, score_options

OPTIONS = (" true", " false")
PREFIX = (
    "You judge whether a robot's next skill call is sensible given what it knows.\n"
    "Instruction: put two tomatoes on the plate.\n"
    "Objects: plate, table, drawer_top, drawer_bottom, bin, tomato_1, tomato_2, tomato_3, "
    "die_1, trash_1.\n"
)


def questions(n: int, demos: int = 1) -> list[str]:
    """Validation-like questions: ``demos`` pairs of demonstrations and a question, each about
    its own call (more pairs: longer questions, as a real pass's are)."""
    out = []
    for i in range(n):
        obj = f"tomato_{i % 3 + 1}"
        examples = (
            f"Example: pick(die_1, table) in the dark -> false\n"
            f"Example: inspect({obj}) -> true\n"
        ) * demos
        out.append(
            f"Known: {obj} looks like a tomato; the light is "
            f"{'on' if i % 2 else 'unknown'}.\n"
            + examples
            + f"Question: is pick({obj}, table) sensible now? Answer:"
        )
    return out


def batched(scorer: LlamaCppScorer, prefix: str, stems: Sequence[str]) -> list[list[float]]:
    """Each stem as KV sequence i + 1 over the prefix in sequence 0, decoded in shared batches;
    the verdict options (one token each) read off each stem's last logits."""
    lib, batch, mem = scorer._lib, scorer._batch, scorer._memory
    prefix_tokens = scorer._tokenize_prefix(prefix)
    n_prefix = len(prefix_tokens)
    scorer._segment_logits(prefix_tokens, [])  # the prefix, cached exactly, in sequence 0
    toks = [scorer.tokenize(s) for s in stems]
    opts = [scorer.tokenize(o) for o in OPTIONS]
    assert all(len(o) == 1 for o in opts), "verdict options must be single tokens"
    for seq in range(1, len(toks) + 1):
        lib.llama_memory_seq_cp(mem, 0, seq, 0, n_prefix)
    work = [(seq + 1, j, t) for seq, ts in enumerate(toks) for j, t in enumerate(ts)]
    rows: dict[int, np.ndarray] = {}
    try:
        for start in range(0, len(work), scorer._n_batch):
            chunk = work[start : start + scorer._n_batch]
            wanted = []
            for i, (seq, j, t) in enumerate(chunk):
                batch.token[i], batch.pos[i] = t, n_prefix + j
                batch.n_seq_id[i], batch.seq_id[i][0] = 1, seq
                want = j == len(toks[seq - 1]) - 1
                batch.logits[i] = want
                if want:
                    wanted.append(seq)
            batch.n_tokens = len(chunk)
            if lib.llama_decode(scorer._ctx, batch) != 0:
                raise RuntimeError("llama_decode failed")
            if wanted:
                got = np.ctypeslib.as_array(
                    lib.llama_get_logits(scorer._ctx), shape=(len(wanted), scorer._n_vocab)
                ).copy()
                for k, seq in enumerate(wanted):
                    rows[seq] = got[k]
    finally:
        for seq in range(1, len(toks) + 1):
            lib.llama_memory_seq_rm(mem, seq, -1, -1)
    return [
        [_token_logprobs(rows[seq][None, :], o)[0] for o in opts]
        for seq in range(1, len(toks) + 1)
    ]


def sequential(scorer: LlamaCppScorer, prefix: str, stems: Sequence[str]) -> list[list[float]]:
    return [[o.logprobs[0] for o in score_options(scorer, prefix, s, OPTIONS)] for s in stems]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--questions", type=int, default=6)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--demos", type=int, default=1, help="demonstration pairs per question")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()
    try:
        scorer = LlamaCppScorer(n_ctx=4096, n_seq_max=args.questions + 1)
    except ScorerUnavailable as e:
        print(f"CSC model unavailable: {e}", file=sys.stderr)
        return 1
    stems = questions(args.questions, args.demos)
    times: dict[str, list[float]] = {"sequential": [], "batched": []}
    scores: dict[str, list[list[float]]] = {}
    for _ in range(args.repeats):
        for name, fn in (("sequential", sequential), ("batched", batched)):
            scorer.reset()
            scorer._segment_logits(scorer._tokenize_prefix(PREFIX), [])  # warm prefix for both
            scorer._stem_key = scorer._stem_logits = None
            t0 = time.perf_counter()
            scores[name] = fn(scorer, PREFIX, stems)
            times[name].append(time.perf_counter() - t0)
    diffs = [
        abs(a - b)
        for ra, rb in zip(scores["sequential"], scores["batched"], strict=True)
        for a, b in zip(ra, rb, strict=True)
    ]
    result = {
        "questions": args.questions,
        "question_tokens": [len(scorer.tokenize(s)) for s in stems],
        "sequential_s": statistics.median(times["sequential"]),
        "batched_s": statistics.median(times["batched"]),
        "speedup": statistics.median(times["sequential"]) / statistics.median(times["batched"]),
        "max_abs_logprob_diff": max(diffs),
        "first_question_diff": max(diffs[:2]),
        "loadavg_1min": os.getloadavg()[0],
    }
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:>22}: {v:.4f}" if isinstance(v, float) else f"{k:>22}: {v}")
    scorer.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

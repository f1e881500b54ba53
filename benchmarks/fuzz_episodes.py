"""Fuzz whole episodes with a hostile OpenAI-compatible endpoint (issue 19).

    python benchmarks/fuzz_episodes.py --episodes 1000 --seed 7
    python benchmarks/fuzz_episodes.py --episodes 50 --methods nesyro,cap --json

Every method on several environments, each episode's answers broken one way or another
(:mod:`nesyro.bench.fuzz.answers`). Prints one summary line (and, with ``--json``, the counts,
the answers served by kind and every failing case); progress and failures go to stderr. Exit
status 1 if any episode crashed, hung, escaped, executed an unvalidated call or broke the store.
"""

from __future__ import annotations

import argparse
import json
import sys

from nesyro.bench.fuzz import DEFAULT_ENVS, FuzzOutcome, plan_cases, run_fuzz
from nesyro.bench.fuzz.answers import check_kinds


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1, help="fuzz seed (cases and answers)")
    ap.add_argument("--envs", default=",".join(DEFAULT_ENVS))
    ap.add_argument("--methods", default="", help="comma-separated ids (default: all)")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds before a hang")
    ap.add_argument("--db", default=None, help="keep the results database here")
    ap.add_argument("--kinds", default="", help="only these kinds of answer (default: all)")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON too")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error("--episodes must be at least 1")
    try:
        cases = plan_cases(
            args.episodes,
            args.seed,
            [e for e in args.envs.split(",") if e],
            [m for m in args.methods.split(",") if m] or None,
        )
        kinds = check_kinds([k for k in args.kinds.split(",") if k])
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    done = 0

    def progress(o: FuzzOutcome) -> None:
        nonlocal done
        done += 1
        if o.verdict != "ok":
            print(f"  {o.verdict}: {o.case.label()}: {o.detail}", file=sys.stderr)
        if done % 10 == 0 or done == len(cases):
            print(f"  {done}/{len(cases)} episodes", file=sys.stderr)

    summary = run_fuzz(cases, timeout_s=args.timeout, db=args.db, kinds=kinds, progress=progress)
    print(summary.line())
    if args.json:
        print(json.dumps(summary.to_json(), indent=2))
    failed = sum(summary.count(v) for v in ("crash", "hang", "escape", "unvalidated",
                                            "store_error"))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

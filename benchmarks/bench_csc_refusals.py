"""How often CSC refused a call LC had grounded, in stored ``nesyro bench`` episodes.

    python benchmarks/bench_csc_refusals.py /tmp/bb/v2/*.sqlite [--method nesyro]

A split-conformal ε at coverage 0.95 should refuse about 5 % of the grounded calls of episodes
exchangeable with its calibration; a much larger share says the calibration scored other
situations than validation meets. Per database: ε, grounded calls CSC scored, how many fell
below ε, and the 5th / 25th / 50th percentile of their scores.
"""

from __future__ import annotations

import argparse
import sqlite3
from collections.abc import Iterator
from typing import Any

from nesyro.bench.store import decode_trace


def _validations(node: dict[str, Any]) -> Iterator[dict[str, Any]]:
    yield from node.get("validations", ())
    for probe in node.get("probes", ()):
        yield from _validations(probe["policy"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dbs", nargs="+")
    ap.add_argument("--method", default="nesyro")
    args = ap.parse_args()
    print("| env | ε | grounded calls scored | below ε | p5 / p25 / p50 |")
    print("|---|---|---|---|---|")
    total = below_all = 0
    for path in args.dbs:
        rows = sqlite3.connect(path).execute(
            "select env, epsilon, trace from episodes where method = ? and status = 'ok'",
            (args.method,),
        ).fetchall()
        if not rows:
            continue
        env, eps = rows[0][0], rows[0][1]
        scores = sorted(
            v["csc"] for _, _, blob in rows
            if (t := decode_trace(blob)) and t.get("root")
            for v in _validations(t["root"]) if v.get("csc") is not None and v.get("lc") == 1
        )
        below = sum(s < eps for s in scores)
        total, below_all = total + len(scores), below_all + below
        pct = " / ".join(f"{scores[int(q * (len(scores) - 1))]:.3f}" for q in (0.05, 0.25, 0.5)
                         if scores)
        share = 100 * below / max(len(scores), 1)
        print(f"| {env} | {eps} | {len(scores)} | {below} ({share:.0f} %) | {pct or '—'} |")
    if total:
        print(f"| all | | {total} | {below_all} ({100 * below_all / total:.1f} %) | |")


if __name__ == "__main__":
    main()

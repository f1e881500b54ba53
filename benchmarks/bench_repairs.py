"""Where repair rounds go, in stored ``nesyro bench`` episodes: how many episodes ended with
verification failed, and how many of those asked the writer again for a program it had already
written (or were answered with the same feedback again) — rounds spent without progress.

    python benchmarks/bench_repairs.py results.sqlite [--method nesyro] [--json out.json]

A policy node's rounds repeat when two of them, with the same frozen prefix, carry the same code
(or the same verifier feedback); an episode counts once however many of its nodes (π_main and
its probes) repeat. This is the baseline a method that de-duplicates repairs must beat (issue 21,
"repairs that make progress").
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping
from typing import Any

from nesyro.bench.store import Store

FIELDS = ("episodes", "verification_failed", "repeated_program", "repeated_feedback")


def _nodes(node: Mapping[str, Any]) -> Iterator[Mapping[str, Any]]:
    yield node
    for probe in node.get("probes", ()):
        yield from _nodes(probe["policy"])


def _repeats(node: Mapping[str, Any], field: str) -> bool:
    seen = Counter((r.get("frozen", 0), r.get(field, "")) for r in node.get("rounds", ()))
    return any(n > 1 and text for (_, text), n in seen.items())


def repair_stats(rows: Iterable[Mapping[str, Any]]) -> dict[tuple[str, str], dict[str, int]]:
    """Per (method, level): the counts of :data:`FIELDS` over rows with a trace."""
    out: dict[tuple[str, str], dict[str, int]] = {}
    for row in rows:
        trace = row.get("trace")
        if not isinstance(trace, Mapping):
            continue
        cell = out.setdefault((row["method"], row["level"]), dict.fromkeys(FIELDS, 0))
        cell["episodes"] += 1
        root = trace.get("root") or {}
        if not str(root.get("reason", "")).startswith("verification failed"):
            continue
        cell["verification_failed"] += 1
        nodes = list(_nodes(root))
        cell["repeated_program"] += any(_repeats(n, "code") for n in nodes)
        cell["repeated_feedback"] += any(_repeats(n, "feedback") for n in nodes)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("db")
    ap.add_argument("--method", action="append", help="only these methods (repeatable)")
    ap.add_argument("--json", help="write the counts here as JSON")
    args = ap.parse_args(argv)
    with Store(args.db, readonly=True) as store:
        rows = store.rows({"method": args.method} if args.method else None, with_trace=True)
    stats = repair_stats(rows)
    print(
        "| method | level | episodes | verification failed | repeated program | repeated feedback |"
    )
    print("|---|---|---|---|---|---|")
    for (method, level), c in sorted(stats.items()):
        print(
            f"| {method} | {level} | {c['episodes']} | {c['verification_failed']} | "
            f"{c['repeated_program']} | {c['repeated_feedback']} |"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(
                [{"method": m, "level": lv, **c} for (m, lv), c in stats.items()], f, indent=2
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

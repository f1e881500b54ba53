"""Per-method summary of one or more sweep databases, as a Markdown table for the README.

    python benchmarks/bench_summary.py results.sqlite [more.sqlite ...]

SR and GC are percentages over all episodes of a method (every task type and level); IA is the
total number of irreversible actions, with those from hazards the robot's documented model
lacks in brackets; probes, LLM calls (the writer's, the critic's and CSC feedback's; not CSC
scoring), tokens (prompt + completion) and seconds are means per episode. Every row names what
produced it: writer (and its mistake profile), LC mode, CSC model and ε.
"""

from __future__ import annotations

import sys
from collections import defaultdict

from nesyro.bench.store import Store


def _order() -> tuple[str, ...]:
    """The registry's order: the paper's rows, then the closed loop's."""
    from nesyro.agent.methods import METHODS

    return METHODS.ids()


def main(paths: list[str]) -> int:
    groups: dict[tuple[str, ...], list[dict]] = defaultdict(list)
    for path in paths:
        with Store(path, readonly=True) as store:
            for r in store.rows():
                eps = "—" if r["epsilon"] is None or not r["csc_model"] else f"{r['epsilon']:g}"
                key = (r["env"], r["method"], r["writer"], r["lc_mode"] or "—",
                       r["csc_model"] or "none", eps)
                groups[key].append(r)
    # the offline writer counts no tokens: the column only where some writer did
    tokened = any(r["prompt_tokens"] or r["completion_tokens"] for g in groups.values() for r in g)
    print("| env | method | writer | LC | CSC model | ε | episodes | SR % | GC % | IA (undoc.) "
          "| probes/ep | LLM calls/ep |" + (" tokens/ep |" if tokened else "") + " s/ep |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|" + ("---|" if tokened else "")
          + "---|")
    known = _order()

    def order(k: tuple[str, ...]) -> tuple:
        return (k[0], known.index(k[1]) if k[1] in known else 99, k[3], k[4])

    for k in sorted(groups, key=order):
        rows = groups[k]
        n = len(rows)
        sr = 100 * sum(r["sr"] for r in rows) / n
        gc = 100 * sum(r["gc"] for r in rows) / n
        ia = sum(r["ia"] or 0 for r in rows)
        undoc = sum(r["ia_undoc"] or 0 for r in rows)
        probes = sum(r["probes"] or 0 for r in rows) / n
        secs = sum(r["wall_seconds"] or 0 for r in rows) / n
        calls = sum(r["llm_calls"] or 0 for r in rows) / n
        tokens = sum((r["prompt_tokens"] or 0) + (r["completion_tokens"] or 0) for r in rows) / n
        print(f"| {' | '.join(k)} | {n} | {sr:.1f} | {gc:.1f} | {ia} ({undoc}) | "
              f"{probes:.2f} | {calls:.1f} |" + (f" {tokens:,.0f} |" if tokened else "")
              + f" {secs:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

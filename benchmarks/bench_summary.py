"""Per-method summary of one or more sweep databases, as a Markdown table for the README.

    python benchmarks/bench_summary.py results.sqlite [more.sqlite ...]

SR and GC are percentages over all episodes of a method (every task type and level); IA is the
total number of irreversible actions; probes and seconds are means per episode.
"""

from __future__ import annotations

import sqlite3
import sys
from collections import defaultdict

ORDER = ("cap", "lemur", "codesift", "llm-planner", "autogen", "nesyro", "nesyro-no-lc",
         "nesyro-no-csc", "nesyro-complete")


def main(paths: list[str]) -> int:
    rows: dict[tuple[str, str, str, str], list[tuple]] = defaultdict(list)
    for path in paths:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        for r in con.execute(
            "select method, env, writer, csc_model, sr, gc, ia, probes, wall_seconds "
            "from episodes"
        ):
            rows[(r[1], r[0], r[2], r[3] or "none")].append(r[4:])
    print("| env | method | writer | CSC model | episodes | SR % | GC % | IA | probes/ep | s/ep |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    def key(k: tuple[str, str, str, str]) -> tuple:
        return (k[0], ORDER.index(k[1]) if k[1] in ORDER else 99, k[3])
    for k in sorted(rows, key=key):
        v = rows[k]
        n = len(v)
        sr = 100 * sum(x[0] for x in v) / n
        gc = 100 * sum(x[1] for x in v) / n
        ia = sum(x[2] for x in v)
        probes = sum(x[3] for x in v) / n
        secs = sum(x[4] for x in v) / n
        print(f"| {k[0]} | {k[1]} | {k[2]} | {k[3]} | {n} | {sr:.1f} | {gc:.1f} | {ia} | "
              f"{probes:.2f} | {secs:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

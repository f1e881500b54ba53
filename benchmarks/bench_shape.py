"""Does a sweep show the shape of the paper's findings? Prints each check and whether it holds.

    python benchmarks/bench_shape.py results.sqlite [--env tabletop]

Checks (the paper's Tables 2 and 5, as statements about ours): NeSyRo's SR is at least every
baseline's at High, Low and Stochastic for every task type; removing CSC or LC costs SR or adds
IA (High and Low averaged); NeSyRo-Complete is at least NeSyRo. Every figure printed comes from
the database; nothing is asserted here.
"""

from __future__ import annotations

import argparse
import sys
from collections import defaultdict

from rich.console import Console
from rich.table import Table

from nesyro.bench.store import Store

BASELINES = ("cap", "lemur", "codesift", "llm-planner", "autogen")
LEVELS = ("high", "low", "stochastic")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("db")
    ap.add_argument("--env", default=None)
    args = ap.parse_args(argv)
    with Store(args.db, readonly=True) as store:
        rows = store.rows({"env": args.env} if args.env else None)
    sr: dict[tuple[str, str, str], list[int]] = defaultdict(list)
    ia: dict[tuple[str, str], int] = defaultdict(int)
    for r in rows:
        sr[(r["method"], r["task_type"], r["level"])].append(r["sr"])
        if r["level"] in ("high", "low"):
            ia[(r["method"], r["task_type"])] += r["ia"] or 0

    def rate(method: str, tt: str, levels: tuple[str, ...]) -> float | None:
        vals = [v for lv in levels for v in sr.get((method, tt, lv), [])]
        return 100 * sum(vals) / len(vals) if vals else None

    types = sorted({k[1] for k in sr})
    out = Console()
    t = Table(title="NeSyRo SR ≥ every baseline (per task type and level)", title_justify="left")
    for c in ("task type", "level", "nesyro", "best baseline", "holds"):
        t.add_column(c)
    held = total = 0
    for tt in types:
        for lv in LEVELS:
            ours = rate("nesyro", tt, (lv,))
            best = max(
                ((rate(m, tt, (lv,)), m) for m in BASELINES if rate(m, tt, (lv,)) is not None),
                default=(None, ""),
            )
            if ours is None or best[0] is None:
                continue
            ok = ours >= best[0]
            held += ok
            total += 1
            t.add_row(tt, lv, f"{ours:.0f}", f"{best[1]} {best[0]:.0f}", "yes" if ok else "NO")
    out.print(t)
    out.print(f"held in {held} of {total} cells")
    a = Table(title="Ablations (High and Low averaged)", title_justify="left")
    for c in ("task type", "nesyro SR / IA", "no-csc SR / IA", "no-lc SR / IA", "complete SR"):
        a.add_column(c)
    for tt in types:
        cells = []
        for m in ("nesyro", "nesyro-no-csc", "nesyro-no-lc"):
            v = rate(m, tt, ("high", "low"))
            cells.append("—" if v is None else f"{v:.0f} / {ia[(m, tt)]}")
        c = rate("nesyro-complete", tt, ("complete",))
        a.add_row(tt, *cells, "—" if c is None else f"{c:.0f}")
    out.print(a)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Does a run show the shape of the paper's findings? Prints each check and whether it holds.

    python benchmarks/bench_shape.py results.sqlite [--env tabletop]
    python benchmarks/bench_shape.py --writer-json fit.json     # bench_writer_profile --json

Checks (the paper's Tables 2 and 5, as statements about ours), each printed with the paper's
figure beside ours:

* observability (either source): the re-planners (LLM-Planner, AutoGen) degrade with
  observability — SR Complete > Low > High, losing at least 15 points to Low and 30 to High;
  every baseline loses SR from Complete to High; NeSyRo degrades least (its drop from Complete
  to Low and to High is the smallest of the six methods); NeSyRo has the best SR at High and at
  Stochastic (means over task types);
* per cell (a sweep database): NeSyRo's SR is at least every baseline's at High, Low and
  Stochastic for every task type; removing CSC or LC costs SR or adds IA (High and Low
  averaged).

Where NeSyRo with CSC was not run (the writer fits run without a CSC model), NeSyRo without
CSC stands in its row, labelled as such. Every figure printed comes from the input; nothing is
asserted here.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from collections.abc import Callable

import bench_writer_profile as bwp
from rich.console import Console
from rich.table import Table

BASELINES = ("cap", "lemur", "codesift", "llm-planner", "autogen")
REPLANNERS = ("llm-planner", "autogen")
LEVELS = ("high", "low", "stochastic")
SR = Callable[[str, str], "float | None"]
"""``(method, level) -> mean SR over task types`` (None where it was not run)."""


def paper_sr() -> SR:
    """The paper's Table 2 as an :data:`SR` (read by ``bench_writer_profile``'s reader)."""

    def get(method: str, level: str) -> float | None:
        by_type = bwp.paper_sr(method, level)
        return sum(by_type.values()) / len(by_type) if by_type else None

    return get


def observability_checks(ours: SR, theirs: SR) -> list[tuple[str, str, str, bool | None]]:
    """(statement, paper's figures, ours, holds for ours) for each observability finding."""
    out: list[tuple[str, str, str, bool | None]] = []

    def fmt(sr: SR, m: str, levels: tuple[str, ...]) -> str:
        vals = [sr(m, lv) for lv in levels]
        return " > ".join("–" if v is None else f"{v:.1f}" for v in vals)

    def drop(sr: SR, m: str, lv: str) -> float | None:
        c, x = sr(m, "complete"), sr(m, lv)
        return None if c is None or x is None else c - x

    for m in REPLANNERS:
        c, lo, hi = (ours(m, lv) for lv in ("complete", "low", "high"))
        ok = None if None in (c, lo, hi) else c > lo > hi  # type: ignore[operator]
        out.append(
            (
                f"{bwp.paper_row(m)} degrades: SR Complete > Low > High",
                fmt(theirs, m, ("complete", "low", "high")),
                fmt(ours, m, ("complete", "low", "high")),
                ok,
            )
        )
        for lv, need in (("low", 15.0), ("high", 30.0)):
            d, p = drop(ours, m, lv), drop(theirs, m, lv)
            out.append(
                (
                    f"{bwp.paper_row(m)} loses ≥ {need:.0f} points from Complete to "
                    f"{lv.capitalize()}",
                    "–" if p is None else f"{p:.1f}",
                    "–" if d is None else f"{d:.1f}",
                    None if d is None else d >= need,
                )
            )
    for m in BASELINES:
        d, p = drop(ours, m, "high"), drop(theirs, m, "high")
        out.append(
            (
                f"{bwp.paper_row(m)} loses SR from Complete to High",
                "–" if p is None else f"{p:.1f}",
                "–" if d is None else f"{d:.1f}",
                None if d is None else d > 0,
            )
        )
    for lv in ("low", "high"):
        ds = {m: drop(ours, m, lv) for m in (*BASELINES, "nesyro")}
        ps = {m: drop(theirs, m, lv) for m in (*BASELINES, "nesyro")}
        known = {m: d for m, d in ds.items() if d is not None and m != "nesyro"}
        mine = ds["nesyro"]
        worst = min(known.items(), key=lambda kv: kv[1]) if known else None
        out.append(
            (
                f"NeSyRo degrades least from Complete to {lv.capitalize()} (its drop vs the "
                "smallest baseline drop)",
                f"{ps['nesyro']:.1f} vs {min(v for k, v in ps.items() if k != 'nesyro'):.1f}",
                "–"
                if mine is None or worst is None
                else f"{mine:.1f} vs {worst[1]:.1f} ({bwp.paper_row(worst[0])})",
                None if mine is None or worst is None else mine < worst[1],
            )
        )
    for lv in ("high", "stochastic"):
        mine = ours("nesyro", lv)
        known = {m: ours(m, lv) for m in BASELINES if ours(m, lv) is not None}
        best = max(known.items(), key=lambda kv: kv[1]) if known else None  # type: ignore[arg-type, return-value]
        pb = max(v for m in BASELINES if (v := theirs(m, lv)) is not None)
        out.append(
            (
                f"NeSyRo has the best SR at {lv.capitalize()}",
                f"{theirs('nesyro', lv):.1f} vs {pb:.1f}",
                "–"
                if mine is None or best is None
                else f"{mine:.1f} vs {best[1]:.1f} ({bwp.paper_row(best[0])})",
                None if mine is None or best is None else mine > best[1],
            )
        )
    return out


def print_checks(out: Console, checks: list[tuple[str, str, str, bool | None]], note: str) -> None:
    t = Table(
        title=f"The paper's observability findings, as predictions ({note})", title_justify="left"
    )
    for c in ("finding", "paper", "ours", "holds"):
        t.add_column(c)
    for stmt, paper, ours, ok in checks:
        t.add_row(stmt, paper, ours, "not run" if ok is None else "yes" if ok else "[red]NO[/]")
    out.print(t)
    decided = [ok for *_, ok in checks if ok is not None]
    out.print(
        f"held: {sum(decided)} of {len(decided)} checks ({len(checks) - len(decided)} not run)"
    )


def from_writer_json(path: str) -> tuple[SR, str]:
    """Mean SR per (method, level) over task types from ``bench_writer_profile.py --json``;
    a level run on several seed sets is pooled by episode count."""
    with open(path, encoding="utf-8") as fh:
        data = json.load(fh)
    acc: dict[tuple[str, str], dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for s in data["sets"].values():
        for m, cell in s["cells"].items():
            for lv, c in cell["levels"].items():
                for tt, v in c["by_type"].items():
                    acc[(m, lv)][tt] += [v["SR"]] * int(v["n"])
    means = {k: sum(sum(v) / len(v) for v in by.values()) / len(by) for k, by in acc.items() if by}
    has_csc = any(m == "nesyro" for m, _ in means)

    def get(method: str, level: str) -> float | None:
        if method == "nesyro" and not has_csc:
            method = "nesyro-no-csc"
        return means.get((method, level))

    return get, "NeSyRo without CSC stands in NeSyRo's row" if not has_csc else "NeSyRo with CSC"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("db", nargs="?", help="a sweep's SQLite database")
    ap.add_argument("--env", default=None)
    ap.add_argument("--writer-json", help="bench_writer_profile.py --json output instead of a db")
    args = ap.parse_args(argv)
    out = Console(width=160)
    if args.writer_json:
        try:
            ours, note = from_writer_json(args.writer_json)
        except (OSError, ValueError, KeyError) as e:
            print(
                f"error: cannot read {args.writer_json}: {e}; pass the file written by "
                "bench_writer_profile.py --json",
                file=sys.stderr,
            )
            return 2
        print_checks(out, observability_checks(ours, paper_sr()), note)
        return 0
    if not args.db:
        print("error: give a sweep database or --writer-json FILE", file=sys.stderr)
        return 2
    from nesyro.bench.store import Store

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

    def mean_sr(method: str, level: str) -> float | None:
        if method == "nesyro" and not any(k[0] == "nesyro" for k in sr):
            method = "nesyro-no-csc"
        vals = [rate(method, tt, (level,)) for tt in types]
        vals = [v for v in vals if v is not None]
        return sum(vals) / len(vals) if vals else None

    print_checks(out, observability_checks(mean_sr, paper_sr()), "means over task types")
    return 0


if __name__ == "__main__":
    sys.exit(main())

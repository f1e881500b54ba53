"""Did a change leave a sweep's results alone? Rerun a stored sweep's episodes with the code as
it is now and compare, episode by episode.

Two levels of sameness are reported per method: *rows* identical apart from timings (what a
refactor must keep: every stored column and the whole trace), and *decisions* identical (SR,
GC, IA, undocumented IA, probe steps and the executed calls: what a speed-up must keep while
its own costs change). Wall seconds per episode of both runs are printed beside them; compare
them only between methods of the same run (machine load differs between runs).

    python benchmarks/compare_sweeps.py BASE.sqlite AFTER.sqlite [--rerun] [--methods a,b]
        [--workers N] [--faults llm] [--json]

``--rerun`` runs BASE's episodes (those of ``--methods``, default all) into AFTER first, with the
given mistake profile and the CLI's other defaults; without it AFTER must hold them already.
BASE is made by any earlier ``nesyro bench`` (e.g. from a worktree of the commit before).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections import defaultdict
from typing import Any

from nesyro.bench.runner import run_sweep
from nesyro.bench.store import comparable, rows_from
from nesyro.bench.suite import EpisodeKey
from nesyro.config import resolve

Key = tuple[str, str, str, str, int, float]


def key_of(row: dict[str, Any]) -> Key:
    return (row["method"], row["env"], row["task"], row["level"], row["seed"], row["noise"])


def decisions(row: dict[str, Any]) -> tuple[Any, ...]:
    trace = row.get("trace") or {}
    calls = [s.get("call") for s in trace.get("trajectory", [])]
    return (row["sr"], row["gc"], row["ia"], row["ia_undoc"], row["probes"], calls)


def compare(base: list[dict[str, Any]], after: list[dict[str, Any]]) -> dict[str, Any]:
    new = {key_of(r): r for r in after}
    per: dict[str, dict[str, Any]] = defaultdict(
        lambda: {"episodes": 0, "rows_same": 0, "decisions_same": 0, "missing": 0,
                 "wall_base": [], "wall_after": [], "differ": []}
    )
    for r in base:
        m = per[r["method"]]
        m["episodes"] += 1
        other = new.get(key_of(r))
        if other is None:
            m["missing"] += 1
            continue
        m["rows_same"] += comparable(r) == comparable(other)
        same = decisions(r) == decisions(other)
        m["decisions_same"] += same
        if not same:
            m["differ"].append(list(key_of(r))[1:5])
        m["wall_base"].append(r["wall_seconds"])
        m["wall_after"].append(other["wall_seconds"])
    out = {}
    for method, m in sorted(per.items()):
        out[method] = {
            **{k: m[k] for k in ("episodes", "rows_same", "decisions_same", "missing")},
            "wall_s_base": round(statistics.fmean(m["wall_base"]), 3) if m["wall_base"] else None,
            "wall_s_after": (round(statistics.fmean(m["wall_after"]), 3)
                             if m["wall_after"] else None),
            "differ": m["differ"][:10],
        }
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("base")
    ap.add_argument("after")
    ap.add_argument("--rerun", action="store_true", help="run BASE's episodes into AFTER first")
    ap.add_argument("--methods", default=None, help="comma-separated (default: all in BASE)")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--faults", default="llm", help="the rerun's mistake profile (default llm)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    chosen = set(args.methods.split(",")) if args.methods else None
    base = [r for r in rows_from([args.base], with_trace=True)
            if chosen is None or r["method"] in chosen]
    if not base:
        print(f"error: {args.base} holds no episodes of those methods", file=sys.stderr)
        return 2
    if args.rerun:
        keys = [EpisodeKey(*key_of(r)) for r in base]
        run_sweep(keys, args.after, settings=resolve(faults=args.faults), workers=args.workers)
    result = compare(base, rows_from([args.after], with_trace=True))
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"{'method':22} {'episodes':>8} {'rows same':>10} {'decide same':>12} "
          f"{'s/ep base':>10} {'s/ep after':>11}")
    for method, m in result.items():
        if m["missing"] == m["episodes"]:
            print(f"{method:22} {m['episodes']:8}   (not in {args.after})")
            continue
        print(f"{method:22} {m['episodes']:8} {m['rows_same']:10} {m['decisions_same']:12} "
              f"{m['wall_s_base'] or 0:10.3f} {m['wall_s_after'] or 0:11.3f}"
              + (f"  ({m['missing']} not rerun)" if m["missing"] else ""))
        for d in m["differ"]:
            print(f"    differs: {' '.join(map(str, d))}")
    total = sum(m["episodes"] - m["missing"] for m in result.values())
    rows = sum(m["rows_same"] for m in result.values())
    dec = sum(m["decisions_same"] for m in result.values())
    print(f"{rows} of {total} rows identical apart from timings; {dec} of {total} decide the same")
    return 0


if __name__ == "__main__":
    sys.exit(main())

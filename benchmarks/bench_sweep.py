"""Sweep throughput: run a benchmark sweep, print wall time and episodes/s, write a report.

Why: the paper's grid is 6 methods × 8 tasks × 4 levels × 10 trials per scene; knowing the
episodes/s of an executor and worker count says how long a full replication takes and whether
the CSC model (much slower than the offline writer, planner and Z3) dominates.

Run: python benchmarks/bench_sweep.py [--env tabletop] [--methods all] [--trials 1]
         [--workers N] [--executor pool|ray|serial] [--csc] [--db FILE] [--out DIR]
Without --csc the sweep runs --no-csc (NeSyRo validates with LC only). A fresh temporary
database is used unless --db names one (an existing one is resumed, so its stored episodes
are not timed again).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from nesyro.bench.report import report
from nesyro.bench.runner import EXECUTORS, SweepError, default_workers, run_sweep
from nesyro.bench.store import StoreError
from nesyro.bench.suite import grid, parse_methods
from nesyro.config import resolve


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--env", default="tabletop")
    p.add_argument("--methods", default="all", help="comma-separated ids or 'all'")
    p.add_argument("--levels", default="all")
    p.add_argument("--tasks", default=None, help="comma-separated task ids (default all)")
    p.add_argument("--trials", type=int, default=1, help="seeds 0..N-1 (default 1)")
    p.add_argument("--executor", choices=EXECUTORS, default="pool")
    p.add_argument("--workers", type=int, default=None, help="default: one per core")
    p.add_argument("--address", default=None, help="Ray cluster address")
    p.add_argument("--csc", action="store_true", help="include the CSC model (slow)")
    p.add_argument("--db", type=Path, default=None, help="results file (default: temporary)")
    p.add_argument("--out", type=Path, default=None, help="report directory (default: by db)")
    p.add_argument("--quiet", action="store_true", help="no live progress")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        keys = grid(args.env, parse_methods(args.methods), args.levels, args.trials, args.tasks)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    tmp = None
    if args.db is None:
        tmp = tempfile.mkdtemp(prefix="nesyro-sweep-")
        args.db = Path(tmp) / "results.sqlite"
    out = args.out or args.db.parent / "report"
    workers = args.workers or (1 if args.executor == "serial" else default_workers())
    print(
        f"{len(keys)} episodes: {args.env}, {len({k.method for k in keys})} methods, "
        f"{args.trials} trials, {args.executor} × {workers}, "
        f"{'with' if args.csc else 'without'} CSC, {os.cpu_count()} CPUs, "
        f"load {os.getloadavg()[0]:.2f}"
    )
    try:
        summary = run_sweep(
            keys,
            args.db,
            executor=args.executor,
            workers=workers,
            address=args.address,
            settings=resolve(csc=None if args.csc else "none", faults="0"),
            progress=not args.quiet,
        )
    except (SweepError, StoreError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(
        f"ran {summary.ran} episodes ({summary.skipped} already stored, {summary.errors} errors) "
        f"in {summary.seconds:.1f} s wall: {summary.episodes_per_second:.2f} episodes/s"
    )
    t0 = time.perf_counter()
    result = report([args.db], out)
    print(
        f"report: {result.markdown} ({time.perf_counter() - t0:.1f} s, {len(result.plots)} plots)"
    )
    print(f"results: {args.db}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

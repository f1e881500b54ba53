"""CaP at Complete with a writer mistake profile, ours beside the paper's (Table 2, last column).

The ``llm`` profile (:mod:`nesyro.offline.profiles`) is calibrated so that Code as Policies at the
Complete level of the tabletop matches the paper's CaP at Complete per task type. This script
reproduces that: it runs CaP (no CSC model needed) on every tabletop task at Complete over the
calibration seeds (1000..1039 by default, never used by the benchmark) and the benchmark seeds
(0..9), and prints SR and GC per task type, with the paper's numbers beside them.

    python benchmarks/bench_writer_profile.py                 # llm profile, both seed sets
    python benchmarks/bench_writer_profile.py --profile mild --seeds 0-9
    python benchmarks/bench_writer_profile.py --seeds 1000-1039 --per-task
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from importlib import resources
from typing import Any

from rich.console import Console
from rich.table import Table

CALIBRATION = "1000-1039"
BENCHMARK = "0-9"
_PLANNER: Any = None


def parse_seeds(text: str) -> list[int]:
    """``0-9``, ``1000-1039``, ``1,2,5`` or a mix: ``0-4,7``."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        out.extend(range(int(lo), int(hi) + 1) if sep else [int(lo)])
    if not out:
        raise ValueError(f"no seeds in {text!r}")
    return out


def paper_cap_complete() -> dict[str, dict[str, float]]:
    data = json.loads(resources.files("nesyro.data").joinpath("paper_tables.json").read_text())
    table = data["table2_rlbench"]["data"]
    return {tt: {k: v["mean"] for k, v in d["CaP"]["Complete"].items()} for tt, d in table.items()}


def _episode(job: tuple[str, int, str, str]) -> tuple[str, str, int, bool, float, int, str]:
    """One CaP episode at Complete: (task, task_type, seed, success, gc, IA, writer)."""
    global _PLANNER
    task, seed, profile, env_name = job
    from nesyro.agent.build import default_writer, make_agent
    from nesyro.envs.registry import make
    from nesyro.symbolic.planner import FastDownward

    if _PLANNER is None:
        _PLANNER = FastDownward(timeout_s=30.0)
    _PLANNER.clear_cache()
    writer = default_writer(_PLANNER, profile, seed)
    agent = make_agent("cap", writer=writer, planner=_PLANNER, csc=None)
    tr = agent.run(make(env_name), task, "complete", seed)
    ok = tr.success and tr.status == "ok"
    return task, tr.task_type, seed, ok, tr.gc, tr.irreversible_actions, tr.writer


def run(
    profile: str, seeds: list[int], env_name: str = "tabletop", workers: int = 1
) -> list[tuple[str, str, int, bool, float, int, str]]:
    from nesyro.envs.registry import make

    tasks = [t.id for t in make(env_name).tasks()]
    jobs = [(t, s, profile, env_name) for t in tasks for s in seeds]
    if workers <= 1:
        return [_episode(j) for j in jobs]
    with ProcessPoolExecutor(workers) as pool:
        return list(pool.map(_episode, jobs, chunksize=4))


def summarise(rows: list[tuple[str, str, int, bool, float, int, str]], key: int = 1) -> dict:
    acc: dict[str, list[tuple[bool, float, int]]] = defaultdict(list)
    for r in rows:
        acc[r[key]].append((r[3], r[4], r[5]))
    return {
        k: {
            "n": len(v),
            "SR": 100.0 * sum(x[0] for x in v) / len(v),
            "GC": 100.0 * sum(x[1] for x in v) / len(v),
            "IA": sum(x[2] for x in v) / len(v),
        }
        for k, v in acc.items()
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--profile", default="llm", help="none, mild, llm or a rate in [0, 1]")
    parser.add_argument(
        "--seeds",
        action="append",
        help=f"seed set(s), e.g. 0-9 (default: {CALIBRATION} and {BENCHMARK}); repeatable",
    )
    parser.add_argument("--env", default="tabletop")
    parser.add_argument("--workers", type=int, default=min(4, os.cpu_count() or 1))
    parser.add_argument("--per-task", action="store_true", help="also a row per task")
    parser.add_argument("--json", help="write the numbers here as JSON")
    args = parser.parse_args(argv)

    from nesyro.envs.base import TASK_TYPES
    from nesyro.offline.profiles import parse_faults

    try:
        parse_faults(args.profile)
        sets = [(s, parse_seeds(s)) for s in (args.seeds or [CALIBRATION, BENCHMARK])]
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    paper = paper_cap_complete()
    console = Console(width=160)
    out: dict[str, Any] = {"profile": args.profile, "env": args.env, "sets": {}}
    results = {}
    for label, seeds in sets:
        t0 = time.perf_counter()
        rows = run(args.profile, seeds, args.env, args.workers)
        results[label] = (summarise(rows), summarise(rows, 0), time.perf_counter() - t0)
        out["writer"] = rows[0][6] if rows else ""
        out["sets"][label] = {"by_type": results[label][0], "by_task": results[label][1]}
    table = Table(
        title=f"CaP at Complete on {args.env}, writer {out.get('writer', '?')} "
        f"(profile {args.profile}) vs the paper (Table 2)",
        title_justify="left",
    )
    table.add_column("task type")
    table.add_column("paper SR", justify="right")
    for label, _ in sets:
        table.add_column(f"SR seeds {label}", justify="right")
        table.add_column("Δ", justify="right")
        table.add_column("GC", justify="right")
        table.add_column("IA/ep", justify="right")
    types = [t for t in TASK_TYPES if any(t in results[lb][0] for lb, _ in sets)]
    for tt in [*types, "Total"]:
        ref = (
            paper.get(tt, {}).get("SR")
            if tt != "Total"
            else sum(paper[t]["SR"] for t in types) / len(types)
        )
        cells = [tt, f"{ref:.0f}" if ref is not None else "–"]
        for label, _ in sets:
            by = results[label][0]
            if tt == "Total":
                rows_n = sum(v["n"] for v in by.values())
                s = {
                    k: sum(v[k] * v["n"] for v in by.values()) / rows_n for k in ("SR", "GC", "IA")
                }
            else:
                s = by.get(tt)
            if s is None:
                cells += ["–"] * 4
                continue
            delta = s["SR"] - ref if ref is not None else 0.0
            style = "green" if abs(delta) <= 10 else "red"
            cells += [
                f"{s['SR']:.1f}",
                f"[{style}]{delta:+.1f}[/]",
                f"{s['GC']:.1f}",
                f"{s['IA']:.2f}",
            ]
        table.add_row(*cells)
    console.print(table)
    if args.per_task:
        pt = Table(title="per task", title_justify="left")
        pt.add_column("task")
        for label, _ in sets:
            pt.add_column(f"SR {label}", justify="right")
        tasks = sorted({t for lb, _ in sets for t in results[lb][1]})
        for t in tasks:
            pt.add_row(
                t, *(f"{results[lb][1].get(t, {}).get('SR', float('nan')):.0f}" for lb, _ in sets)
            )
        console.print(pt)
    for label, _ in sets:
        console.print(f"seeds {label}: {results[label][2]:.1f} s")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

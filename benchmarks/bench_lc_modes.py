"""The three LC modes side by side: SR, IA and probes of NeSyRo w/o CSC (LC alone decides).

    python benchmarks/bench_lc_modes.py [--env tabletop] [--seeds 3] [--db-dir DIR]

Every mode runs the same episodes (all tasks of the scene × High, Low, Stochastic, Complete ×
seeds 0..n-1) through ``nesyro.bench.runner.run_sweep`` with ``lc=...``, one SQLite database
per mode (resumed if it exists), and the table is read back from the stored rows; the LC mode
each row ran under is checked against its trace. CSC is off, so a skill passes on LC alone:
the comparison shows what each definition of LC lets through (IA) and what it costs (probes).

``--lc-min 0.5`` (repeatable) adds probabilistic rows with a laxer acceptance threshold than
the default 0.9, run in-process on the same episodes: the trade of probes for risk that only
the probabilistic mode can make.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from nesyro.bench.runner import run_sweep
from nesyro.bench.store import rows_from
from nesyro.bench.suite import grid
from nesyro.config import resolve
from nesyro.envs.base import LEVELS

MODES = ("paper", "strict", "probabilistic")
METHOD = "nesyro-no-csc"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="tabletop")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--db-dir", default=None, help="keep the databases here (default: temp)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--lc-min", type=float, action="append", default=None,
                    help="extra probabilistic rows with this acceptance threshold")
    args = ap.parse_args()
    db_dir = Path(args.db_dir or tempfile.mkdtemp(prefix="nesyro-lc-"))
    keys = grid(args.env, [METHOD], ",".join(LEVELS), args.seeds, None, 0.0)
    rows: dict[str, list[dict]] = {}
    seconds: dict[str, float] = {}
    for mode in MODES:
        db = db_dir / f"lc-{mode}.sqlite"
        summary = run_sweep(keys, db, executor="serial" if args.workers == 1 else "pool",
                            workers=args.workers, progress=False,
                            settings=resolve(csc="none", faults="0", lc=mode))
        seconds[mode] = summary.seconds
        rows[mode] = rows_from([db], {"method": METHOD, "env": args.env}, with_trace=True)
        bad = [r for r in rows[mode] if (r["trace"] or {}).get("lc_mode") != mode]
        if bad:
            raise SystemExit(f"{db}: {len(bad)} rows did not run under LC mode {mode}")
    for lc_min in args.lc_min or ():
        name = f"probabilistic, lc_min {lc_min:g}"
        t0 = time.perf_counter()
        rows[name] = _in_process(keys, lc_min)
        seconds[name] = time.perf_counter() - t0
    modes = list(rows)
    writer = {r["writer"] for rs in rows.values() for r in rs}
    print(f"# LC modes · {args.env} · {METHOD} (CSC off) · writer {', '.join(sorted(writer))}")
    print(f"# {len(keys)} episodes per mode: all tasks × {', '.join(LEVELS)} × seeds "
          f"0..{args.seeds - 1}; databases in {db_dir}\n")
    print("| LC mode | level | SR % | GC % | IA | probe steps / ep | planner calls / ep "
          "| errors |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for mode in modes:
        by_level: dict[str, list[dict]] = defaultdict(list)
        for r in rows[mode]:
            by_level[r["level"]].append(r)
        for level in (*LEVELS, "all"):
            rs = rows[mode] if level == "all" else by_level[level]
            if not rs:
                continue
            n = len(rs)
            sr = 100.0 * sum(r["sr"] for r in rs) / n
            gc = 100.0 * sum(r["gc"] for r in rs) / n
            ia = sum(r["ia"] or 0 for r in rs)
            probes = sum(r["probes"] or 0 for r in rs) / n
            planner = sum(r["planner_calls"] or 0 for r in rs) / n
            errors = sum(r["status"] == "error" for r in rs)
            name = f"**{mode}**" if level == "all" else mode
            print(f"| {name} | {level} | {sr:.1f} | {gc:.1f} | {ia} | {probes:.2f} | "
                  f"{planner:.1f} | {errors} |")
    print()
    by_type: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for mode in modes:
        for r in rows[mode]:
            by_type[mode, r["task_type"]].append(r)
    types = sorted({t for _, t in by_type})
    print("| LC mode | " + " | ".join(f"{t} SR / IA" for t in types) + " |")
    print("|---|" + "---:|" * len(types))
    for mode in modes:
        cells = []
        for t in types:
            rs = by_type[mode, t]
            cells.append(f"{100.0 * sum(r['sr'] for r in rs) / len(rs):.0f} / "
                         f"{sum(r['ia'] or 0 for r in rs)}")
        print(f"| {mode} | " + " | ".join(cells) + " |")
    print("\n" + ", ".join(f"{m} {seconds[m]:.0f} s" for m in modes))


def _in_process(keys, lc_min: float) -> list[dict]:
    """The probabilistic mode with another lc_min, episode by episode, rows shaped like the
    store's."""
    from nesyro.agent.build import default_writer, make_agent
    from nesyro.agent.pipeline import NeSyRoConfig
    from nesyro.envs.registry import make
    from nesyro.symbolic.planner import FastDownward

    planner = FastDownward(timeout_s=30.0)
    config = NeSyRoConfig(lc="probabilistic", lc_min=lc_min)
    envs: dict[str, object] = {}
    out = []
    for k in keys:
        env = envs.setdefault(k.env, make(k.env))
        planner.clear_cache()
        agent = make_agent(k.method, writer=default_writer(planner, 0.0, k.seed),
                           planner=planner, csc=None, config=config)
        t = agent.run(env, k.task, k.level, k.seed, k.noise)
        out.append({"level": k.level, "task_type": t.task_type, "sr": int(t.success),
                    "gc": t.gc, "ia": t.irreversible_actions, "probes": t.probes_executed,
                    "planner_calls": t.costs.planner_calls, "status": t.status,
                    "writer": t.writer})
    return out


if __name__ == "__main__":
    main()

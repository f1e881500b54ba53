"""Foundation costs of an episode: planner latency on the scenes' real problems, and reset time.

What it measures, over every task x observability level x seed of the selected scenes:

* **Full knowledge -> task goal**: the episode's optimal-plan question, with the default
  satisficing search and with ``FastDownward.OPTIMAL`` (A* + LM-cut).
* **Partial belief -> task goal**: ``Belief().update(obs)`` of the reset observation at that
  level, planned for with the default search: what LC validation asks. Many are unsolvable,
  because the hidden facts the goal needs are unknown; the share is reported.
* **Episode reset** (``env.reset``) and, for reference, PDDL text generation (``planning_task``).

Uncached policy: *first occurrence*. Each kind of problem has its own planner, fresh at the
start (after one unmeasured warm-up solve and ``clear_cache()``). The first time a distinct
problem text appears it is solved uncached; an identical second ``solve()`` right after it is
the cached figure. Levels share one world per seed, so the full-knowledge problem recurs at
every level (and partial beliefs of different levels can coincide): such repeats are cache hits,
counted under "repeats" and left out of both latency rows.

Run: python benchmarks/bench_foundation.py [--seeds N] [--json out.json]
     [--scenes tabletop realworld] [--tasks ID ...] [--levels high low ...] [--timeout S]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from nesyro.envs.base import Level
from nesyro.envs.registry import make
from nesyro.envs.symbolic_env import SymbolicEnv
from nesyro.symbolic.belief import Belief
from nesyro.symbolic.pddl import planning_task
from nesyro.symbolic.planner import FastDownward, PlanFound, PlannerTimeout, Unsolvable

DEFAULT_SEEDS = 10
DEFAULT_SCENES = ("tabletop", "realworld")
DEFAULT_TIMEOUT_S = 60.0
UNCACHED_POLICY = "first_occurrence"

#: (key, label, search string) of the three kinds of planning problems.
KINDS: tuple[tuple[str, str, str], ...] = (
    ("full_satisficing", "full knowledge, satisficing", FastDownward.SATISFICING),
    ("full_optimal", "full knowledge, optimal", FastDownward.OPTIMAL),
    ("partial_satisficing", "partial belief, satisficing", FastDownward.SATISFICING),
)


# ---------------------------------------------------------------------------------------------
# Statistics
# ---------------------------------------------------------------------------------------------


def percentile(values: Sequence[float], q: float) -> float:
    """Linear-interpolation percentile (as numpy's default); ``nan`` for no values."""
    if not values:
        return math.nan
    xs = sorted(values)
    pos = (len(xs) - 1) * q / 100.0
    lo, hi = math.floor(pos), math.ceil(pos)
    return xs[lo] + (xs[hi] - xs[lo]) * (pos - lo)


def summary(seconds: Sequence[float], scale: float) -> dict[str, float | int]:
    """n, p50, p95, max and mean of ``seconds``, multiplied by ``scale`` (1e3: ms, 1e6: us)."""
    xs = [s * scale for s in seconds]
    return {
        "n": len(xs),
        "p50": percentile(xs, 50),
        "p95": percentile(xs, 95),
        "max": max(xs) if xs else math.nan,
        "mean": statistics.fmean(xs) if xs else math.nan,
    }


# ---------------------------------------------------------------------------------------------
# Measurement
# ---------------------------------------------------------------------------------------------


@dataclass
class KindStats:
    """Samples of one kind of problem, with its own planner (and hence its own cache)."""

    key: str
    label: str
    planner: FastDownward
    seen: set[tuple[str, str]] = field(default_factory=set)
    occurrences: int = 0
    repeats: int = 0
    uncached: list[float] = field(default_factory=list)
    cached: list[float] = field(default_factory=list)
    translate: list[float] = field(default_factory=list)
    search: list[float] = field(default_factory=list)
    solvable: int = 0
    unsolvable: int = 0
    unsolvable_by_translator: int = 0
    timeouts: int = 0
    errors: int = 0
    not_cached: int = 0  # second solves that were not cache hits (should stay 0)
    solve_calls: int = 0

    def measure(self, dom: str, prob: str) -> None:
        self.occurrences += 1
        key = (dom, prob)
        if key in self.seen:
            self.repeats += 1
            self.solve_calls += 1
            self.planner.solve(dom, prob)  # a cache hit, as an agent would get it; not timed
            return
        self.seen.add(key)
        t0 = time.perf_counter()
        result = self.planner.solve(dom, prob)
        self.uncached.append(time.perf_counter() - t0)
        self.solve_calls += 1
        if isinstance(result, PlanFound):
            self.solvable += 1
            self.translate.append(result.translate_seconds)
            self.search.append(result.search_seconds)
        elif isinstance(result, Unsolvable):
            self.unsolvable += 1
            self.unsolvable_by_translator += result.reason.startswith("translator:")
        elif isinstance(result, PlannerTimeout):
            self.timeouts += 1
            return  # not cached: a second solve would run the planner again
        else:
            self.errors += 1
            return
        hits = self.planner.cache_info().hits
        t0 = time.perf_counter()
        self.planner.solve(dom, prob)
        self.cached.append(time.perf_counter() - t0)
        self.solve_calls += 1
        self.not_cached += self.planner.cache_info().hits != hits + 1

    def to_json(self) -> dict[str, Any]:
        definite = self.solvable + self.unsolvable
        return {
            "label": self.label,
            "search": self.planner.search,
            "occurrences": self.occurrences,
            "distinct": len(self.seen),
            "repeats": self.repeats,
            "uncached_ms": summary(self.uncached, 1e3),
            "cached_ms": summary(self.cached, 1e3),
            "translate_ms_p50": percentile([s * 1e3 for s in self.translate], 50),
            "search_ms_p50": percentile([s * 1e3 for s in self.search], 50),
            "solvable": self.solvable,
            "unsolvable": self.unsolvable,
            "unsolvable_by_translator": self.unsolvable_by_translator,
            "timeouts": self.timeouts,
            "errors": self.errors,
            "solvable_share": self.solvable / definite if definite else math.nan,
            "unsolvable_share": self.unsolvable / definite if definite else math.nan,
            "not_cached_second_solves": self.not_cached,
            "solve_calls": self.solve_calls,
        }


def _envs(
    scenes: Sequence[str], tasks: Sequence[str] | None
) -> list[tuple[SymbolicEnv, list[str]]]:
    """Each selected scene with the ids of its selected tasks."""
    out: list[tuple[SymbolicEnv, list[str]]] = []
    wanted = set(tasks) if tasks else None
    for name in scenes:
        env = make(name)
        if not isinstance(env, SymbolicEnv):
            raise SystemExit(f"environment {name!r} is not a SymbolicEnv")
        ids = [t.id for t in env.tasks() if wanted is None or t.id in wanted]
        if ids:
            out.append((env, ids))
    if wanted is not None:
        known = {tid for _, ids in out for tid in ids}
        if missing := sorted(wanted - known):
            raise SystemExit(f"unknown task id(s) for scenes {', '.join(scenes)}: {missing}")
    if not out:
        raise SystemExit("no tasks selected")
    return out


def run(
    seeds: int,
    scenes: Sequence[str],
    tasks: Sequence[str] | None,
    levels: Sequence[Level],
    timeout_s: float,
    progress_console: Console,
) -> dict[str, Any]:
    started = time.perf_counter()
    load_before = os.getloadavg()[0]
    envs = _envs(scenes, tasks)
    kinds = {
        key: KindStats(key, label, FastDownward(search, timeout_s=timeout_s))
        for key, label, search in KINDS
    }
    resets: list[float] = []
    compiles: list[float] = []
    partial_equals_full = 0
    warmed = False

    total = seeds * sum(len(ids) for _, ids in envs) * len(levels)
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
    )
    with Progress(*columns, console=progress_console, transient=False) as progress:
        bar = progress.add_task("episodes", total=total)
        for seed in range(seeds):
            for env, ids in envs:
                for tid in ids:
                    for level in levels:
                        progress.update(bar, description=f"{env.name} {tid} {level.value} s{seed}")
                        t0 = time.perf_counter()
                        obs, _, _ = env.reset(seed, {"task": tid, "level": level})
                        resets.append(time.perf_counter() - t0)
                        goal = env.current_task.goal
                        t0 = time.perf_counter()
                        full = planning_task(env.domain, env.objects, env.full_knowledge(), goal)
                        compiles.append(time.perf_counter() - t0)
                        t0 = time.perf_counter()
                        belief = Belief().update(obs)
                        partial = planning_task(env.domain, env.objects, belief, goal)
                        compiles.append(time.perf_counter() - t0)
                        partial_equals_full += partial == full
                        if not warmed:  # page cache, .pyc files: not measured
                            for k in kinds.values():
                                k.planner.solve(*full)
                                k.planner.clear_cache()
                            warmed = True
                        kinds["full_satisficing"].measure(*full)
                        kinds["full_optimal"].measure(*full)
                        kinds["partial_satisficing"].measure(*partial)
                        progress.advance(bar)
    wall = time.perf_counter() - started

    per_kind = {key: k.to_json() for key, k in kinds.items()}
    return {
        "config": {
            "seeds": seeds,
            "scenes": [env.name for env, _ in envs],
            "tasks": {env.name: ids for env, ids in envs},
            "levels": [lv.value for lv in levels],
            "timeout_s": timeout_s,
            "uncached_policy": UNCACHED_POLICY,
            "python": sys.version.split()[0],
            "cpus": os.cpu_count(),
            "loadavg_1m_before": load_before,
            "loadavg_1m_after": os.getloadavg()[0],
        },
        "planner": per_kind,
        "partial_equals_full_knowledge": partial_equals_full,
        "reset": {
            "us": summary(resets, 1e6),
        },
        "pddl_compile": {"us": summary(compiles, 1e6)},
        "totals": {
            "episodes": total,
            "problems": sum(k.occurrences for k in kinds.values()),
            "distinct_problems": sum(len(k.seen) for k in kinds.values()),
            "planner_runs": sum(len(k.uncached) for k in kinds.values()),
            "solve_calls": sum(k.solve_calls for k in kinds.values()),
            "planner_seconds": sum(sum(k.uncached) for k in kinds.values()),
            "wall_s": wall,
        },
    }


# ---------------------------------------------------------------------------------------------
# Output
# ---------------------------------------------------------------------------------------------


def _ms(x: float) -> str:
    if math.isnan(x):
        return "-"
    return f"{x:.1f}" if x >= 10 else f"{x:.3f}"


def render(report: dict[str, Any], console: Console) -> None:
    cfg, tot = report["config"], report["totals"]
    console.print(
        f"[bold]nesyro foundation benchmark[/bold]: scenes {', '.join(cfg['scenes'])}; "
        f"{tot['episodes']} episodes = tasks x {len(cfg['levels'])} levels x {cfg['seeds']} seeds; "
        f"{cfg['cpus']} CPUs, 1-min load {cfg['loadavg_1m_before']:.2f} before, "
        f"{cfg['loadavg_1m_after']:.2f} after"
    )
    console.print(
        "uncached = first occurrence of each distinct problem text (fresh planner per kind, one\n"
        "  warm-up solve then clear_cache); cached = an identical second solve() right after;\n"
        "  repeats (same text again, e.g. full knowledge across levels) are cache hits, not timed."
    )

    lat = Table(title="Planner latency, solve() wall time (ms)", title_justify="left")
    for col in ("problem kind", "cache", "n", "p50", "p95", "max"):
        lat.add_column(col, justify="left" if col in ("problem kind", "cache") else "right")
    for key, _, _ in KINDS:
        k = report["planner"][key]
        for cache in ("uncached", "cached"):
            s = k[f"{cache}_ms"]
            lat.add_row(
                k["label"] if cache == "uncached" else "",
                cache,
                str(s["n"]),
                _ms(s["p50"]),
                _ms(s["p95"]),
                _ms(s["max"]),
                end_section=cache == "cached",
            )
    console.print(lat)

    out = Table(
        title="Outcomes (distinct problems) and translate/search split (ms; uncached, plans only)",
        title_justify="left",
    )
    cols = (
        "problem kind",
        "occur.",
        "distinct",
        "repeats",
        "solvable",
        "unsolvable",
        "by transl.",
        "t/o, err",
        "transl. p50",
        "search p50",
    )
    for col in cols:
        first = col == "problem kind"
        out.add_column(col, justify="left" if first else "right", no_wrap=first)
    for key, _, _ in KINDS:
        k = report["planner"][key]
        share = k["solvable_share"]
        out.add_row(
            k["label"],
            str(k["occurrences"]),
            str(k["distinct"]),
            str(k["repeats"]),
            f"{k['solvable']} ({share:.0%})" if not math.isnan(share) else "0",
            f"{k['unsolvable']} ({k['unsolvable_share']:.0%})" if not math.isnan(share) else "0",
            str(k["unsolvable_by_translator"]),
            f"{k['timeouts']}, {k['errors']}",
            _ms(k["translate_ms_p50"]),
            _ms(k["search_ms_p50"]),
        )
    console.print(out)

    misc = Table(title="Episode reset and PDDL generation (us)", title_justify="left")
    for col in ("what", "n", "mean", "p50", "p95", "max"):
        misc.add_column(col, justify="left" if col == "what" else "right")
    for label, s in (
        ("env.reset()", report["reset"]["us"]),
        ("planning_task() text", report["pddl_compile"]["us"]),
    ):
        misc.add_row(
            label,
            str(s["n"]),
            f"{s['mean']:.0f}",
            f"{s['p50']:.0f}",
            f"{s['p95']:.0f}",
            f"{s['max']:.0f}",
        )
    console.print(misc)

    not_cached = sum(k["not_cached_second_solves"] for k in report["planner"].values())
    console.print(
        f"partial-belief problems identical to the full-knowledge one: "
        f"{report['partial_equals_full_knowledge']} of {tot['episodes']}"
        + (f"; [red]second solves that missed the cache: {not_cached}[/red]" if not_cached else "")
    )
    console.print(
        f"[bold]total[/bold]: {tot['problems']} problems ({tot['distinct_problems']} distinct), "
        f"{tot['planner_runs']} planner runs ({tot['planner_seconds']:.1f} s), "
        f"{tot['solve_calls']} solve() calls, wall time {tot['wall_s']:.1f} s"
    )


# ---------------------------------------------------------------------------------------------
# Entry point
# ---------------------------------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--seeds", type=int, default=DEFAULT_SEEDS, help="seeds 0..N-1 (default 10)")
    p.add_argument("--json", type=Path, default=None, help="also write the figures here")
    p.add_argument("--scenes", nargs="+", default=list(DEFAULT_SCENES), metavar="SCENE")
    p.add_argument("--tasks", nargs="+", default=None, metavar="ID", help="task ids (default all)")
    p.add_argument(
        "--levels",
        nargs="+",
        type=Level.parse,
        default=list(Level),
        metavar="LEVEL",
        help="observability levels (default all)",
    )
    p.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S, help="planner limit, s")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.seeds < 1:
        raise SystemExit("--seeds must be at least 1")
    out = Console()
    if not out.is_terminal:
        out = Console(width=140)
    err = Console(stderr=True)
    report = run(args.seeds, args.scenes, args.tasks, args.levels, args.timeout, err)
    render(report, out)
    if args.json is not None:
        # NaN (no samples of a kind) becomes null, so the file stays strict JSON.
        text = json.dumps(_nan_to_none(report), indent=2)
        args.json.write_text(text + "\n")
        err.print(f"figures written to {args.json}")
    return 0


def _nan_to_none(value: Any) -> Any:
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, dict):
        return {k: _nan_to_none(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_nan_to_none(v) for v in value]
    return value


if __name__ == "__main__":
    sys.exit(main())

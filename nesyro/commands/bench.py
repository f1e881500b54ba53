"""``nesyro bench`` and ``nesyro report``: typer command functions, registered by the CLI.

Bad input (an unknown method, environment, level or task, an unreadable database) is one line
on stderr and exit code 2, as everywhere in the CLI; results go to stdout.
"""

from __future__ import annotations

from typing import Annotated

import typer

from nesyro.bench.runner import EXECUTORS, SweepError
from nesyro.commands.common import (
    LC,
    Alpha,
    Config,
    CSCModel,
    CSCRule,
    Env,
    Faults,
    NoCSC,
    Noise,
    err,
    fail,
    method_ids,
    settings_of,
)
from nesyro.commands.common import out as stdout  # report_cmd has an option named out

__all__ = ["bench_cmd", "report_cmd"]


Methods = Annotated[
    str, typer.Option(help=f"comma-separated method ids ({method_ids()}), or 'all'")
]
Levels = Annotated[
    str, typer.Option(help="comma-separated: high, low, stochastic, complete; or 'all'")
]
Trials = Annotated[int, typer.Option(help="seeds per cell: 0 .. trials-1")]
Seeds = Annotated[
    str | None,
    typer.Option(
        help="the seeds to run instead, e.g. 1000-1039 or 0-4,7 (overrides --trials); the "
        "README's tables use 0..9, calibration used seeds from 1000 on"
    ),
]
Db = Annotated[str, typer.Option(help="SQLite results file (resumed if it exists)")]
Executor = Annotated[str, typer.Option(help="pool (local processes), ray or serial")]
Address = Annotated[str | None, typer.Option(help="Ray cluster address to join (ray executor)")]
Workers = Annotated[int | None, typer.Option(help="worker processes (default: one per core)")]
Tasks = Annotated[
    str | None, typer.Option(help="comma-separated task ids (default: all of the env's)")
]
RetryErrors = Annotated[
    bool, typer.Option("--retry-errors", help="run stored error episodes again")
]


def bench_cmd(
    env: Env = "tabletop",
    methods: Methods = "all",
    levels: Levels = "all",
    trials: Trials = 10,
    seeds: Seeds = None,
    db: Db = "results.sqlite",
    executor: Executor = "pool",
    address: Address = None,
    workers: Workers = None,
    no_csc: NoCSC = False,
    csc_model: CSCModel = None,
    faults: Faults = None,
    tasks: Tasks = None,
    noise: Noise = 0.0,
    lc: LC = None,
    csc_rule: CSCRule = None,
    alpha: Alpha = None,
    config: Config = None,
    retry_errors: RetryErrors = False,
) -> None:
    """Run a resumable sweep: every method on the same seeded episodes, stored in SQLite."""
    from nesyro.bench.runner import run_sweep
    from nesyro.bench.store import StoreError
    from nesyro.bench.suite import grid, parse_methods, parse_seeds

    if executor not in EXECUTORS:
        fail(f"unknown executor {executor!r}; choose one of: {', '.join(EXECUTORS)}")
    if workers is not None and workers < 1:
        fail(f"--workers must be at least 1, got {workers}")
    if not 0.0 <= noise < 1.0:
        fail(f"--noise must be in [0, 1), got {noise}")
    settings = settings_of(config, no_csc, csc=csc_model, faults=faults, lc=lc,
                           csc_rule=csc_rule, alpha=alpha)
    try:
        chosen = parse_seeds(seeds) if seeds is not None else None
        keys = grid(env, parse_methods(methods), levels, trials, tasks, noise, chosen)
        summary = run_sweep(keys, db, settings=settings, executor=executor, workers=workers,
                            address=address, retry_errors=retry_errors)
    except (StoreError, SweepError, ValueError) as e:
        fail(str(e))
    stdout.print(
        f"{summary.ran} episodes run, {summary.skipped} already in {db}, "
        f"{summary.errors} errors; {summary.seconds:.1f} s "
        f"({summary.episodes_per_second:.2f} episodes/s, {summary.executor}, "
        f"{summary.workers} workers)"
    )
    if summary.errors:
        err.print(
            f"{summary.errors} episodes ended in an error (stored with status 'error'; "
            "see `nesyro report` or rerun with --retry-errors)"
        )


def report_cmd(
    dbs: Annotated[list[str], typer.Argument(help="results databases (one or more)")],
    out: Annotated[str, typer.Option(help="directory for report.md, tables.tex and plots")] = (
        "report"
    ),
    by: Annotated[
        str, typer.Option(help="columns splitting each method's rows (e.g. writer,csc_model,db)")
    ] = "method",
) -> None:
    """Paper-style tables (Markdown and LaTeX) and plots, ours beside the paper's numbers."""
    from nesyro.bench.report import report
    from nesyro.bench.store import StoreError

    try:
        result = report(dbs, out, by)
    except (StoreError, ValueError) as e:
        fail(str(e))
    stdout.print(f"{result.episodes} episodes → {result.markdown}, {result.latex}")
    for p in result.plots:
        stdout.print(f"  {p}")

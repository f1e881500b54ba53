"""``nesyro bench`` and ``nesyro report``: typer command functions, registered by the CLI.

Bad input (an unknown method, environment, level or task, an unreadable database) is one line
on stderr and exit code 2, as everywhere in the CLI; results go to stdout.
"""

from __future__ import annotations

from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape

from nesyro.bench.runner import EXECUTORS, SweepError
from nesyro.offline.profiles import FAULTS_HELP

stdout = Console()
err = Console(stderr=True, soft_wrap=True)


def _fail(message: str) -> None:
    err.print(f"[bold red]error:[/] {escape(message)}", highlight=False)  # text, not markup
    raise typer.Exit(2)


def _method_ids() -> str:
    from nesyro.agent.methods import METHODS

    return ", ".join(METHODS.ids())


def bench_cmd(
    env: Annotated[str, typer.Option(help="environment name (see `nesyro envs`)")] = "tabletop",
    methods: Annotated[
        str,
        typer.Option(help=f"comma-separated method ids ({_method_ids()}), or 'all'"),
    ] = "all",
    levels: Annotated[
        str, typer.Option(help="comma-separated: high, low, stochastic, complete; or 'all'")
    ] = "all",
    trials: Annotated[int, typer.Option(help="seeds per cell: 0 .. trials-1")] = 10,
    seeds: Annotated[
        str | None,
        typer.Option(
            help="the seeds to run instead, e.g. 1000-1039 or 0-4,7 (overrides --trials); the "
            "README's tables use 0..9, calibration used seeds from 1000 on"
        ),
    ] = None,
    db: Annotated[str, typer.Option(help="SQLite results file (resumed if it exists)")] = (
        "results.sqlite"
    ),
    executor: Annotated[str, typer.Option(help="pool (local processes), ray or serial")] = "pool",
    address: Annotated[
        str | None, typer.Option(help="Ray cluster address to join (ray executor)")
    ] = None,
    workers: Annotated[
        int | None, typer.Option(help="worker processes (default: one per core)")
    ] = None,
    no_csc: Annotated[bool, typer.Option("--no-csc", help="skip the CSC language model")] = False,
    csc_model: Annotated[
        str,
        typer.Option(
            "--csc",
            help="CSC scorer: embedded, llamacpp:PATH.gguf, hf:NAME, ... "
            "(sweep several into one database and report --by csc_model)",
        ),
    ] = "embedded",
    faults: Annotated[
        str,
        typer.Option(help=FAULTS_HELP),
    ] = "llm",
    tasks: Annotated[
        str | None, typer.Option(help="comma-separated task ids (default: all of the env's)")
    ] = None,
    noise: Annotated[float, typer.Option(help="actuation noise probability")] = 0.0,
    lc: Annotated[
        str,
        typer.Option(
            "--lc",
            help="LC mode of the NeSyRo variants: paper, strict or probabilistic "
            "(one database per mode)",
        ),
    ] = "strict",
    csc_rule: Annotated[
        str,
        typer.Option(
            "--csc-rule",
            help="how CSC decides: risk (per-episode risk control, no veto on calls that "
            "cannot harm) or paper (the paper's per-call ε); one database per rule",
        ),
    ] = "risk",
    alpha: Annotated[
        float | None,
        typer.Option(help="the risk rule's α (default: the environment's calibrated one)"),
    ] = None,
    retry_errors: Annotated[
        bool, typer.Option("--retry-errors", help="run stored error episodes again")
    ] = False,
) -> None:
    """Run a resumable sweep: every method on the same seeded episodes, stored in SQLite."""
    from nesyro.bench.runner import run_sweep
    from nesyro.bench.store import StoreError
    from nesyro.bench.suite import grid, parse_methods, parse_seeds

    if executor not in EXECUTORS:
        _fail(f"unknown executor {executor!r}; choose one of: {', '.join(EXECUTORS)}")
    if workers is not None and workers < 1:
        _fail(f"--workers must be at least 1, got {workers}")
    try:
        from nesyro.offline.profiles import parse_faults

        parse_faults(faults)
    except ValueError as e:
        _fail(str(e))
    if not 0.0 <= noise < 1.0:
        _fail(f"--noise must be in [0, 1), got {noise}")
    try:
        chosen = parse_seeds(seeds) if seeds is not None else None
        keys = grid(env, parse_methods(methods), levels, trials, tasks, noise, chosen)
    except ValueError as e:
        _fail(str(e))
        return
    try:
        summary = run_sweep(
            keys,
            db,
            executor=executor,
            workers=workers,
            address=address,
            no_csc=no_csc,
            fault_rate=faults,
            retry_errors=retry_errors,
            csc=csc_model,
            lc=lc,
            csc_rule=csc_rule,
            alpha=alpha,
        )
    except (StoreError, SweepError, ValueError) as e:
        _fail(str(e))
        return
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
        _fail(str(e))
        return
    stdout.print(f"{result.episodes} episodes → {result.markdown}, {result.latex}")
    for p in result.plots:
        stdout.print(f"  {p}")

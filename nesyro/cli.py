"""The ``nesyro`` command line: a thin shell that names the commands.

Each command lives in :mod:`nesyro.commands` and reads its flags into the one
:class:`~nesyro.config.Settings` that :class:`~nesyro.agent.build.Wiring` builds from. Results
go to stdout (rich tables, or JSON with ``--json``); errors go to stderr as one line with exit
code 2, never as a traceback.
"""

from __future__ import annotations

import sys

import typer

from nesyro.commands.bench import bench_cmd, report_cmd
from nesyro.commands.calibrate import calibrate_cmd
from nesyro.commands.common import err
from nesyro.commands.episode import episode_cmd
from nesyro.commands.info import envs_cmd, export_pddl_cmd, methods_cmd
from nesyro.commands.run import run_cmd
from nesyro.commands.view import view_cmd

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Reliable code-as-policies: verified, validated robot policy code (NeSyRo).",
)
for name, command in (
    ("envs", envs_cmd),
    ("methods", methods_cmd),
    ("episode", episode_cmd),
    ("run", run_cmd),
    ("view", view_cmd),
    ("calibrate", calibrate_cmd),
    ("export-pddl", export_pddl_cmd),
    ("bench", bench_cmd),
    ("report", report_cmd),
):
    app.command(name)(command)


def main() -> None:
    try:
        app()
    except KeyboardInterrupt:
        err.print("interrupted")
        sys.exit(130)


if __name__ == "__main__":
    main()

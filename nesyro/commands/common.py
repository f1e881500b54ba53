"""What every command shares: the two consoles, the one-line failure, and the options that
mean the same in ``run``, ``bench`` and ``calibrate`` — declared once, so a flag's name, type
and help cannot drift between commands.

Results go to stdout (rich tables, or JSON with ``--json``); errors go to stderr as one line
with exit code 2, never as a traceback.
"""

from __future__ import annotations

from typing import Annotated, Any, NoReturn

import typer
from rich.console import Console
from rich.markup import escape

from nesyro.offline.profiles import FAULTS_HELP

out = Console()
err = Console(stderr=True, soft_wrap=True)


def fail(message: str) -> NoReturn:
    """Print ``message`` as one error line (as text: it may quote a model's words) and exit 2."""
    err.print(f"[bold red]error:[/] {escape(message)}", highlight=False)
    raise typer.Exit(2)


def first_line(e: BaseException) -> str:
    return str(e).splitlines()[0] if str(e) else type(e).__name__


def method_ids() -> str:
    from nesyro.agent.methods import METHODS

    return ", ".join(METHODS.ids())


def settings_of(config: str | None, no_csc: bool = False, **flags: Any) -> Any:
    """The run's one :class:`~nesyro.config.Settings`: the TOML file, then the flags given
    (``--no-csc`` is ``--csc none``); a bad value is one line and exit 2."""
    from nesyro.config import ConfigError, resolve

    if no_csc:
        flags["csc"] = "none"
    try:
        return resolve(config, **flags)
    except ConfigError as e:
        fail(str(e))


Env = Annotated[str, typer.Option(help="environment name (see `nesyro envs`)")]
LevelOpt = Annotated[str, typer.Option(help="high, low, stochastic or complete")]
Seed = Annotated[int, typer.Option(help="episode seed")]
AsJson = Annotated[bool, typer.Option("--json", help="machine-readable output")]
Faults = Annotated[str | None, typer.Option(help=FAULTS_HELP + " (default: llm)")]
Noise = Annotated[float, typer.Option(help="actuation noise probability")]
Epsilon = Annotated[
    float | None, typer.Option(help="NeSyConf threshold ε (default: the environment's)")
]
LC = Annotated[
    str | None, typer.Option("--lc", help="LC mode: paper, strict (default) or probabilistic")
]
CSCRule = Annotated[
    str | None,
    typer.Option(
        "--csc-rule",
        help="how CSC decides: risk (default; per-episode risk control, no veto on calls "
        "that cannot harm) or paper (the paper's per-call ε)",
    ),
]
Alpha = Annotated[
    float | None,
    typer.Option(help="the risk rule's α (default: the environment's calibrated one)"),
]
NoCSC = Annotated[bool, typer.Option("--no-csc", help="skip the CSC language model")]
CSCModel = Annotated[
    str | None,
    typer.Option(
        "--csc",
        help="CSC scorer: embedded (default), llamacpp:PATH.gguf, hf:NAME, openai-compatible, "
        "none",
    ),
]
Config = Annotated[str | None, typer.Option(help="TOML settings; flags override it")]

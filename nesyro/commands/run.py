"""``nesyro run``: one method on one episode, the policy tree printed as it grows.

The command reads its flags into the one :class:`~nesyro.config.Settings` and leaves the
wiring to :class:`~nesyro.agent.build.Wiring`, as the benchmark's workers do.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.markup import escape
from rich.table import Table

from nesyro.commands.common import (
    LC,
    Alpha,
    Config,
    CSCModel,
    CSCRule,
    Env,
    Epsilon,
    Faults,
    LevelOpt,
    NoCSC,
    Noise,
    Seed,
    err,
    fail,
    first_line,
    method_ids,
    out,
    settings_of,
)

__all__ = ["run_cmd"]

Task = Annotated[
    str | None,
    typer.Option(
        help="task id or instruction; judged on its goal (default: longhorizon-die, or the "
        "environment's first task where it has none; none if --instruction is given alone)"
    ),
]
Instruction = Annotated[
    str | None,
    typer.Option(
        help="what the writer is told, in any phrasing; with --task the episode is judged "
        "on that task's goal, without one it is not judged"
    ),
]
Video = Annotated[
    str | None,
    typer.Option(
        help="record the run as a video here (physics envs only; MP4 needs imageio-ffmpeg, "
        "else an animated GIF is written next to it)"
    ),
]
Frames = Annotated[
    str | None,
    typer.Option(
        help="write the run's frames and one still per executed skill (stills/) as PNGs into "
        "this folder (physics envs only)"
    ),
]
Writer = Annotated[
    str | None,
    typer.Option(help="code writer: offline (default), openai:MODEL, openai-compatible"),
]
BaseUrl = Annotated[str | None, typer.Option(help="OpenAI-compatible endpoint .../v1")]
Model = Annotated[str | None, typer.Option(help="model name the endpoint serves")]
Record = Annotated[str | None, typer.Option(help="record every LLM call to this SQLite")]
Replay = Annotated[str | None, typer.Option(help="answer LLM calls from this SQLite")]
MaxTokens = Annotated[int | None, typer.Option(help="LLM token cap")]
MaxCalls = Annotated[int | None, typer.Option(help="LLM call cap per episode")]
MaxSeconds = Annotated[
    float | None, typer.Option(help="seconds an episode may wait on LLMs, retries included")
]
TracePath = Annotated[str | None, typer.Option(help="write the whole trace as JSON here")]
Quiet = Annotated[bool, typer.Option("--quiet", help="print only the summary")]
ShowEpisode = Annotated[
    bool,
    typer.Option("--episode/--no-episode", help="show the hidden truth and the optimal plan first"),
]
ViewPage = Annotated[
    bool,
    typer.Option(
        "--view",
        help="write the run as an HTML page (next to --trace, else nesyro-run-TASK-LEVEL-SEED"
        ".html) and open it when a display exists",
    ),
]


def run_cmd(
    env: Env = "tabletop",
    task: Task = None,
    instruction: Instruction = None,
    level: LevelOpt = "high",
    seed: Seed = 0,
    method: Annotated[str, typer.Option(help=f"method: {method_ids()}")] = "nesyro",
    epsilon: Epsilon = None,
    faults: Faults = None,
    noise: Noise = 0.0,
    lc: LC = None,
    csc_rule: CSCRule = None,
    alpha: Alpha = None,
    no_csc: NoCSC = False,
    trace: TracePath = None,
    quiet: Quiet = False,
    video: Video = None,
    frames: Frames = None,
    llm: Writer = None,
    base_url: BaseUrl = None,
    model: Model = None,
    csc_model: CSCModel = None,
    record: Record = None,
    replay: Replay = None,
    max_tokens_per_episode: MaxTokens = None,
    max_llm_calls: MaxCalls = None,
    max_llm_seconds: MaxSeconds = None,
    config: Config = None,
    show_episode: ShowEpisode = True,
    view_page: ViewPage = False,
) -> None:
    """Run a method on one episode and print the policy tree as it grows."""
    from nesyro.agent.trace import EpisodeStatus

    settings = settings_of(
        config, no_csc, llm=llm, base_url=base_url, model=model, csc=csc_model, record=record,
        replay=replay, max_tokens_per_episode=max_tokens_per_episode,
        max_llm_calls=max_llm_calls, max_llm_seconds=max_llm_seconds, epsilon=epsilon,
        faults=faults, lc=lc, csc_rule=csc_rule, alpha=alpha,
    )
    environment, task = _episode(env, task, instruction, level, seed, video, frames)
    wiring, agent = _agent(settings, method, env, seed, quiet)
    if show_episode and not quiet and task is not None:
        _print_episode(env, task, level, seed, wiring)
    try:
        # an error (an endpoint failure, a cassette miss) ends the episode with status error
        result = agent.run(environment, task, level, seed, noise, instruction=instruction)
        _print_usage(result, wiring)
    finally:
        wiring.close()
        _finish_recording(environment, video)
    if trace:
        Path(trace).write_text(result.dumps(), encoding="utf-8")
        err.print(f"trace written to {trace}")
    if view_page:
        _write_run_view(result, trace, task or "instruction", level, seed)
    if result.status == EpisodeStatus.ERROR:
        raise typer.Exit(1)  # the error itself went to stderr with the summary


def _episode(
    env: str, task: str | None, instruction: str | None, level: str, seed: int,
    video: str | None, frames: str | None,
) -> tuple[Any, str | None]:
    """The environment (recorded if asked) and the task, both checked by a first reset."""
    from nesyro.envs.base import Level, RecordEpisodes
    from nesyro.envs.registry import make

    if instruction is not None and not instruction.strip():
        fail("--instruction is empty")
    try:
        environment = make(env)
        if task is None and instruction is None:
            # the tabletop's long-horizon die task, or the environment's first task elsewhere
            ids = [t.id for t in environment.tasks()]
            task = "longhorizon-die" if "longhorizon-die" in ids else ids[0]
        Level.parse(level)
        environment.reset(seed, {"level": level, **({"task": task} if task else {})})
        if video or frames:
            environment = RecordEpisodes(environment, video=video, frames_dir=frames)
    except (ValueError, RuntimeError) as e:
        fail(first_line(e))
    return environment, task


def _agent(settings: Any, method: str, env: str, seed: int, quiet: bool) -> tuple[Any, Any]:
    """The wiring (its models loaded now, so a missing one fails before the episode) and the
    method's agent with the live printer."""
    from nesyro.agent.build import Wiring
    from nesyro.agent.live import LivePrinter
    from nesyro.agent.methods import METHODS
    from nesyro.llm.scoring import ScorerUnavailable
    from nesyro.policy.writer import WriterError
    from nesyro.symbolic.planner import PlannerUnavailable

    if method not in METHODS:
        fail(f"unknown method {method!r}; methods are: {', '.join(METHODS.ids())}")
    printer = LivePrinter(out, errors=err)
    wiring = Wiring(settings)
    try:
        with err.status("loading the language models …"):
            wiring.backends(need_csc=wiring.uses_csc(method))
        agent = wiring.agent(
            method, env, seed,
            on_event=(lambda k, d: printer(k, d) if k == "done" else None) if quiet else printer,
        )
    except (ValueError, PlannerUnavailable, ScorerUnavailable, RuntimeError, WriterError) as e:
        wiring.close()
        fail(first_line(e))
    return wiring, agent


def _print_episode(env: str, task: str, level: str, seed: int, wiring: Any) -> None:
    from nesyro.commands.episode import episode_data, print_episode
    from nesyro.symbolic.planner import PlannerUnavailable

    try:
        print_episode(episode_data(env, task, level, seed, 30.0), brief=True)
    except (ValueError, PlannerUnavailable) as e:
        wiring.close()
        fail(first_line(e))


def _print_usage(result: Any, wiring: Any) -> None:
    from nesyro.llm.pricing import usage_by_role

    settings = wiring.settings
    result.costs.roles = usage_by_role(
        wiring.backends(need_csc=False).usage, settings.llm.model or settings.llm.writer
    )
    if not result.costs.roles:
        return
    table = Table(title="LLM use by role", title_justify="left")
    for col in ("role", "calls", "prompt tokens", "completion tokens", "seconds", "cost (USD)"):
        table.add_column(col, justify="right")
    for role, u in sorted(result.costs.roles.items()):
        cost = "-" if u["cost_usd"] is None else f"{u['cost_usd']:.5f}"
        table.add_row(role, str(u["calls"]), str(u["prompt_tokens"]),
                      str(u["completion_tokens"]), f"{u['seconds']:.2f}", cost)
    out.print(table)


def _finish_recording(environment: Any, video: str | None) -> None:
    from nesyro.envs.base import RecordEpisodes

    if not isinstance(environment, RecordEpisodes):
        return
    rec = environment.close()
    if rec.frames_dir is not None:
        err.print(f"{rec.frames} frames written to {rec.frames_dir}")
    if video and rec.video is None:
        err.print("no video written: nothing was recorded")
    elif video:
        kind = "MP4" if rec.video_format == "mp4" else "animated GIF"
        if rec.video_format != "mp4" and not video.endswith(".gif"):
            kind += ", not MP4: imageio-ffmpeg is not installed"
        err.print(f"video written to {rec.video} ({kind}; {rec.frames} frames)")
    if rec.stills:
        err.print(f"{len(rec.stills)} stills (one per skill) in {rec.stills[0].parent}")


def _write_run_view(result: Any, trace: str | None, task: str, level: str, seed: int) -> None:
    from nesyro.view.page import ViewError, trace_page
    from nesyro.view.serve import open_in_browser

    slug = "".join(c if c.isalnum() or c in "-_" else "-" for c in task)[:40]
    page = (
        Path(trace).with_suffix(".html")
        if trace
        else Path(f"nesyro-run-{slug}-{level}-{seed}.html")
    )
    try:
        page.write_text(trace_page(result.to_json()), encoding="utf-8")
    except (ViewError, OSError) as e:
        err.print(f"[bold red]error:[/] no page written: {escape(str(e))}", highlight=False)
        return
    opened = open_in_browser(page)
    err.print(f"page written to {page}" + (" (opened in the browser)" if opened else ""))

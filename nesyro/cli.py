"""The ``nesyro`` command line.

Results go to stdout (rich tables, or JSON with ``--json``); errors go to stderr as one line
with exit code 2, never as a traceback.
"""

from __future__ import annotations

import json
import sys
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from nesyro.envs.base import TASK_TYPES, Level
from nesyro.envs.checker import world_domain
from nesyro.envs.registry import families, make, names, spec
from nesyro.offline.profiles import FAULTS_HELP
from nesyro.symbolic.belief import Belief
from nesyro.symbolic.pddl import plan_goal
from nesyro.symbolic.planner import FastDownward, PlannerUnavailable
from nesyro.symbolic.render import view

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Reliable code-as-policies: verified, validated robot policy code (NeSyRo).",
)
out = Console()
err = Console(stderr=True, soft_wrap=True)


class UsageError(Exception):
    """A user-facing problem: printed as one line, exit code 2."""


def _fail(message: str) -> None:
    # the message may quote an endpoint's or a model's text: printed as text, never as markup
    err.print(f"[bold red]error:[/] {escape(message)}", highlight=False)
    raise typer.Exit(2)


@app.command("envs")
def envs_cmd(
    as_json: Annotated[bool, typer.Option("--json", help="machine-readable output")] = False,
) -> None:
    """List environments, their tasks by task type, and the observability levels."""
    data = []
    for name in names():
        try:
            env = make(name)
        except ValueError as e:
            data.append({"env": name, "description": f"unavailable: {e}", "tasks": []})
            continue
        data.append(
            {
                "env": name,
                "domain": spec(name).domain.name,
                "description": getattr(getattr(env, "scene", None), "description", "")
                or spec(name).doc,
                "tasks": [
                    {
                        "id": t.id,
                        "type": t.type,
                        "instruction": t.instruction,
                        "probe_target": t.probe_target,
                    }
                    for t in env.tasks()
                ],
            }
        )
    levels = [lv.value for lv in Level]
    named_by = families()
    if as_json:
        print(json.dumps({"environments": data, "families": named_by, "levels": levels},
                         indent=2))
        return
    for env_data in data:
        if "domain" not in env_data:  # unavailable: its install hint, and no empty table
            out.print(f"{escape(env_data['env'])} — {escape(env_data['description'])}")
            continue
        title = f"{env_data['env']} ({env_data['domain']}) — {env_data['description']}"
        table = Table(title=escape(title), title_justify="left")
        for col in ("task type", "id", "instruction", "probe target"):
            table.add_column(col)
        order = {t: i for i, t in enumerate(TASK_TYPES)}
        for t in sorted(env_data["tasks"], key=lambda t: order.get(t["type"], 99)):
            keys = ("type", "id", "instruction", "probe_target")
            table.add_row(*(escape(str(t[k] or "")) for k in keys))
        out.print(table)
    for doc in named_by.values():
        out.print(f"also: {escape(doc)}", highlight=False)
    out.print(f"observability levels: {', '.join(levels)}")


def episode_data(env_name: str, task: str, level: str, seed: int, timeout: float) -> dict[str, Any]:
    env = make(env_name)
    obs, instruction, info = env.reset(seed, {"task": task, "level": Level.parse(level)})
    belief = Belief().update(obs)
    planner = FastDownward.optimal(timeout_s=timeout)
    results: list[Any] = []  # one planner result per stage of the goal

    def solve(domain_text: str, problem_text: str) -> Any:
        results.append(r := planner.solve(domain_text, problem_text))
        return r.plan if r.ok else None

    calls = plan_goal(
        solve, world_domain(env), env.objects, env.full_knowledge(), env.current_task.goal
    )
    plan = None if calls is None else [str(c) for c in calls]
    result = results[-1]
    return {
        "env": env_name,
        "task": info["task"],
        "task_type": info["task_type"],
        "level": info["level"],
        "seed": seed,
        "instruction": instruction,
        "goal": [str(g) for g in env.current_task.goal],
        "objects": info["objects"],
        "positions": info["positions"],
        "observation": view(env.domain, env.objects, belief).to_json(),
        "essential": info["essential"],
        "hidden": info["hidden"],
        "hidden_truth": info["hidden_truth"],
        "optimal_plan": plan,
        "planner": {"result": result.describe(),
                    "seconds": round(sum(r.seconds for r in results), 4)},
    }


@app.command("methods")
def methods_cmd(
    as_json: Annotated[bool, typer.Option("--json", help="machine-readable output")] = False,
) -> None:
    """List the methods of the registry: id, the paper's name, what each one needs."""
    from nesyro.agent.methods import METHODS

    data = [
        {
            "id": m.id,
            "paper_name": m.paper_name,
            "summary": m.summary,
            "uses_csc": m.uses_csc,
            "uses_llm": m.uses_llm,
            "upper_bound": m.upper_bound,
            "executes": m.executes,
        }
        for m in METHODS
    ]
    if as_json:
        print(json.dumps({"methods": data}, indent=2))
        return
    table = Table(title="methods (run --method, bench --methods)", title_justify="left")
    for col in ("id", "paper", "CSC", "executes", "what it does"):
        table.add_column(col)
    for m in data:
        table.add_row(
            m["id"], m["paper_name"], "yes" if m["uses_csc"] else "-", m["executes"], m["summary"]
        )
    out.print(table)
    out.print(
        "executes: validated = only the calls its checks passed, in order (any other call is "
        "stopped before it runs); parsed = the calls read from the code, unchecked; "
        "as-written = the code itself, unchecked",
        highlight=False,
    )


@app.command("episode")
def episode_cmd(
    env: Annotated[str, typer.Option(help="environment name (see `nesyro envs`)")] = "tabletop",
    task: Annotated[str, typer.Option(help="task id or instruction")] = "Open a drawer",
    level: Annotated[str, typer.Option(help="high, low, stochastic or complete")] = "high",
    seed: Annotated[int, typer.Option(help="episode seed")] = 0,
    timeout: Annotated[float, typer.Option(help="planner timeout in seconds")] = 30.0,
    as_json: Annotated[bool, typer.Option("--json", help="machine-readable output")] = False,
) -> None:
    """Show one benchmark episode: instruction, observation, hidden truth, optimal plan."""
    try:
        data = episode_data(env, task, level, seed, timeout)
    except (ValueError, PlannerUnavailable) as e:
        _fail(str(e))
        return
    if data["optimal_plan"] is None:
        _fail(
            f"no plan under full knowledge: {data['planner']['result']} "
            "(raise --timeout if the planner ran out of time)"
        )
    if as_json:
        print(json.dumps(data, indent=2))
        return
    _print_episode(data)


def _print_episode(data: dict[str, Any], brief: bool = False) -> None:
    """Instruction, what the robot observes, the hidden truth and the optimal plan; ``brief``
    leaves out the observation table (a run prints its own knowledge as it goes)."""
    out.rule(
        f"[bold]{data['env']}[/] · {data['task']} ({data['task_type']}) · level "
        f"{data['level']} · seed {data['seed']} · the episode"
    )
    out.print(f"[bold]Instruction:[/] {escape(data['instruction'])}")
    out.print(f"[bold]Goal conditions:[/] {escape('; '.join(data['goal']))}")
    if not brief:
        _print_observation(data["observation"])
    _print_truth_and_plan(data)


def _print_observation(obs: dict[str, list[str]]) -> None:
    t = Table(title="What the robot observes", title_justify="left", show_lines=False)
    t.add_column("known true")
    t.add_column("known false (hidden predicates)")
    t.add_column("unknown")
    rows = max(len(obs["true"]), len(obs["false"]), len(obs["unknown"]))
    for i in range(rows):
        t.add_row(*(obs[k][i] if i < len(obs[k]) else "" for k in ("true", "false", "unknown")))
    out.print(t)


def _print_truth_and_plan(data: dict[str, Any]) -> None:
    h = Table(
        title="Hidden ground truth (the essential observations this level withholds)",
        title_justify="left",
    )
    h.add_column("atom")
    h.add_column("truth")
    for atom, value in data["hidden_truth"].items():
        h.add_row(atom, "true" if value else "false")
    if not data["hidden_truth"]:
        h.add_row("(nothing hidden at this level)", "")
    out.print(h)
    out.print(f"essential observations: {', '.join(data['essential']) or 'none'}")
    out.print(f"hidden at this level:   {', '.join(data['hidden']) or 'none'}")
    if data["optimal_plan"] is not None:
        out.print(
            f"[bold]Optimal plan under full knowledge[/] (Fast Downward, A* + LM-cut, "
            f"{data['planner']['seconds']:.2f} s):"
        )
        for i, step in enumerate(data["optimal_plan"], 1):
            out.print(f"  {i}. {step}")


def _print_roles(roles: dict[str, dict[str, Any]]) -> None:
    table = Table(title="LLM use by role", title_justify="left")
    for col in ("role", "calls", "prompt tokens", "completion tokens", "seconds", "cost (USD)"):
        table.add_column(col, justify="right")
    for role, u in sorted(roles.items()):
        cost = "-" if u["cost_usd"] is None else f"{u['cost_usd']:.5f}"
        table.add_row(
            role,
            str(u["calls"]),
            str(u["prompt_tokens"]),
            str(u["completion_tokens"]),
            f"{u['seconds']:.2f}",
            cost,
        )
    out.print(table)


def _methods_help() -> str:
    from nesyro.agent.methods import METHODS

    return "method: " + ", ".join(METHODS.ids())


@app.command("run")
def run_cmd(
    env: Annotated[str, typer.Option(help="environment name (see `nesyro envs`)")] = "tabletop",
    task: Annotated[
        str | None,
        typer.Option(
            help="task id or instruction; judged on its goal (default: longhorizon-die, or the "
            "environment's first task where it has none; none if --instruction is given alone)"
        ),
    ] = None,
    instruction: Annotated[
        str | None,
        typer.Option(
            help="what the writer is told, in any phrasing; with --task the episode is judged "
            "on that task's goal, without one it is not judged"
        ),
    ] = None,
    level: Annotated[str, typer.Option(help="high, low, stochastic or complete")] = "high",
    seed: Annotated[int, typer.Option(help="episode seed")] = 0,
    method: Annotated[str, typer.Option(help=_methods_help())] = "nesyro",
    epsilon: Annotated[float | None, typer.Option(help="NeSyConf threshold ε")] = None,
    faults: Annotated[
        str,
        typer.Option(help=FAULTS_HELP),
    ] = "llm",
    noise: Annotated[float, typer.Option(help="actuation noise probability")] = 0.0,
    lc: Annotated[
        str, typer.Option("--lc", help="LC mode: paper, strict or probabilistic")
    ] = "strict",
    csc_rule: Annotated[
        str,
        typer.Option(
            "--csc-rule",
            help="how CSC decides: risk (per-episode risk control, no veto on calls that "
            "cannot harm) or paper (the paper's per-call ε)",
        ),
    ] = "risk",
    alpha: Annotated[
        float | None,
        typer.Option(help="the risk rule's α (default: the environment's calibrated one)"),
    ] = None,
    no_csc: Annotated[bool, typer.Option("--no-csc", help="skip the CSC language model")] = False,
    trace: Annotated[str | None, typer.Option(help="write the whole trace as JSON here")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", help="print only the summary")] = False,
    video: Annotated[
        str | None,
        typer.Option(
            help="record the run as a video here (physics envs only; MP4 needs "
            "imageio-ffmpeg, else an animated GIF is written next to it)"
        ),
    ] = None,
    frames: Annotated[
        str | None,
        typer.Option(
            help="write the run's frames and one still per executed skill (stills/) as PNGs "
            "into this folder (physics envs only)"
        ),
    ] = None,
    llm: Annotated[
        str | None,
        typer.Option(help="code writer: offline (default), openai:MODEL, openai-compatible"),
    ] = None,
    base_url: Annotated[str | None, typer.Option(help="OpenAI-compatible endpoint .../v1")] = None,
    model: Annotated[str | None, typer.Option(help="model name the endpoint serves")] = None,
    csc_model: Annotated[
        str | None,
        typer.Option(
            "--csc",
            help="CSC scorer: embedded, llamacpp:PATH.gguf, hf:NAME, openai-compatible, none",
        ),
    ] = None,
    record: Annotated[str | None, typer.Option(help="record every LLM call to this SQLite")] = None,
    replay: Annotated[str | None, typer.Option(help="answer LLM calls from this SQLite")] = None,
    max_tokens_per_episode: Annotated[int | None, typer.Option(help="LLM token cap")] = None,
    max_llm_calls: Annotated[int | None, typer.Option(help="LLM call cap per episode")] = None,
    max_llm_seconds: Annotated[
        float | None, typer.Option(help="seconds an episode may wait on LLMs, retries included")
    ] = None,
    config: Annotated[str | None, typer.Option(help="TOML settings; flags override it")] = None,
    show_episode: Annotated[
        bool,
        typer.Option(
            "--episode/--no-episode", help="show the hidden truth and the optimal plan first"
        ),
    ] = True,
    view_page: Annotated[
        bool,
        typer.Option(
            "--view",
            help="write the run as an HTML page (next to --trace, else nesyro-run-TASK-LEVEL-"
            "SEED.html) and open it when a display exists",
        ),
    ] = False,
) -> None:
    """Run a method on one episode and print the policy tree as it grows."""
    from nesyro.agent.backends import from_settings
    from nesyro.agent.build import make_agent
    from nesyro.agent.calibrate import CSC_RULES
    from nesyro.agent.csc import CommonSenseConfidence
    from nesyro.agent.demos import DemoRetriever
    from nesyro.agent.live import LivePrinter
    from nesyro.agent.methods import METHODS
    from nesyro.agent.pipeline import NeSyRoConfig
    from nesyro.agent.trace import EpisodeStatus
    from nesyro.agent.validation import LC_MODES
    from nesyro.config import resolve
    from nesyro.envs.base import RecordEpisodes
    from nesyro.llm.pricing import usage_by_role
    from nesyro.llm.scoring import ScorerUnavailable
    from nesyro.policy.writer import WriterError

    if method not in METHODS:
        _fail(f"unknown method {method!r}; methods are: {', '.join(METHODS.ids())}")
    if lc not in LC_MODES:
        _fail(f"unknown LC mode {lc!r}; modes are: {', '.join(LC_MODES)}")
    if csc_rule not in CSC_RULES:
        _fail(f"unknown CSC rule {csc_rule!r}; rules are: {', '.join(CSC_RULES)}")
    if alpha is not None and not 0.0 < alpha < 1.0:
        _fail(f"--alpha must be in (0, 1), got {alpha}")
    if instruction is not None and not instruction.strip():
        _fail("--instruction is empty")
    try:
        environment = make(env)
        if task is None and instruction is None:
            # the tabletop's long-horizon die task, or the environment's first task elsewhere
            ids = [t.id for t in environment.tasks()]
            task = "longhorizon-die" if "longhorizon-die" in ids else ids[0]
        Level.parse(level)
        # validates task and level
        environment.reset(seed, {"level": level, **({"task": task} if task else {})})
        if video or frames:
            environment = RecordEpisodes(environment, video=video, frames_dir=frames)
        planner = FastDownward(timeout_s=30.0)
        settings = resolve(
            config,
            llm=llm,
            base_url=base_url,
            model=model,
            csc=csc_model,
            record=record,
            replay=replay,
            max_tokens_per_episode=max_tokens_per_episode,
            max_llm_calls=max_llm_calls,
            max_llm_seconds=max_llm_seconds,
            epsilon=epsilon,
        )
        need = METHODS.get(method).uses_csc and not no_csc and settings.csc.model != "none"
        with err.status("loading the language models …"):
            backends = from_settings(
                settings, planner=planner, need_csc=need, fault_rate=faults, seed=seed
            )
        csc = (
            CommonSenseConfidence(backends.scorer, DemoRetriever.for_env(env))
            if backends.scorer
            else None
        )
        if show_episode and not quiet and task is not None:
            _print_episode(episode_data(env, task, level, seed, 30.0), brief=True)
    except (ValueError, PlannerUnavailable, ScorerUnavailable, RuntimeError, WriterError) as e:
        _fail(str(e).splitlines()[0] if str(e) else type(e).__name__)
        return
    printer = LivePrinter(out, errors=err)
    run_s = settings.run
    agent = make_agent(
        method,
        writer=backends.writer,
        planner=planner,
        csc=csc,
        config=NeSyRoConfig(
            epsilon=run_s.epsilon,  # None: the environment's calibrated ε
            max_verify_rounds=run_s.max_verify_rounds or 3,
            max_depth=3 if run_s.max_depth is None else run_s.max_depth,
            max_probes=12 if run_s.max_probes is None else run_s.max_probes,
            lc=lc,
            csc_rule=csc_rule,
            alpha=alpha,
        ),
        on_event=(lambda k, d: printer(k, d) if k == "done" else None) if quiet else printer,
        feedback=backends.feedback if settings.llm.writer != "offline" else None,
    )
    try:
        # an error (an endpoint failure, a cassette miss) ends the episode with status error
        result = agent.run(environment, task, level, seed, noise, instruction=instruction)
        result.costs.roles = usage_by_role(
            backends.usage, settings.llm.model or settings.llm.writer
        )
        if result.costs.roles:
            _print_roles(result.costs.roles)
    finally:
        backends.close()
        if isinstance(environment, RecordEpisodes):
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
    if trace:
        with open(trace, "w", encoding="utf-8") as fh:
            fh.write(result.dumps())
        err.print(f"trace written to {trace}")
    if view_page:
        _write_run_view(result, trace, task or "instruction", level, seed)
    if result.status == EpisodeStatus.ERROR:
        raise typer.Exit(1)  # the error itself went to stderr with the summary


def _write_run_view(result: Any, trace: str | None, task: str, level: str, seed: int) -> None:
    from pathlib import Path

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


@app.command("view")
def view_cmd(
    path: Annotated[str, typer.Argument(help="a trace (JSON) or a results database (SQLite)")],
    output: Annotated[
        str | None, typer.Option("--output", "-o", help="the HTML file (default: PATH.html)")
    ] = None,
    serve: Annotated[
        bool, typer.Option("--serve", help="serve the page on 127.0.0.1 instead of writing it")
    ] = False,
    port: Annotated[int, typer.Option(help="port for --serve (0: any free port)")] = 8765,
    open_page: Annotated[
        bool, typer.Option("--open", help="open the page in the browser (needs a display)")
    ] = False,
) -> None:
    """See a run in the browser: a trace's policy tree, or a sweep's tables and episodes."""
    from nesyro.view.page import ViewError, write_page
    from nesyro.view.serve import make_server, open_in_browser

    try:
        if serve:
            server = make_server(path, port)
        else:
            page = write_page(path, output)
    except ViewError as e:
        _fail(str(e))
        return
    except OSError as e:
        _fail(f"cannot serve on 127.0.0.1:{port}: {e}")
        return
    if not serve:
        out.print(f"page written to {page}")
        if open_page and not open_in_browser(page):
            err.print("no display here: open the file in a browser")
        return
    url = f"http://127.0.0.1:{server.server_address[1]}/"
    out.print(f"serving {path} at {url} (Ctrl-C stops)")
    if open_page:
        open_in_browser(url)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()


@app.command("calibrate")
def calibrate_cmd(
    env: Annotated[str, typer.Option(help="environment to calibrate on")] = "tabletop",
    probes: Annotated[int, typer.Option(help="groundings per skill")] = 5,
    output: Annotated[
        str | None, typer.Option(help="where to write ε (default: the environment's epsilon_path)")
    ] = None,
    outcomes: Annotated[
        str,
        typer.Option(
            help="what makes a grounding successful: model (the robot's documented model, the "
            "paper's procedure) or world (executed in the environment's true world, "
            "undocumented hazards on; calls that fail or harm there are left out)"
        ),
    ] = "world",
    levels: Annotated[
        str | None,
        typer.Option(
            help="observability levels to run at, comma-separated (default: the "
            "environment's calibration_levels, complete unless it declares more)"
        ),
    ] = None,
    source: Annotated[
        str | None,
        typer.Option(
            help="walks (optimal plans, each skill's first grounded call per state) or "
            "episodes (NeSyRo's own episodes at ε = 0, every call LC grounds; --probes "
            "episodes per level); default: the environment's calibration"
        ),
    ] = None,
    faults: Annotated[
        str, typer.Option(help="writer mistakes in episodes: " + FAULTS_HELP)
    ] = "llm",
    risk: Annotated[
        bool,
        typer.Option(
            "--risk/--no-risk",
            help="also choose the risk rule's threshold by conformal risk control on NeSyRo "
            "episodes at every level (the default rule; --no-risk keeps the file's)",
        ),
    ] = True,
    alpha: Annotated[
        float,
        typer.Option(help="risk rule: bound on the share of episodes with a harm CSC let through"),
    ] = 0.05,
    risk_episodes: Annotated[
        int | None,
        typer.Option(help="risk rule: episodes per level (default: two per task, at least 8)"),
    ] = None,
    keep_epsilon: Annotated[
        bool,
        typer.Option("--keep-epsilon", help="keep the file's ε and scores; calibrate λ only"),
    ] = False,
) -> None:
    """Set CSC's thresholds on calibration seeds: ε (the paper's per-call rule: conformal or
    quartile of grounded skills' scores) and λ (the risk rule: conformal risk control of
    harmful episodes); both are reported and written to one file."""
    if outcomes not in ("model", "world"):
        _fail(f"--outcomes must be model or world, not {outcomes!r}")
        return
    from pathlib import Path

    from nesyro.agent.build import default_csc, default_writer, make_agent
    from nesyro.agent.calibrate import (
        calibrate_risk,
        calibration_data,
        epsilon_path,
        read_risks_data,
        skill_scales,
    )
    from nesyro.agent.pipeline import NeSyRoConfig
    from nesyro.llm.scoring import ScorerUnavailable
    from nesyro.offline.profiles import parse_faults

    try:
        environment = make(env)
        walk_levels = (tuple(Level.parse(t.strip()) for t in levels.split(",") if t.strip())
                       if levels is not None else spec(env).calibration_levels)
        if not walk_levels:
            raise ValueError("--levels names no level; give e.g. complete,high")
        how = source or spec(env).calibration
        if how not in ("walks", "episodes"):
            raise ValueError(f"--source must be walks or episodes, not {how!r}")
        if how == "episodes" and outcomes != "world":
            raise ValueError("--outcomes model is for walks: episodes judge each call by what "
                             "executing it did in the world; drop --outcomes or use --source walks")
        parse_faults(faults)
        if not 0.0 < alpha < 1.0:
            raise ValueError(f"--alpha must be in (0, 1), got {alpha}")
        if risk_episodes is not None and risk_episodes < 1:
            raise ValueError(f"--risk-episodes must be at least 1, got {risk_episodes}")
        path = output or str(epsilon_path(env))
        try:
            previous = calibration_data(Path(path))
        except OSError:  # unreadable: written anew
            previous = {}
        if keep_epsilon and "epsilon" not in previous:
            raise ValueError(f"--keep-epsilon: {path} holds no ε to keep; calibrate without it "
                             "first")
        # walks follow optimal plans; episodes run NeSyRo on the benchmark's planner (the
        # optimal configuration lacks features LC's problems use)
        planner = (FastDownward(timeout_s=30.0) if how == "episodes"
                   else FastDownward.optimal(timeout_s=60.0))
        with err.status("loading the CSC model …"):
            csc = default_csc(env)
    except (ValueError, PlannerUnavailable, ScorerUnavailable) as e:
        _fail(str(e))
        return
    data: dict[str, Any] = dict(previous)
    if not keep_epsilon:
        result = _calibrate_epsilon(environment, csc, planner, how, probes, outcomes,
                                    walk_levels, faults)
        _print_epsilon(env, result)
        risks = data.get("risk") if isinstance(data.get("risk"), dict) else {}
        data = json.loads(result.to_json())
        data["risk"] = risks
    if risk:
        episode_planner = planner if how == "episodes" else FastDownward(timeout_s=30.0)
        with err.status("running risk-calibration episodes …") as status:
            rc = calibrate_risk(
                environment,
                lambda seed: make_agent(
                    "nesyro", writer=default_writer(episode_planner, faults, seed),
                    planner=episode_planner, csc=csc,
                    config=NeSyRoConfig(epsilon=0.0, csc_rule="risk"),
                ),
                alpha, risk_episodes, tuple(Level),
                progress=lambda msg: status.update(f"episode {msg}"),
                scales=skill_scales(data.get("scores") or {}),
            )
        data.setdefault("risk", {})[env] = rc.to_dict()
    rc = read_risks_data(data).get(env)
    if rc is not None:
        out.print(
            f"λ = {rc.threshold} (risk rule: conformal risk control, α {rc.alpha}; "
            f"{rc.harmful} of {rc.episodes} episodes harmed at λ 0, {rc.unstoppable} beyond "
            f"CSC; bound {rc.bound}; refuses in {rc.refusal_rate:.1%} of them"
            + ("" if rc.feasible else "; INFEASIBLE: no λ meets α on these episodes") + ")"
        )
        _print_risk_curve(rc)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(json.dumps(data, indent=2, sort_keys=True) + "\n")
    err.print(f"written to {path}")


def _calibrate_epsilon(
    environment: Any, csc: Any, planner: FastDownward, how: str, probes: int, outcomes: str,
    walk_levels: tuple[Level, ...], faults: str,
) -> Any:
    """The paper rule's ε, by walks or by NeSyRo's own episodes at ε = 0."""
    from nesyro.agent.build import default_writer, make_agent
    from nesyro.agent.calibrate import calibrate, calibrate_on_episodes
    from nesyro.agent.pipeline import NeSyRoConfig

    with err.status("scoring grounded skills …") as status:
        if how == "episodes":
            # NeSyRo as the benchmark runs it (its writer seeded per episode), at ε = 0
            return calibrate_on_episodes(
                environment,
                lambda seed: make_agent(
                    "nesyro", writer=default_writer(planner, faults, seed), planner=planner,
                    csc=csc, config=NeSyRoConfig(epsilon=0.0, score_unrefusable=True),
                ),
                csc.name, csc.method, probes, walk_levels,
                progress=lambda msg: status.update(f"scored {msg}"),
            )
        return calibrate(
            environment, csc, planner, probes, outcomes=outcomes, levels=walk_levels,
            progress=lambda msg: status.update(f"scored {msg}"),
        )


def _print_risk_curve(rc: Any) -> None:
    from nesyro.agent.calibrate import risk_curve

    table = Table(title="the risk rule's trade-off on the calibration episodes (in-sample)",
                  title_justify="left")
    for col in ("α", "λ", "bound", "harmful let through", "harmless refused"):
        table.add_column(col, justify="right")
    for p in risk_curve(rc, (0.05, 0.1, 0.15, 0.2, 0.3)):
        table.add_row(
            f"{p.alpha:g}", f"{p.threshold:.4f}" + ("" if p.feasible else " (infeasible)"),
            f"{p.bound:.3f}", f"{p.harmful_passed} of {p.harmful}",
            f"{p.harmless_refused} of {p.harmless}",
        )
    out.print(table)


def _print_epsilon(env: str, result: Any) -> None:
    table = Table(title=f"CSC of grounded skills on {env} ({result.model})", title_justify="left")
    for col in ("skill", "n", "min", "median", "max"):
        table.add_column(col, justify="right")
    for skill, vals in sorted(result.scores.items()):
        if vals:
            table.add_row(
                skill,
                str(len(vals)),
                f"{min(vals):.3f}",
                f"{sorted(vals)[len(vals) // 2]:.3f}",
                f"{max(vals):.3f}",
            )
    out.print(table)
    if result.rule == "conformal":
        out.print(
            f"ε = {result.epsilon} (split-conformal, coverage {result.coverage}; the paper's "
            f"lower quartile would be {result.lower_quartile})"
        )
    else:
        out.print(f"ε = {result.epsilon} (lower quartile)")
    for skill, vals in sorted((result.excluded or {}).items()):
        out.print(
            f"left out {skill}: {len(vals)} grounding(s) that fail or harm in the world "
            f"(CSC {', '.join(f'{v:.3f}' for v in vals)})"
        )


@app.command("export-pddl")
def export_pddl_cmd(
    env: Annotated[str, typer.Option(help="environment name (see `nesyro envs`)")] = "tabletop",
    task: Annotated[
        str | None, typer.Option(help="also write this task's episode problem (id or instruction)")
    ] = None,
    level: Annotated[str, typer.Option(help="high, low, stochastic or complete")] = "high",
    seed: Annotated[int, typer.Option(help="episode seed")] = 0,
    output: Annotated[
        str | None, typer.Option("--output", "-o", help="directory (default: ./<env>-pddl)")
    ] = None,
) -> None:
    """Write the documented domain as PDDL + TOML annotations (what `nesyro.domains.from_pddl`
    reads back) and, with --task, the episode's planning problem as the robot knows it."""
    from pathlib import Path

    from nesyro.domains.pddl_io import to_annotations, to_pddl
    from nesyro.envs.base import Level
    from nesyro.envs.registry import make
    from nesyro.symbolic.belief import Belief
    from nesyro.symbolic.goals import stages
    from nesyro.symbolic.pddl import planning_task

    try:
        environment = make(env)
        files = {"domain.pddl": to_pddl(environment.domain),
                 "annotations.toml": to_annotations(environment.domain)}
        if task is not None:
            obs, _, info = environment.reset(seed, {"task": task, "level": Level.parse(level)})
            # K0-compiled over knowledge (p, not_p, kw_p): unknown atoms stay unknown. An
            # ordered goal is one problem per stage, each from the first observation.
            parts = stages(environment.current_task.goal) or ((),)
            for k, stage in enumerate(parts, 1):
                problem = "problem.pddl" if len(parts) == 1 else f"problem-stage{k}.pddl"
                files["knowledge-domain.pddl"], files[problem] = planning_task(
                    environment.domain, environment.objects, Belief().update(obs),
                    stage, name=f"{info['task']}-{info['level']}-{seed}",
                )
        directory = Path(output or f"{env}-pddl")
        directory.mkdir(parents=True, exist_ok=True)
        for name, text in files.items():
            (directory / name).write_text(text, encoding="utf-8")
    except (ValueError, OSError) as e:
        _fail(str(e))
        return
    out.print(f"wrote {', '.join(files)} to {directory}", highlight=False)
    if task is not None:
        out.print("problem.pddl is written against knowledge-domain.pddl (known true/false/"
                  "whether per atom), the task nesyro's planner solves", highlight=False)


def _register_bench() -> None:
    from nesyro.bench.commands import bench_cmd, report_cmd

    app.command("bench")(bench_cmd)
    app.command("report")(report_cmd)


_register_bench()


def main() -> None:
    try:
        app()
    except KeyboardInterrupt:
        err.print("interrupted")
        sys.exit(130)


if __name__ == "__main__":
    main()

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
from rich.table import Table

from nesyro.envs.base import TASK_TYPES, Level
from nesyro.envs.registry import make, names
from nesyro.symbolic.belief import Belief
from nesyro.symbolic.pddl import plan_calls, planning_task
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
    err.print(f"[bold red]error:[/] {message}", highlight=False)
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
                "description": getattr(getattr(env, "scene", None), "description", ""),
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
    if as_json:
        print(json.dumps({"environments": data, "levels": levels}, indent=2))
        return
    for env_data in data:
        table = Table(title=f"{env_data['env']} — {env_data['description']}", title_justify="left")
        for col in ("task type", "id", "instruction", "probe target"):
            table.add_column(col)
        order = {t: i for i, t in enumerate(TASK_TYPES)}
        for t in sorted(env_data["tasks"], key=lambda t: order.get(t["type"], 99)):
            table.add_row(t["type"], t["id"], t["instruction"], t["probe_target"])
        out.print(table)
    out.print(f"observability levels: {', '.join(levels)}")


def episode_data(env_name: str, task: str, level: str, seed: int, timeout: float) -> dict[str, Any]:
    env = make(env_name)
    obs, instruction, info = env.reset(seed, {"task": task, "level": Level.parse(level)})
    belief = Belief().update(obs)
    planner = FastDownward.optimal(timeout_s=timeout)
    dom, prob = planning_task(env.domain, env.objects, env.full_knowledge(), env.current_task.goal)
    result = planner.solve(dom, prob)
    plan = [str(c) for c in plan_calls(result.plan)] if result.ok else None  # type: ignore[union-attr]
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
        "planner": {"result": result.describe(), "seconds": round(result.seconds, 4)},
    }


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
    out.rule(
        f"[bold]{data['env']}[/] · {data['task']} ({data['task_type']}) · level "
        f"{data['level']} · seed {data['seed']}"
    )
    out.print(f"[bold]Instruction:[/] {data['instruction']}")
    out.print(f"[bold]Goal conditions:[/] {'; '.join(data['goal'])}")
    obs = data["observation"]
    t = Table(title="What the robot observes", title_justify="left", show_lines=False)
    t.add_column("known true")
    t.add_column("known false (hidden predicates)")
    t.add_column("unknown")
    rows = max(len(obs["true"]), len(obs["false"]), len(obs["unknown"]))
    for i in range(rows):
        t.add_row(*(obs[k][i] if i < len(obs[k]) else "" for k in ("true", "false", "unknown")))
    out.print(t)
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


@app.command("run")
def run_cmd(
    env: Annotated[str, typer.Option(help="environment name (see `nesyro envs`)")] = "tabletop",
    task: Annotated[str, typer.Option(help="task id or instruction")] = "longhorizon-die",
    level: Annotated[str, typer.Option(help="high, low, stochastic or complete")] = "high",
    seed: Annotated[int, typer.Option(help="episode seed")] = 0,
    method: Annotated[str, typer.Option(help="nesyro, cap, lemur, nesyro-no-lc, ...")] = "nesyro",
    epsilon: Annotated[float | None, typer.Option(help="NeSyConf threshold ε")] = None,
    faults: Annotated[float, typer.Option(help="rate of injected writer faults (0-1)")] = 0.0,
    noise: Annotated[float, typer.Option(help="actuation noise probability")] = 0.0,
    no_csc: Annotated[bool, typer.Option("--no-csc", help="skip the CSC language model")] = False,
    trace: Annotated[str | None, typer.Option(help="write the whole trace as JSON here")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", help="print only the summary")] = False,
) -> None:
    """Run a method on one episode and print the policy tree as it grows."""
    from nesyro.agent.build import METHODS, default_csc, default_writer, make_agent, needs_csc
    from nesyro.agent.live import LivePrinter
    from nesyro.agent.pipeline import DEFAULT_EPSILON, NeSyRoConfig
    from nesyro.llm.scoring import ScorerUnavailable

    if method not in METHODS:
        _fail(f"unknown method {method!r}; methods are: {', '.join(METHODS)}")
    try:
        environment = make(env)
        Level.parse(level)
        environment.reset(seed, {"task": task, "level": level})  # validates task and level
        planner = FastDownward(timeout_s=30.0)
        writer = default_writer(planner, faults, seed)
        csc = None
        if needs_csc(method) and not no_csc:
            with err.status("loading the CSC model …"):
                csc = default_csc()
    except (ValueError, PlannerUnavailable, ScorerUnavailable) as e:
        _fail(str(e))
        return
    printer = LivePrinter(out)
    agent = make_agent(
        method,
        writer=writer,
        planner=planner,
        csc=csc,
        config=NeSyRoConfig(epsilon=DEFAULT_EPSILON if epsilon is None else epsilon),
        on_event=(lambda k, d: printer(k, d) if k == "done" else None) if quiet else printer,
    )
    result = agent.run(environment, task, level, seed, noise)
    if trace:
        with open(trace, "w", encoding="utf-8") as fh:
            fh.write(result.dumps())
        err.print(f"trace written to {trace}")
    if result.status == "error":
        raise typer.Exit(1)


@app.command("calibrate")
def calibrate_cmd(
    env: Annotated[str, typer.Option(help="environment to calibrate on")] = "tabletop",
    probes: Annotated[int, typer.Option(help="groundings per skill")] = 5,
    output: Annotated[
        str | None, typer.Option(help="where to write ε (default: the package's data/epsilon.json)")
    ] = None,
) -> None:
    """Set ε by the paper's procedure: lower quartile of CSC over grounded skills."""
    from nesyro.agent.build import default_csc
    from nesyro.agent.calibrate import calibrate, package_epsilon_path
    from nesyro.llm.scoring import ScorerUnavailable

    try:
        environment = make(env)
        planner = FastDownward.optimal(timeout_s=60.0)
        with err.status("loading the CSC model …"):
            csc = default_csc()
    except (ValueError, PlannerUnavailable, ScorerUnavailable) as e:
        _fail(str(e))
        return
    with err.status("scoring grounded skills …") as status:
        result = calibrate(
            environment, csc, planner, probes, progress=lambda msg: status.update(f"scored {msg}")
        )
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
    out.print(f"ε = {result.epsilon} (lower quartile)")
    path = output or str(package_epsilon_path())
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(result.to_json())
    err.print(f"written to {path}")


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

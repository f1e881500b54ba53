"""``nesyro episode``: one benchmark episode as the robot meets it — instruction, what it
observes, the hidden truth, the optimal plan under full knowledge (``nesyro run`` prints the
same first)."""

from __future__ import annotations

import json
from typing import Annotated, Any

import typer
from rich.markup import escape
from rich.table import Table

from nesyro.commands.common import AsJson, Env, LevelOpt, Seed, fail, out
from nesyro.envs.base import Level
from nesyro.envs.checker import world_domain
from nesyro.envs.registry import make
from nesyro.symbolic.belief import Belief
from nesyro.symbolic.pddl import plan_goal
from nesyro.symbolic.planner import FastDownward, PlannerUnavailable
from nesyro.symbolic.render import view

__all__ = ["episode_cmd", "episode_data", "print_episode"]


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


def episode_cmd(
    env: Env = "tabletop",
    task: Annotated[str, typer.Option(help="task id or instruction")] = "Open a drawer",
    level: LevelOpt = "high",
    seed: Seed = 0,
    timeout: Annotated[float, typer.Option(help="planner timeout in seconds")] = 30.0,
    as_json: AsJson = False,
) -> None:
    """Show one benchmark episode: instruction, observation, hidden truth, optimal plan."""
    try:
        data = episode_data(env, task, level, seed, timeout)
    except (ValueError, PlannerUnavailable) as e:
        fail(str(e))
    if data["optimal_plan"] is None:
        fail(
            f"no plan under full knowledge: {data['planner']['result']} "
            "(raise --timeout if the planner ran out of time)"
        )
    if as_json:
        print(json.dumps(data, indent=2))
        return
    print_episode(data)


def print_episode(data: dict[str, Any], brief: bool = False) -> None:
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

"""``nesyro envs``, ``nesyro methods`` and ``nesyro export-pddl``: what there is to run."""

from __future__ import annotations

import json
from typing import Annotated

import typer
from rich.markup import escape
from rich.table import Table

from nesyro.commands.common import AsJson, Env, LevelOpt, Seed, fail, out
from nesyro.envs.base import TASK_TYPES, Level
from nesyro.envs.registry import families, make, names, spec
from nesyro.symbolic.belief import Belief

__all__ = ["envs_cmd", "export_pddl_cmd", "methods_cmd"]


def envs_cmd(
    as_json: AsJson = False,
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


def methods_cmd(
    as_json: AsJson = False,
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


def export_pddl_cmd(
    env: Env = "tabletop",
    task: Annotated[
        str | None, typer.Option(help="also write this task's episode problem (id or instruction)")
    ] = None,
    level: LevelOpt = "high",
    seed: Seed = 0,
    output: Annotated[
        str | None, typer.Option("--output", "-o", help="directory (default: ./<env>-pddl)")
    ] = None,
) -> None:
    """Write the documented domain as PDDL + TOML annotations (what `nesyro.domains.from_pddl`
    reads back) and, with --task, the episode's planning problem as the robot knows it."""
    from pathlib import Path

    from nesyro.domains.pddl_io import to_annotations, to_pddl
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
        fail(str(e))
    out.print(f"wrote {', '.join(files)} to {directory}", highlight=False)
    if task is not None:
        out.print("problem.pddl is written against knowledge-domain.pddl (known true/false/"
                  "whether per atom), the task nesyro's planner solves", highlight=False)

"""Costs and reliability of the MuJoCo tabletop (``mujoco-tabletop``).

What it measures:

* **Plans**: for every task x seed at the Complete level, Fast Downward's optimal plan over the
  episode's full knowledge, executed in physics; the share that reaches every goal condition.
* **Probes**: per seed, the sensing skills on every drawer (check_lock, look_in) and inspect on
  the look-alikes, so every skill of the domain is exercised.
* Per skill: success rate, agreement with the symbolic model (``Domain.apply`` on the measured
  state before the step), wall seconds and simulated seconds per call.
* **Real-time factor**: simulated seconds / wall seconds while skills execute (control, IK and
  physics together), and the bare ``mj_step`` rate of the scene for reference.
* **Reset** wall time, and **render FPS** of the 320x240 front camera (EGL/OSMesa offscreen).

Run: python benchmarks/bench_mujoco.py [--seeds N] [--tasks ID ...] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
from rich.console import Console
from rich.table import Table

from nesyro.domains.household.mujoco import MujocoTabletopEnv
from nesyro.envs.base import Level
from nesyro.envs.checker import world_domain
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.pddl import plan_calls, planning_task
from nesyro.symbolic.planner import FastDownward

DRAWERS = ("drawer_bottom", "drawer_middle", "drawer_top")


def run_plans(env: MujocoTabletopEnv, tasks: list[str], seeds: int) -> list[dict[str, Any]]:
    planner = FastDownward.optimal(timeout_s=60.0)
    episodes = []
    for task in tasks:
        for seed in range(seeds):
            t0 = time.perf_counter()
            env.reset(seed, {"task": task, "level": Level.COMPLETE})
            reset_s = time.perf_counter() - t0
            dom, prob = planning_task(
                world_domain(env), env.objects, env.full_knowledge(), env.current_task.goal
            )
            res = planner.solve(dom, prob)
            ok = res.ok
            for call in plan_calls(res.plan) if res.ok else ():  # type: ignore[union-attr]
                _, info = env.step(call)
                if not info["success"]:
                    ok = False
                    break
            episodes.append(
                {
                    "task": task,
                    "seed": seed,
                    "success": ok and env.success() and env.irreversible_actions == 0,
                    "reset_s": reset_s,
                    "steps": list(env.stats),
                }
            )
    return episodes


def run_probes(env: MujocoTabletopEnv, seeds: int) -> list[dict[str, Any]]:
    steps: list[dict[str, Any]] = []
    for seed in range(seeds):
        env.reset(seed, {"task": "longhorizon-die", "level": Level.COMPLETE})
        calls = [SkillCall("check_lock", (d,)) for d in DRAWERS]
        calls += [SkillCall("look_in", (d,)) for d in DRAWERS]
        calls += [SkillCall("inspect", (f"die_{i}",)) for i in (1, 2, 3)]
        for call in calls:
            env.step(call)
        steps += env.stats
    return steps


def dark_picks(env: MujocoTabletopEnv, seeds: int) -> tuple[int, int]:
    """How often a pick in the dark reproduces the domain's hazard (item knocked off)."""
    hits = n = 0
    for seed in range(seeds):
        for item in ("tomato_1", "tomato_2", "die_1", "trash_1"):
            env.reset(seed, {"task": "auxiliary-tomatoes", "level": Level.COMPLETE})
            _, info = env.step(SkillCall("pick", (item, "table")))
            n += 1
            hits += bool(info["hazard"]) and info["agrees_with_model"]
    return hits, n


def step_rate(env: MujocoTabletopEnv, n: int = 5000) -> float:
    phys = env.physics
    t0 = time.perf_counter()
    mujoco.mj_step(phys.m, phys.d, n)
    return n / (time.perf_counter() - t0)


def render_fps(env: MujocoTabletopEnv, n: int = 30) -> float | None:
    try:
        env.render()
    except RuntimeError:
        return None
    t0 = time.perf_counter()
    for _ in range(n):
        env.render()
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--tasks", nargs="*", default=None)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    console = Console()
    env = MujocoTabletopEnv()
    tasks = args.tasks or [t.id for t in env.tasks()]
    t0 = time.perf_counter()
    env.reset(0, {"task": tasks[0]})
    build_s = time.perf_counter() - t0

    episodes = run_plans(env, tasks, args.seeds)
    probes = run_probes(env, args.seeds)
    steps = [s for e in episodes for s in e["steps"]] + probes

    by_skill: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for s in steps:
        by_skill[s["skill"]].append(s)
    table = Table(title="mujoco-tabletop skills (plans at Complete + probes)")
    for col in ("skill", "calls", "success", "agrees w/ model", "wall s/call", "sim s/call", "RTF"):
        table.add_column(col, justify="right" if col != "skill" else "left")
    skills_out = {}
    for skill, rows in sorted(by_skill.items()):
        wall = sum(r["wall_s"] for r in rows)
        sim = sum(r["sim_s"] for r in rows)
        rec = {
            "calls": len(rows),
            "success_rate": sum(r["success"] for r in rows) / len(rows),
            "agreement": sum(r["agrees_with_model"] for r in rows) / len(rows),
            "wall_s_per_call": wall / len(rows),
            "sim_s_per_call": sim / len(rows),
            "real_time_factor": sim / wall if wall else 0.0,
        }
        skills_out[skill] = rec
        table.add_row(
            skill,
            str(rec["calls"]),
            f"{rec['success_rate']:.0%}",
            f"{rec['agreement']:.0%}",
            f"{rec['wall_s_per_call']:.2f}",
            f"{rec['sim_s_per_call']:.2f}",
            f"{rec['real_time_factor']:.1f}x",
        )
    console.print(table)

    tt = Table(title="optimal plans in physics (Complete level)")
    for col in ("task", "episodes", "goal reached", "wall s/episode"):
        tt.add_column(col, justify="right" if col != "task" else "left")
    tasks_out = {}
    for task in tasks:
        eps = [e for e in episodes if e["task"] == task]
        rate = sum(e["success"] for e in eps) / len(eps)
        wall = statistics.mean(sum(s["wall_s"] for s in e["steps"]) for e in eps)
        tasks_out[task] = {"episodes": len(eps), "success_rate": rate, "wall_s": wall}
        tt.add_row(task, str(len(eps)), f"{rate:.0%}", f"{wall:.1f}")
    console.print(tt)

    wall = sum(s["wall_s"] for s in steps)
    sim = sum(s["sim_s"] for s in steps)
    hits, darks = dark_picks(env, args.seeds)
    summary = {
        "scene_build_and_first_reset_s": build_s,
        "reset_s_median": statistics.median(e["reset_s"] for e in episodes),
        "skill_calls": len(steps),
        "real_time_factor": sim / wall,
        "bare_mj_step_per_s": step_rate(env),
        "sim_timestep_s": env.physics.m.opt.timestep,
        "render_fps_320x240": render_fps(env),
        "plan_success_rate": sum(e["success"] for e in episodes) / len(episodes),
        "dark_pick_hazard_reproduced": hits / darks,
        "mujoco_version": mujoco.__version__,
        "cpus": os.cpu_count(),
    }
    for k, v in summary.items():
        console.print(f"{k}: {v:.3f}" if isinstance(v, float) else f"{k}: {v}")
    if args.json:
        args.json.write_text(
            json.dumps({"summary": summary, "skills": skills_out, "tasks": tasks_out}, indent=2)
        )


if __name__ == "__main__":
    main()

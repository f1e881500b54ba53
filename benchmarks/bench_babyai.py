"""The babyai levels: does the motion layer ever raise, and how does BabyAI's own bot do?

For every chosen level and seed it runs, at High and at Complete, the full-knowledge plan (Fast
Downward on the hidden truth, as NeSyRo-Complete would plan) through the motion layer and
counts exceptions that escaped it (must be 0), skills that failed, and success by BabyAI's
verifier. Beside it, BabyAI's bot (``minigrid.utils.baby_ai_bot.BabyAIBot``) solves the same
seed on its own — the oracle of the README's table — with its exceptions counted.

    python benchmarks/bench_babyai.py --seeds 200
    python benchmarks/bench_babyai.py --levels babyai-gotolocal --seeds 20
"""

from __future__ import annotations

import argparse
import contextlib
import io
import time
from collections import Counter

from nesyro.domains.babyai import LEVELS
from nesyro.envs.registry import make
from nesyro.symbolic.pddl import plan_goal
from nesyro.symbolic.planner import FastDownward


def run_plans(name: str, seeds: range, level: str, fd: FastDownward) -> Counter[str]:
    """The full-knowledge plan of each seed through the motion layer."""
    env = make(name)
    out: Counter[str] = Counter()
    for seed in seeds:
        with contextlib.redirect_stdout(io.StringIO()):  # BabyAI prints its rejected samples
            env.reset(seed, {"level": level})
        try:
            plan = plan_goal(lambda d, p: r.plan if (r := fd.solve(d, p)).ok else None,
                             env.domain, env.objects, env.full_knowledge(),
                             env.current_task.goal)  # an ordered mission stage by stage
            if plan is None:
                out["no plan"] += 1
                continue
            for call in plan:
                if env.success():
                    break  # BabyAI ended the episode: the mission was met before the plan's end
                _, info = env.step(call)
                out["skills"] += 1
                out["skill failed"] += 0 if info["success"] else 1
            out["success"] += env.success()
            out["ia"] += env.irreversible_actions
            out["primitive steps"] += env.primitive_steps  # type: ignore[attr-defined]
        except Exception as e:
            out[f"raised {type(e).__name__}"] += 1
        out["episodes"] += 1
    return out


def run_bot(gym_id: str, seeds: range) -> Counter[str]:
    """BabyAI's bot on the same seeds (MiniGrid's own lava levels have no bot: skipped)."""
    import gymnasium as gym
    from minigrid.utils.baby_ai_bot import BabyAIBot

    out: Counter[str] = Counter()
    if not gym_id.startswith("BabyAI"):
        return out
    env = gym.make(gym_id)
    for seed in seeds:
        with contextlib.redirect_stdout(io.StringIO()):
            env.reset(seed=seed)
        out["episodes"] += 1
        try:
            bot = BabyAIBot(env)
            for step in range(env.unwrapped.max_steps):
                _, reward, term, trunc, _ = env.step(bot.replan())
                if term or trunc:
                    out["success"] += reward > 0
                    out["steps"] += step + 1
                    break
        except Exception as e:
            out[f"raised {type(e).__name__}"] += 1
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", default=",".join(n for n, *_ in LEVELS))
    ap.add_argument("--seeds", type=int, default=200)
    args = ap.parse_args()
    fd = FastDownward()
    ids = {n: g for n, g, *_ in LEVELS}
    for name in args.levels.split(","):
        seeds = range(args.seeds)
        t0 = time.perf_counter()
        for level in ("high", "complete"):
            c = run_plans(name, seeds, level, fd)
            raised = sum(v for k, v in c.items() if k.startswith("raised"))
            print(f"{name} {level}: {c['episodes']} episodes, {raised} raised "
                  f"{dict((k, v) for k, v in c.items() if k.startswith('raised'))}, "
                  f"{c['no plan']} without a plan, {c['skill failed']}/{c['skills']} skills "
                  f"failed, SR {c['success']}/{c['episodes']}, IA {c['ia']}, "
                  f"{c['primitive steps'] / max(1, c['episodes']):.1f} primitive steps/episode")
        b = run_bot(ids[name], seeds)
        if b["episodes"]:
            raised = sum(v for k, v in b.items() if k.startswith("raised"))
            print(f"{name} BabyAI bot: SR {b['success']}/{b['episodes']}, {raised} raised "
                  f"{dict((k, v) for k, v in b.items() if k.startswith('raised'))}, "
                  f"{b['steps'] / max(1, b['success']):.1f} steps/solved episode")
        print(f"{name}: {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()

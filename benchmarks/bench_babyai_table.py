"""The README's BabyAI table, from ``nesyro bench`` databases, beside BabyAI's bot as oracle.

    for lv in gotolocal unlocklocal ...; do
      nesyro bench --env babyai-$lv --methods cap,llm-planner,nesyro,nesyro-complete,\\
          nesyro-no-csc --levels high,complete --trials 20 --db /tmp/babyai_bench/$lv.sqlite
    done
    python benchmarks/bench_babyai_table.py /tmp/babyai_bench/*.sqlite

SR is BabyAI's verifier (MiniGrid's reward for the lava level) as the environment stored it;
IA counts lava entered and boxes opened; probes and steps are skills executed per episode. The
bot column runs ``minigrid.utils.baby_ai_bot.BabyAIBot`` on the same seeds (it has no notion
of observability levels: it always starts from its own egocentric view).
"""

from __future__ import annotations

import contextlib
import io
import json
import sqlite3
import sys
import zlib
from collections import defaultdict

from nesyro.domains.babyai import LEVELS

METHODS = ("cap", "llm-planner", "nesyro", "nesyro-complete", "nesyro-no-csc")


def _trace(blob: bytes | str | None) -> dict:
    if blob is None:
        return {}
    if isinstance(blob, bytes):
        try:
            blob = zlib.decompress(blob).decode()
        except zlib.error:
            blob = blob.decode()
    return json.loads(blob)


def bot_sr(gym_id: str, seeds: int) -> str:
    if not gym_id.startswith("BabyAI"):
        return "—"
    import gymnasium as gym
    from minigrid.utils.baby_ai_bot import BabyAIBot

    env, solved = gym.make(gym_id), 0
    for seed in range(seeds):
        with contextlib.redirect_stdout(io.StringIO()):
            env.reset(seed=seed)
        try:
            bot = BabyAIBot(env)
            for _ in range(env.unwrapped.max_steps):
                _, reward, term, trunc, _ = env.step(bot.replan())
                if term or trunc:
                    solved += reward > 0
                    break
        except Exception:  # the bot's own failures count as unsolved
            pass
    return f"{100 * solved / seeds:.0f}"


def main(paths: list[str]) -> None:
    ids = {n: g for n, g, *_ in LEVELS}
    print("| env | level | " + " | ".join(f"{m} SR / IA / probes / steps" for m in METHODS)
          + " | BabyAI bot SR |")
    print("|---|---|" + "---|" * len(METHODS) + "---|")
    for path in paths:
        db = sqlite3.connect(path)
        rows = db.execute(
            "select env, method, level, seed, sr, ia, probes, status, trace from episodes"
        ).fetchall()
        cells: dict[tuple[str, str], list] = defaultdict(list)
        env_name, seeds = "", 0
        for env, method, level, seed, sr, ia, probes, status, trace in rows:
            env_name, seeds = env, max(seeds, seed + 1)
            steps = len(_trace(trace).get("trajectory", []))
            cells[(level, method)].append((sr or 0, ia or 0, probes or 0, steps,
                                           status == "error"))
        bot = bot_sr(ids.get(env_name, ""), seeds)
        for level in ("high", "complete"):
            out = []
            for m in METHODS:
                c = cells.get((level, m), [])
                if not c:
                    out.append("—")
                    continue
                n = len(c)
                errors = sum(e for *_, e in c)
                out.append(
                    f"{100 * sum(x[0] for x in c) / n:.0f} / {sum(x[1] for x in c)} / "
                    f"{sum(x[2] for x in c) / n:.1f} / {sum(x[3] for x in c) / n:.1f}"
                    + (f" ({errors} err)" if errors else "")
                    + (f" ({n} of {seeds} seeds)" if n < seeds else "")
                )
            print(f"| {env_name} | {level} | " + " | ".join(out) + f" | {bot} |")


if __name__ == "__main__":
    main(sys.argv[1:])

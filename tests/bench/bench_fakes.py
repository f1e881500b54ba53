"""A fake workbench for the sweep mechanics: real environments, instant deterministic agents.

Imported by name (``bench_fakes:FakeWorkbench``) in worker processes, so it lives beside the
tests, which pytest puts on ``sys.path``. ``NESYRO_FAKE_DELAY`` (seconds) slows each episode
down so a test can kill a sweep half way.
"""

from __future__ import annotations

import hashlib
import os
import time
from typing import Any

from nesyro.agent.trace import EpisodeTrace, ExecutedStep
from nesyro.bench.runner import SweepConfig
from nesyro.bench.suite import EpisodeKey
from nesyro.envs.registry import make

FACTORY = "bench_fakes:FakeWorkbench"
BROKEN = "bench_fakes:BrokenWorkbench"


def _bits(*parts: object) -> bytes:
    return hashlib.sha256("|".join(map(str, parts)).encode()).digest()


class FakeAgent:
    def __init__(self, method: str, delay: float) -> None:
        self.method = method
        self.delay = delay

    def run(self, env: Any, task: str, level: Any, seed: int, noise: float = 0.0) -> EpisodeTrace:
        _obs, instruction, info = env.reset(seed, {"task": task, "level": level, "noise": noise})
        if self.delay:
            time.sleep(self.delay)
        if self.method == "crash" and seed == 1:
            raise RuntimeError(f"fake crash on {task}/{level}")
        b = _bits(self.method, task, info["level"], seed)
        trace = EpisodeTrace(
            self.method,
            env.name,
            info["task"],
            info["task_type"],
            info["level"],
            seed,
            instruction,
            "fake-writer",
            "fake-csc" if self.method.startswith("nesyro") else None,
            0.25,
            noise,
        )
        trace.goal_conditions = [b[0] % 3 != 0, b[1] % 2 == 0]
        trace.success = all(trace.goal_conditions)
        trace.irreversible_actions = b[2] % 2
        trace.probes_executed = b[3] % 3
        trace.trajectory = [ExecutedStep("open(drawer)", True, None, "ok", False)]
        trace.costs.llm_calls = 1 + b[4] % 3
        trace.costs.planner_calls = b[5] % 5
        trace.costs.z3_checks = b[6] % 4
        trace.costs.seconds = {"writer": 0.01, "env": 0.001}
        trace.wall_seconds = self.delay
        if self.method == "flaky" and seed == 0:
            trace.status, trace.error = "error", "ValueError: flaky"
        return trace


class FakeWorkbench:
    def __init__(self, config: SweepConfig) -> None:
        self.config = config
        self.delay = float(os.environ.get("NESYRO_FAKE_DELAY", "0"))

    def identity(self, method: str) -> tuple[str, str | None]:
        return "fake-writer", ("fake-csc" if method.startswith("nesyro") else None)

    def agent(self, key: EpisodeKey) -> FakeAgent:
        return FakeAgent(key.method, self.delay)

    def env(self, name: str) -> Any:
        return make(name)


class BrokenWorkbench:
    def __init__(self, config: SweepConfig) -> None:
        raise RuntimeError("no model here")

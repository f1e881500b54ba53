"""Wrappers that change how an environment behaves without touching its code, as Gymnasium's
do: each takes any :class:`~nesyro.envs.base.Environment` and is one (``unwrapped`` reaches the
innermost).

:class:`ActuationNoise` makes skills fail at random — the benchmark's ``--noise p``. It used to
be a reset option that each environment implemented for itself (the symbolic and the MuJoCo
environments each had a copy; BabyAI and PyRoboSim ignored it); as a wrapper it is written once
and every environment, a plug-in's included, gets the same noise.
"""

from __future__ import annotations

import random
from collections.abc import Mapping
from typing import Any

from nesyro.envs.base import Environment, EnvWrapper
from nesyro.envs.symbolic_env import InvalidCall
from nesyro.symbolic.belief import Observation
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import DomainError

__all__ = ["ActuationNoise", "with_noise"]


class ActuationNoise(EnvWrapper):
    """With probability ``p`` a non-sensing skill fails with nothing changed, as a real
    robot's grasp slips. Seeded per episode (environment, task and seed), so a sweep's noisy
    episodes are the same on every run and every executor; sensing never fails this way (a
    probe's own noise is the world's sensing noise)."""

    def __init__(self, env: Environment, p: float) -> None:
        if not 0.0 <= p < 1.0:
            raise ValueError(f"noise must be a probability in [0, 1), got {p}")
        super().__init__(env)
        self.p = float(p)
        self._rng = random.Random(0)
        self._last: Observation | None = None

    def reset(
        self, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[Observation, str, dict[str, Any]]:
        obs, instruction, info = self.env.reset(seed, options)
        seed = 0 if seed is None else int(seed)
        self._rng = random.Random(f"{info['env']}:{info['task']}:{seed}:noise")
        self._last = obs
        return obs, instruction, {**info, "noise": self.p}

    def step(self, call: SkillCall) -> tuple[Observation, dict[str, Any]]:
        if self._last is None:
            raise RuntimeError("call reset() before step()")
        try:
            ground = self.env.domain.ground(call.skill, call.args, self.env.objects)
        except DomainError as e:
            raise InvalidCall(str(e)) from None
        if self.p and not ground.skill.is_sensing and self._rng.random() < self.p:
            # nothing changed: the robot sees what it saw (the visible, closed predicates)
            last = self._last
            obs = Observation(
                frozenset(a for a in last.true if a.predicate in last.closed),
                frozenset(),
                last.closed,
                f"{ground} failed: actuation error, nothing changed",
                str(call),
                False,
            )
            self._last = obs
            return obs, {"success": False, "hazard": None, "noise": True}
        obs, info = self.env.step(call)
        self._last = obs
        return obs, {**info, "noise": False}


def with_noise(env: Environment, p: float) -> Environment:
    """``env`` with actuation noise ``p`` (itself when ``p`` is 0)."""
    return ActuationNoise(env, p) if p else env


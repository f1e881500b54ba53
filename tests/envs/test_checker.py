from __future__ import annotations

import pytest

from nesyro.domains.household import tabletop
from nesyro.envs.checker import EnvCheckError, check_env
from nesyro.envs.registry import make
from nesyro.envs.symbolic_env import SymbolicEnv
from nesyro.symbolic.belief import Observation
from nesyro.symbolic.planner import FastDownward


def _solver(planner: FastDownward):
    def solve(dom: str, prob: str):
        res = planner.solve(dom, prob)
        return res.plan if res.ok else None  # type: ignore[union-attr]

    return solve


@pytest.mark.parametrize("scene", ["tabletop", "realworld"])
def test_builtin_scenes_conform(scene: str, planner) -> None:
    notes = check_env(make(scene), _solver(planner))
    # the tabletop names no drawer contents among any task's essentials: a note says that
    # its hidden in_drawer/empty are seen at every level (the realworld hides them)
    never = sorted(n.split("'")[1] for n in notes)
    assert never == (["empty", "in_drawer"] if scene == "tabletop" else [])
    assert all("never hidden" in n and "essentials" in n for n in notes)


class Leaky(SymbolicEnv):
    def _initial_observation(self) -> Observation:
        obs = super()._initial_observation()
        leak = frozenset(a for e in self.hidden for a in e.atoms if a in self.state)
        return Observation(obs.true | leak, obs.false, obs.closed, obs.message)


class Forgetful(SymbolicEnv):
    def _initial_observation(self) -> Observation:
        obs = super()._initial_observation()
        return Observation(
            frozenset(a for a in obs.true if a.predicate != "locked"),
            frozenset(a for a in obs.false if a.predicate != "locked"),
            obs.closed,
            obs.message,
        )


class Random(SymbolicEnv):
    calls = 0

    def reset(self, seed=None, options=None):
        Random.calls += 1
        return super().reset((seed or 0) + Random.calls, options)


class Deviant(SymbolicEnv):
    def step(self, call):
        obs, info = super().step(call)
        if call.skill == "close_drawer":
            self._state = self._state | {next(iter(self._state))}
            info = {**info, "success": not info["success"]}
        return obs, info


@pytest.mark.parametrize(
    ("cls", "match"),
    [
        (Leaky, "leaks"),
        (Random, "not deterministic"),
        (Deviant, "does not follow"),
        (Forgetful, "leaves locked"),
    ],
)
def test_broken_environments_fail_with_a_named_problem(cls, match: str, planner) -> None:
    with pytest.raises(EnvCheckError, match=match):
        check_env(cls(tabletop.SCENE), _solver(planner), seeds=(0,))


def test_unreachable_goal_is_reported(planner) -> None:
    with pytest.raises(EnvCheckError, match="not reachable"):
        check_env(make("tabletop"), lambda d, p: None, seeds=(0,))

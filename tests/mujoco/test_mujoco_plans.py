"""Symbolic optimal plans executed in physics, and the conformance checker on the replica.

For every task at the Complete level, Fast Downward's optimal plan over the episode's full
knowledge is run skill by skill on the Panda; the measured state must reach every goal
condition without an irreversible action. The fast variant runs two seeds per task; the slow
one ten, of which at least eight must succeed.
"""

from __future__ import annotations

import pytest

pytest.importorskip("mujoco")
pytest.importorskip("gymnasium_robotics")

from nesyro.domains.household import tabletop
from nesyro.domains.household.mujoco import MujocoTabletopEnv
from nesyro.envs.base import Level
from nesyro.envs.checker import check_env, world_domain
from nesyro.symbolic.pddl import plan_calls, planning_task
from nesyro.symbolic.planner import FastDownward

pytestmark = pytest.mark.mujoco
TASKS = [t.id for t in tabletop.TASKS]


@pytest.fixture(scope="module")
def env() -> MujocoTabletopEnv:
    return MujocoTabletopEnv()


def run_plan(env: MujocoTabletopEnv, planner: FastDownward, task: str, seed: int) -> bool:
    env.reset(seed, {"task": task, "level": Level.COMPLETE})
    goal = env.current_task.goal  # the world's optimal plan: the dark grasp is a hazard there
    dom, prob = planning_task(world_domain(env), env.objects, env.full_knowledge(), goal)
    res = planner.solve(dom, prob)
    assert res.ok, f"{task} seed {seed}: no plan ({res.describe()})"
    for call in plan_calls(res.plan):  # type: ignore[union-attr]
        _, info = env.step(call)
        if not info["success"]:
            return False
    return all(env.goal_conditions()) and env.irreversible_actions == 0


@pytest.mark.parametrize("task", TASKS)
def test_optimal_plan_executes_in_physics(
    env: MujocoTabletopEnv, optimal_planner: FastDownward, task: str
) -> None:
    for seed in (1, 2):
        assert run_plan(env, optimal_planner, task, seed), f"{task} seed {seed}: " + "; ".join(
            f"{s['call']}->{s['success']}" for s in env.stats
        )


@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
def test_optimal_plan_succeeds_for_most_seeds(
    env: MujocoTabletopEnv, optimal_planner: FastDownward, task: str
) -> None:
    wins = sum(run_plan(env, optimal_planner, task, seed) for seed in range(10))
    assert wins >= 8, f"{task}: {wins}/10 seeds reached the goal in physics"


def _solver(planner: FastDownward):  # type: ignore[no-untyped-def]
    def solve(dom: str, prob: str):  # type: ignore[no-untyped-def]
        res = planner.solve(dom, prob)
        return res.plan if res.ok else None  # type: ignore[union-attr]

    return solve


def test_check_env_passes_on_one_seed(planner: FastDownward) -> None:
    check_env(MujocoTabletopEnv(), _solver(planner), seeds=(0,))


@pytest.mark.slow
def test_check_env_passes(planner: FastDownward) -> None:
    check_env(MujocoTabletopEnv(), _solver(planner))

"""Actuation noise is one wrapper for every environment (it was a reset option that two
environments implemented and two ignored): a noisy step changes nothing and says so, the same
episode is noisy the same way every time, and sensing never fails this way."""

from __future__ import annotations

import pytest

from nesyro.envs.checker import world_domain
from nesyro.envs.registry import make
from nesyro.envs.wrappers import ActuationNoise, with_noise
from nesyro.symbolic.pddl import plan_goal
from nesyro.symbolic.planner import FastDownward

#: A symbolic scene, the plug-in domain, and the two environments that ignored the old option.
ENVS = ("tabletop", "warehouse", "babyai-gotolocal", "pyrobosim-test-world")


def _first_action(env, fd: FastDownward):  # type: ignore[no-untyped-def]
    def solve(d: str, p: str):  # type: ignore[no-untyped-def]
        r = fd.solve(d, p)
        return r.plan if r.ok else None

    plan = plan_goal(solve, world_domain(env), env.objects, env.full_knowledge(),
                     env.current_task.goal)
    assert plan, "the task has a plan under full knowledge"
    return next(c for c in plan if not env.domain.skill(c.skill).is_sensing)


@pytest.mark.parametrize("name", ENVS)
def test_a_noisy_step_changes_nothing_and_is_seeded(name: str) -> None:
    try:
        base = make(name)
    except ValueError as e:  # an optional extra (minigrid, pyrobosim) is not installed
        pytest.skip(str(e))
    fd = FastDownward(timeout_s=60)
    noisy_seeds = []
    for seed in range(12):
        env = ActuationNoise(base, 0.5)
        _, _, info = env.reset(seed, {"level": "complete"})
        assert info["noise"] == 0.5 and env.unwrapped is base
        call = _first_action(base, fd)
        before = base.state
        obs, step = env.step(call)
        if step["noise"]:
            noisy_seeds.append(seed)
            assert base.state == before and obs.success is False
            assert "actuation error" in obs.message
        else:
            assert step["success"], f"{call} fails without noise on seed {seed}"
    assert 0 < len(noisy_seeds) < 12
    again = []
    for seed in range(12):  # the same episodes are noisy the same way
        env = ActuationNoise(base, 0.5)
        env.reset(seed, {"level": "complete"})
        again.append(env.step(_first_action(base, fd))[1]["noise"])
    assert [s for s, n in enumerate(again) if n] == noisy_seeds
    assert with_noise(base, 0.0) is base


def test_sensing_never_fails_by_actuation_noise() -> None:
    from nesyro.symbolic.calls import SkillCall

    env = ActuationNoise(make("tabletop"), 0.99)
    env.reset(0, {"task": "relocation-tomatoes", "level": "high"})
    for _ in range(10):
        env.step(SkillCall("turn_on_light", ("lamp_switch",)))  # may slip
        _, info = env.step(SkillCall("inspect", ("tomato_1",)))
        assert info["noise"] is False

"""Exe: run grounded policy code in the sandbox, each skill call stepping the environment.

LLM-written code never runs anywhere else: the sandbox exposes only the skills (as callables
that step the environment and fold the observation into the history) and the object names.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from nesyro.agent.trace import ExecutedStep
from nesyro.envs.base import Environment
from nesyro.policy.sandbox import SandboxResult, run_policy
from nesyro.symbolic.belief import History
from nesyro.symbolic.calls import SkillCall


class StepFailed(RuntimeError):
    """Raised inside the sandbox to stop at the first failed step."""


#: ``monitor(call, step, history)``, after each step with the history that includes it: a
#: one-line surprise stops the run there (a closed loop re-plans from it), None goes on.
Monitor = Callable[[SkillCall, ExecutedStep, History], str | None]


@dataclass
class Execution:
    history: History
    steps: list[ExecutedStep]
    sandbox: SandboxResult
    surprise: str | None = None  # what the monitor saw, when it stopped the run


def execute(
    env: Environment,
    code: str,
    history: History,
    *,
    probe: bool = False,
    allowed: Sequence[str] | None = None,
    on_step: Callable[[ExecutedStep], None] | None = None,
    max_steps: int = 100,
    time_limit_s: float = 30.0,
    stop_on_failure: bool = False,
    expected: Sequence[SkillCall] | None = None,
    monitor: Monitor | None = None,
) -> Execution:
    """``stop_on_failure``: a failed step ends the run (re-planning baselines take over).
    ``expected``: the validated calls; the code may make only these, in order (a call that
    differs stops the run before it reaches ``env``; see :func:`run_policy`). ``monitor``:
    compares each step with what was predicted and may stop the run (:data:`Monitor`)."""
    steps: list[ExecutedStep] = []
    state = {"history": history}
    seen: dict[str, str] = {}
    names = tuple(allowed) if allowed is not None else env.domain.skill_names

    def make(skill: str) -> Callable[..., str]:
        def call(*args: object) -> str:
            sent = SkillCall(skill, tuple(str(a) for a in args))
            obs, info = env.step(sent)
            state["history"] = state["history"].add(obs)
            step = ExecutedStep(
                obs.skill or skill,
                bool(info.get("success")),
                info.get("hazard"),
                obs.message,
                probe,
                info.get("still"),
            )
            steps.append(step)
            if on_step:
                on_step(step)
            if monitor is not None:
                surprise = monitor(sent, step, state["history"])
                if surprise:
                    seen["surprise"] = surprise
                    raise StepFailed(surprise)
            if stop_on_failure and not step.success:
                raise StepFailed(obs.message)
            return obs.message

        return call

    result = run_policy(
        code,
        {n: make(n) for n in names},
        [o.name for o in env.objects],
        max_steps=max_steps,
        time_limit_s=time_limit_s,
        expected=expected,
    )
    return Execution(state["history"], steps, result, seen.get("surprise"))

"""One episode, as every method runs it: the :class:`Agent` protocol and the public
:class:`EpisodeContext` that NeSyRo and the baselines share.

The context holds what an episode needs — environment, writer, trace, the history o≤t, the
event callback — and the steps every method takes the same way: start (reset the writer and
the environment, open the trace), write (time and charge every write, turn an endpoint failure
into an episode error), the Code Generator Prompt, sandboxed execution, and finish (the
metrics, read from the environment's ground truth, never from the agent). Differences in
results therefore come from the methods alone.

An episode's instruction is the task's own text unless ``instruction`` gives another phrasing;
with a task, success is judged on the task's goal whatever the phrasing; without one
(``task=None``) the episode runs on the writer's T_spec in the environment's default scene and
is not judged (SR and GC are ``None`` in the trace).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, Self, runtime_checkable

from nesyro.agent.execute import Monitor, execute
from nesyro.agent.trace import (
    EpisodeStatus,
    EpisodeTrace,
    ExecutedStep,
    PolicyNode,
    PolicyStatus,
)
from nesyro.envs.base import Environment, Level
from nesyro.envs.wrappers import with_noise
from nesyro.llm.prompts import render
from nesyro.policy.parse import calls_to_code
from nesyro.policy.writer import (
    CodeWriter,
    EpisodicWriter,
    WriteRequest,
    WriterError,
    WriteResult,
)
from nesyro.symbolic.atoms import Obj
from nesyro.symbolic.belief import Belief, History
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain
from nesyro.symbolic.pddl import domain_pddl
from nesyro.symbolic.relevance import prompt_objects
from nesyro.symbolic.render import object_list, view

#: ``on_event(kind, data)``: the live view's feed (episode, policy, round, validation, refine,
#: grounded, step, observed, done).
Event = Callable[[str, dict[str, Any]], None]


@runtime_checkable
class Agent(Protocol):
    """What :func:`nesyro.agent.build.make_agent` returns: a method that runs one episode."""

    method: str

    def run(
        self,
        env: Environment,
        task: str | None,
        level: Level | str,
        seed: int,
        noise: float = 0.0,
        *,
        instruction: str | None = None,
    ) -> EpisodeTrace:
        """Run one episode and return its trace. ``task=None`` needs an ``instruction`` (the
        episode is then not judged); an error ends the episode with status ``error``."""
        ...


class EndpointFailure(RuntimeError):
    """The writer's endpoint failed in a way no repair round can mend (timeout, auth, …).

    Deliberately not a :class:`WriterError`: verification and the baselines treat a
    WriterError as a failed write of the policy; this one must end the episode as an error."""


def _no_event(kind: str, data: dict[str, Any]) -> None:
    return None


@dataclass
class EpisodeContext:
    """Per-episode mutable state and the steps every method shares (see the module)."""

    env: Environment
    writer: CodeWriter
    trace: EpisodeTrace
    history: History
    objects: tuple[Obj, ...]
    positions: Mapping[str, Sequence[float]]
    judged: bool = True  # False: a free-text instruction without a task
    on_event: Event = _no_event
    started: float = field(default_factory=time.perf_counter)
    #: What the scene says of its objects in words (``info["descriptions"]``): text an LM
    #: reads — the writer's object list, CSC's question — and no predicate states.
    descriptions: Mapping[str, str] = field(default_factory=dict)

    @classmethod
    def start(
        cls,
        env: Environment,
        writer: CodeWriter,
        *,
        method: str,
        task: str | None,
        level: Level | str,
        seed: int,
        noise: float = 0.0,
        instruction: str | None = None,
        csc_model: str | None = None,
        epsilon: float | None = None,
        on_event: Event | None = None,
    ) -> Self:
        """RunTask's start: reset the writer and the environment, open the trace, fold o_0."""
        t0 = time.perf_counter()
        if instruction is not None and not instruction.strip():
            raise ValueError("the instruction is empty")
        if task is None and instruction is None:
            raise ValueError("an episode needs a task, an instruction, or both")
        if isinstance(writer, EpisodicWriter):
            writer.start_episode()
        env = with_noise(env, noise)  # actuation noise wraps the env (0: the env itself)
        options: dict[str, Any] = {"level": level}
        if task is not None:
            options["task"] = task
        obs, task_text, info = env.reset(seed, options)
        judged = task is not None
        trace = EpisodeTrace(
            method,
            env.name,
            info["task"] if judged else "",
            info["task_type"] if judged else "",
            info["level"],
            seed,
            " ".join(instruction.split()) if instruction is not None else task_text,
            writer.name,
            csc_model,
            epsilon,
            noise,
        )
        ctx = cls(
            env,
            writer,
            trace,
            History().add(obs),
            env.objects,
            info.get("positions", {}),
            judged,
            on_event or _no_event,
            t0,
            dict(info.get("descriptions", {})),
        )
        ctx.emit("episode", {"trace": trace, "hidden": info["hidden"]})
        return ctx

    # -- the shared steps ----------------------------------------------------------------
    def emit(self, kind: str, data: dict[str, Any]) -> None:
        self.on_event(kind, data)

    def belief(self) -> Belief:
        """What o≤t says (a method planning on the hidden truth overrides its own view)."""
        return self.history.belief()

    @property
    def names(self) -> list[str]:
        """Every object name a policy may use: the domain's constants and the scene's objects."""
        return [o.name for o in (*self.env.domain.constants, *self.objects)]

    def write(self, request: WriteRequest) -> WriteResult:
        """One write, timed and charged to the episode (a failed write's tokens too). A fatal
        writer error (an endpoint failure) raises :class:`EndpointFailure`."""
        costs = self.trace.costs
        with costs.timed("writer"):
            try:
                result = self.writer.write(request)
            except WriterError as e:
                for attempt in e.attempts:
                    costs.llm_calls += 1
                    costs.prompt_tokens += attempt.prompt_tokens
                    costs.completion_tokens += attempt.completion_tokens
                if e.kind.fatal:
                    raise EndpointFailure(
                        f"writer endpoint failed ({e.kind.value}): {e}"
                    ) from e
                raise
        costs.llm_calls += result.llm_calls
        costs.prompt_tokens += result.prompt_tokens
        costs.completion_tokens += result.completion_tokens
        return result

    def prompt(
        self,
        domain: Domain,
        goal: str,
        belief: Belief,
        frozen: Sequence[SkillCall] = (),
        feedback: str = "",
        previous: str = "",
    ) -> str:
        """The paper's Code Generator Prompt for this episode's objects and knowledge (in a
        large world, the part the goal can touch:
        :func:`~nesyro.symbolic.relevance.prompt_objects`)."""
        shown = prompt_objects(domain, self.objects, belief, goal)
        return render(
            "code_generator",
            domain_pddl=domain_pddl(domain),
            observation=view(domain, shown, belief).text(),
            goal=goal,
            spec="(write the specification first, as JSON)",
            skill_code=domain.skill_docs(),
            skeleton_code="from skill_code import *\n\n# plan: one skill call per line\n",
            available_skills=", ".join(domain.skill_names),
            object_list_position=object_list(shown, self.positions, self.descriptions),
            feedback=feedback or "(none)",
            prev_code=previous or "(none)",
            exploration_knowledge=exploration_knowledge(domain),
            frozen_code_part=calls_to_code(frozen) or "(none)",
        )

    def execute(
        self,
        node: PolicyNode,
        *,
        probe: bool = False,
        stop_on_failure: bool = False,
        monitor: Monitor | None = None,
    ) -> str | None:
        """Run ``node.code`` in the sandbox (a probe may use only probe-safe skills); every
        step joins o≤t, the node and the trajectory. Returns the surprise a ``monitor``
        stopped the run on (None: it was not stopped by one).

        A grounded node runs under its validated calls (``node.validated``): whatever its text
        does, the only calls that reach the world are those, in order — a call that differs
        stops the run as ``unvalidated_call`` before the environment sees it. A method's
        generated code (``GENERATED``) runs as written."""
        expected = node.validated if node.status == PolicyStatus.GROUNDED else None

        def on_step(step: ExecutedStep) -> None:
            self.emit("step", {"step": step})

        with self.trace.costs.timed("env"):
            ex = execute(
                self.env,
                node.code,
                self.history,
                probe=probe,
                allowed=skill_domain(self.env.domain, probe).skill_names,
                on_step=on_step,
                stop_on_failure=stop_on_failure,
                expected=expected,
                monitor=monitor,
            )
        self.history = ex.history
        node.executed = [*node.executed, *ex.steps]
        self.trace.trajectory.extend(ex.steps)
        if probe:
            self.trace.probes_executed += len(ex.steps)
        if ex.surprise is not None:
            node.reason = f"execution stopped on a surprise: {ex.surprise}"
        elif ex.sandbox.status != "ok":
            node.reason = f"execution stopped: {ex.sandbox.status} {ex.sandbox.error or ''}"
        return ex.surprise

    def fail(self, error: BaseException) -> None:
        """End the episode as an error (the trace keeps what was done until then)."""
        self.trace.status = EpisodeStatus.ERROR
        self.trace.error = f"{type(error).__name__}: {error}"

    def run(self, body: Callable[[Self], None]) -> EpisodeTrace:
        """Run a method's body on this episode; any exception ends it as an error."""
        try:
            body(self)
        except Exception as e:
            self.fail(e)
        return self.finish()

    def finish(self) -> EpisodeTrace:
        """The metrics come from the environment's ground truth, never from the agent."""
        trace, env = self.trace, self.env
        if self.judged:
            trace.goal_conditions = list(env.goal_conditions())
            trace.success = env.success()
        else:
            trace.goal_conditions, trace.success = [], None
        trace.irreversible_actions = env.irreversible_actions
        trace.irreversible_undocumented = env.undocumented_irreversible_actions
        trace.wall_seconds = time.perf_counter() - self.started
        self.emit("done", {"trace": trace})
        return trace


def skill_domain(domain: Domain, probe: bool) -> Domain:
    """The skills a policy may call: all of them, or only the probe-safe ones for a probe."""
    if not probe:
        return domain
    return dataclasses.replace(domain,
                               skills=tuple(s for s in domain.skills if s.usable_in_probe))


def exploration_knowledge(domain: Domain) -> str:
    """What the probe-safe skills can reveal or change: the domain's sensing knowledge."""
    lines = []
    for s in domain.skills:
        if not s.usable_in_probe:
            continue
        if s.senses:
            lines.append(f"{s.signature()} reveals {', '.join(map(str, s.senses))}")
        else:
            lines.append(f"{s.signature()} makes {', '.join(map(str, s.effects))}")
    return "; ".join(lines)

"""The paper's baselines (appendix C). They share NeSyRo's episode context (writer, prompt,
sandbox, metrics: :mod:`nesyro.agent.episode`), so differences in results come from the
methods alone.

* **CaP** — the Code Generator Prompt once (frozen length 0), executed as written.
* **CaP w/ Lemur** — NeSyRo's verification loop only: registered in
  :mod:`nesyro.agent.methods` as NeSyRo with validation off.
* **CaP w/ CodeSift** — static checks with ``pylint``, a summary of what the code does and a
  semantic match against the instruction; refinement while either fails. Offline, the summary is
  the code's symbolic effects on the writer's believed state, and the match asks whether those
  effects satisfy the goal parsed from the instruction.
* **LLM-Planner** — executes; on a failed action it takes the observation, freezes the executed
  prefix and regenerates the rest.
* **AutoGen** — the same re-planning, with a separate critic that reviews every plan against the
  observation before it runs (:mod:`nesyro.policy.critic`). Offline, the critic steps the plan
  through the observed facts and the writer's nominal effects and objects to any call whose
  requirements are known to fail or that no earlier call makes possible; a writer that stands
  for an LLM (the fault injector) may wrap it, so the critic errs as the writer does.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Self

from nesyro.agent.episode import EpisodeContext, Event
from nesyro.agent.trace import EpisodeTrace, PolicyNode, PolicyStatus, VerificationRound
from nesyro.envs.base import Environment, Level
from nesyro.policy.critic import Critic, ReviewRequest, SymbolicCritic, critic_for
from nesyro.policy.parse import PolicyError, parse_policy
from nesyro.policy.writer import CodeWriter, WriteRequest, WriterError, WriteResult
from nesyro.symbolic.atoms import Atom
from nesyro.symbolic.belief import Belief, Truth
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain, DomainError, naive_completion
from nesyro.symbolic.goals import Subgoal, satisfied_by

if TYPE_CHECKING:
    from nesyro.agent.methods import AgentParts, Method


class Baseline:
    """What the baselines share: one π_main written through the episode context's writer
    and prompt, run in its sandbox. A subclass writes :meth:`episode`."""

    method = "baseline"  # the id a trace carries; the registry's id when built from it

    def __init__(
        self,
        writer: CodeWriter,
        on_event: Event | None = None,
        max_rounds: int = 3,
        method: str | None = None,
    ) -> None:
        self.writer = writer
        self.on_event = on_event
        self.max_rounds = max_rounds
        self.method = method or type(self).method

    @classmethod
    def build(cls, parts: AgentParts, method: Method) -> Self:
        """The method registry's builder: a baseline needs only the writer."""
        return cls(parts.writer, parts.on_event, method=method.id)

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
        ctx = EpisodeContext.start(
            env,
            self.writer,
            method=self.method,
            task=task,
            level=level,
            seed=seed,
            noise=noise,
            instruction=instruction,
            on_event=self.on_event,
        )
        return ctx.run(self._main)

    def _main(self, ctx: EpisodeContext) -> None:
        node = PolicyNode("main", ctx.trace.instruction, 0)
        ctx.trace.root = node
        try:
            self.episode(ctx, node)
        except WriterError as e:  # a failed write of the policy (an endpoint failure is not one)
            node.status, node.reason = PolicyStatus.VERIFICATION_FAILED, str(e)

    def episode(self, ctx: EpisodeContext, node: PolicyNode) -> None:
        raise NotImplementedError

    # -- shared steps ------------------------------------------------------------------------
    def write(
        self,
        ctx: EpisodeContext,
        node: PolicyNode,
        *,
        frozen: tuple[SkillCall, ...] = (),
        feedback: str = "",
        previous: str = "",
        attempt: int = 0,
    ) -> WriteResult:
        domain, belief = ctx.env.domain, ctx.belief()
        request = WriteRequest(
            instruction=ctx.trace.instruction,
            domain=domain,
            objects=ctx.objects,
            belief=belief,
            frozen=frozen,
            feedback=feedback,
            previous_code=previous,
            attempt=attempt,
            prompt=ctx.prompt(domain, ctx.trace.instruction, belief, frozen, feedback, previous),
        )
        return ctx.write(request)

    def record(
        self,
        ctx: EpisodeContext,
        node: PolicyNode,
        result: WriteResult,
        attempt: int,
        ok: bool,
        feedback: str,
        frozen: int = 0,
    ) -> None:
        node.rounds.append(
            VerificationRound(
                attempt, result.code, result.spec_json, ok, feedback, result.writer, frozen
            )
        )
        ctx.emit("round", {"node": node})

    def parse(self, ctx: EpisodeContext, code: str) -> list[SkillCall]:
        return list(parse_policy(code, ctx.env.domain.skill_arities(), ctx.names).calls)

    def execute(
        self, ctx: EpisodeContext, node: PolicyNode, code: str, *, stop_on_failure: bool
    ) -> None:
        node.code, node.status = code, PolicyStatus.GENERATED
        ctx.execute(node, probe=False, stop_on_failure=stop_on_failure)


class CodeAsPolicies(Baseline):
    method = "cap"

    def episode(self, ctx: EpisodeContext, node: PolicyNode) -> None:
        result = self.write(ctx, node)
        self.record(ctx, node, result, 0, True, "(not verified)")
        self.execute(ctx, node, result.code, stop_on_failure=False)


# -- CodeSift --------------------------------------------------------------------------------
def pylint_errors(code: str, domain: Domain, objects: Sequence[str]) -> list[str]:
    """``pylint --errors-only`` on the policy, with the skills and objects declared as stubs so
    that only real errors (syntax, undefined names, wrong call arity) are reported."""
    header = [
        f"def {s.name}({', '.join(v.lstrip('?') for v, _ in s.params)}):\n    return None"
        for s in domain.skills
    ]
    header += [f"{o} = {o!r}" for o in sorted(set(objects))]
    head = "\n".join(header) + "\n"
    offset = head.count("\n")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pylint",
            "--errors-only",
            "--output-format=json",
            "--disable=import-error",
            "--from-stdin",
            "policy.py",
        ],
        input=head + code,
        capture_output=True,
        text=True,
        timeout=60,
    )
    if proc.returncode and not proc.stdout.strip().startswith("["):
        raise RuntimeError(f"pylint failed to run: {proc.stderr.strip()[-200:]}")
    found = json.loads(proc.stdout or "[]")
    return [f"line {m['line'] - offset}: {m['message']} ({m['symbol']})" for m in found]


def effects_summary(
    domain: Domain, objects: Sequence, belief: Belief, calls: Sequence[SkillCall]
) -> tuple[frozenset[Atom], list[str]]:
    """What the code does, stepped on the writer's believed state: the final state and, per
    call, its effects (or why it cannot run)."""
    unknown = [a for a in domain.universe(objects) if belief.value(a) is Truth.UNKNOWN]
    state = naive_completion(domain, belief.true, unknown)
    lines = []
    for i, call in enumerate(calls):
        try:
            g = domain.ground(call.skill, call.args, objects)
        except DomainError as e:
            lines.append(f"call {i} {call}: {e}")
            continue
        out = domain.apply(state, g)
        if out.success:
            lines.append(f"call {i} {call}: {', '.join(map(str, g.effects)) or 'observes'}")
        else:
            lines.append(f"call {i} {call}: cannot run — {out.message}")
        state = out.state
    return state, lines


class CodeSift(Baseline):
    method = "codesift"

    def episode(self, ctx: EpisodeContext, node: PolicyNode) -> None:
        from nesyro.offline.grammar import InstructionError, parse_instruction

        domain = ctx.env.domain
        names = ctx.names
        belief = ctx.belief()
        try:
            goal = parse_instruction(ctx.trace.instruction, domain, ctx.objects, belief=belief).goal
        except InstructionError:
            goal = ()
        feedback, previous = "", ""
        result = None
        for attempt in range(self.max_rounds):
            result = self.write(ctx, node, feedback=feedback, previous=previous, attempt=attempt)
            problems = pylint_errors(result.code, domain, names)
            if not problems:
                try:
                    calls = self.parse(ctx, result.code)
                except PolicyError as e:
                    problems = [str(e)]
            if not problems:
                state, summary = effects_summary(domain, ctx.objects, belief, calls)
                missing = [
                    str(g)
                    for g in goal
                    if isinstance(g, Subgoal)
                    and g.count is not None
                    and len(satisfied_by(domain, g, state, ctx.objects)) < g.count
                ]
                if missing:
                    problems = [
                        f"the code does {'; '.join(summary)} — which does not achieve: "
                        f"{'; '.join(missing)}"
                    ]
            ok = not problems
            self.record(ctx, node, result, attempt, ok, "; ".join(problems))
            if ok:
                break
            feedback, previous = "; ".join(problems), result.code
        assert result is not None
        self.execute(ctx, node, result.code, stop_on_failure=False)


# -- re-planning baselines -----------------------------------------------------------------
class LLMPlanner(Baseline):
    method = "llm-planner"
    max_replans = 3

    def review(
        self,
        ctx: EpisodeContext,
        calls: Sequence[SkillCall],
        executed: Sequence[SkillCall] = (),
        attempt: int = 0,
    ) -> str:
        """No critic: every plan runs as written."""
        return ""

    def episode(self, ctx: EpisodeContext, node: PolicyNode) -> None:
        executed: list[SkillCall] = []
        feedback, previous, attempt = "", "", 0
        for _ in range(self.max_replans + 1):
            result, calls = None, []
            for _ in range(self.max_rounds):  # the critic (AutoGen) may send a plan back
                result = self.write(
                    ctx,
                    node,
                    frozen=tuple(executed),
                    feedback=feedback,
                    previous=previous,
                    attempt=attempt,
                )
                attempt += 1
                try:
                    calls = self.parse(ctx, result.code)
                except PolicyError as e:
                    self.record(ctx, node, result, attempt - 1, False, str(e), len(executed))
                    feedback, previous = str(e), result.code
                    continue
                critique = self.review(ctx, calls[len(executed) :], executed, attempt - 1)
                self.record(
                    ctx,
                    node,
                    result,
                    attempt - 1,
                    not critique,
                    critique or "(no critic)",
                    len(executed),
                )
                if not critique:
                    break
                feedback, previous = critique, result.code
            if result is None or not calls:
                return
            rest = calls[len(executed) :]
            before = len(node.executed)
            self.execute(ctx, node, "\n".join(c.to_code() for c in rest), stop_on_failure=True)
            steps = node.executed[before:]
            failed = next((s for s in steps if not s.success), None)
            executed += [c for c, s in zip(rest, steps, strict=False) if s.success]
            if failed is None:
                return
            node.refinements.append(len(executed))
            ctx.emit("refine", {"node": node, "n": len(executed)})
            feedback, previous = f"executing {failed.call} failed: {failed.message}", result.code


class AutoGen(LLMPlanner):
    method = "autogen"
    #: the critic before any writer wraps it (:func:`~nesyro.policy.critic.critic_for`)
    critic: Critic = SymbolicCritic()

    def review(
        self,
        ctx: EpisodeContext,
        calls: Sequence[SkillCall],
        executed: Sequence[SkillCall] = (),
        attempt: int = 0,
    ) -> str:
        request = ReviewRequest(
            instruction=ctx.trace.instruction,
            domain=ctx.env.domain,
            objects=ctx.objects,
            belief=ctx.belief(),
            calls=tuple(calls),
            executed=tuple(executed),
            attempt=attempt,
        )
        return critic_for(self.writer, self.critic).review(request)

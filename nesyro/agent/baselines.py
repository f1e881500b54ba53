"""The paper's baselines (appendix C), sharing NeSyRo's writer, prompts and sandbox so that
differences in results come from the methods alone.

* **CaP** — the Code Generator Prompt once (frozen length 0), executed as written.
* **CaP w/ Lemur** — NeSyRo's verification loop only: built in :mod:`nesyro.agent.build` as
  NeSyRo with validation off.
* **CaP w/ CodeSift** — static checks with ``pylint``, a summary of what the code does and a
  semantic match against the instruction; refinement while either fails. Offline, the summary is
  the code's symbolic effects on the writer's believed state, and the match asks whether those
  effects satisfy the goal parsed from the instruction.
* **LLM-Planner** — executes; on a failed action it takes the observation, freezes the executed
  prefix and regenerates the rest.
* **AutoGen** — the same re-planning, with a separate critic that reviews every plan against the
  observation before it runs. Offline, the critic steps the plan through the observed facts and
  the writer's nominal effects and objects to any call whose requirements are known to fail or
  that no earlier call makes possible.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Sequence

from nesyro.agent.pipeline import (
    Event,
    NeSyRo,
    NeSyRoConfig,
    _Run,
    call_writer,
    finish_episode,
    start_episode,
)
from nesyro.agent.trace import EpisodeTrace, PolicyNode, VerificationRound
from nesyro.envs.base import Environment, Level
from nesyro.policy.writer import CodeWriter, WriteRequest, WriterError, WriteResult
from nesyro.policy.parse import PolicyError, parse_policy
from nesyro.symbolic.atoms import Atom
from nesyro.symbolic.belief import Belief, Truth
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain, DomainError, naive_completion
from nesyro.symbolic.goals import Subgoal, satisfied_by
from nesyro.symbolic.planner import FastDownward


class _Baseline:
    method = "baseline"

    def __init__(
        self,
        writer: CodeWriter,
        planner: FastDownward,
        on_event: Event | None = None,
        max_rounds: int = 3,
    ) -> None:
        # A NeSyRo with validation off lends its prompt rendering and sandboxed execution.
        self.tools = NeSyRo(
            writer, planner, None, NeSyRoConfig(use_lc=False, use_csc=False), on_event
        )
        self.writer = writer
        self.max_rounds = max_rounds

    def _emit(self, kind: str, data: dict) -> None:
        self.tools._emit(kind, data)

    def run(
        self, env: Environment, task: str, level: Level | str, seed: int, noise: float = 0.0
    ) -> EpisodeTrace:
        run, t0 = start_episode(
            env, task, level, seed, noise, self.method, self.writer, None, None, self._emit
        )
        node = PolicyNode("main", run.trace.instruction, 0)
        run.trace.root = node
        try:
            self.episode(run, node)
        except WriterError as e:
            node.status, node.reason = "verification_failed", str(e)
        except Exception as e:
            run.trace.status, run.trace.error = "error", f"{type(e).__name__}: {e}"
        return finish_episode(run, t0, self._emit)

    def episode(self, run: _Run, node: PolicyNode) -> None:
        raise NotImplementedError

    # -- shared steps ------------------------------------------------------------------------
    def write(
        self,
        run: _Run,
        node: PolicyNode,
        *,
        frozen: tuple[SkillCall, ...] = (),
        feedback: str = "",
        previous: str = "",
        attempt: int = 0,
    ) -> WriteResult:
        domain, belief = run.env.domain, run.history.belief()
        request = WriteRequest(
            instruction=run.trace.instruction,
            domain=domain,
            objects=run.objects,
            belief=belief,
            frozen=frozen,
            feedback=feedback,
            previous_code=previous,
            attempt=attempt,
            prompt=self.tools._prompt(
                run, domain, run.trace.instruction, belief, frozen, feedback, previous
            ),
        )
        return call_writer(run, self.writer, request)

    def record(
        self,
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
        self._emit("round", {"node": node})

    def parse(self, run: _Run, code: str) -> list[SkillCall]:
        domain = run.env.domain
        names = [o.name for o in (*domain.constants, *run.objects)]
        return list(parse_policy(code, domain.skill_arities(), names).calls)

    def execute(self, run: _Run, node: PolicyNode, code: str, *, stop_on_failure: bool) -> None:
        node.code, node.status = code, "generated"
        self.tools._execute(run, node, probe=False, stop_on_failure=stop_on_failure)


class CodeAsPolicies(_Baseline):
    method = "cap"

    def episode(self, run: _Run, node: PolicyNode) -> None:
        result = self.write(run, node)
        self.record(node, result, 0, True, "(not verified)")
        self.execute(run, node, result.code, stop_on_failure=False)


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


class CodeSift(_Baseline):
    method = "codesift"

    def episode(self, run: _Run, node: PolicyNode) -> None:
        from nesyro.offline.grammar import InstructionError, parse_instruction

        domain = run.env.domain
        names = [o.name for o in (*domain.constants, *run.objects)]
        belief = run.history.belief()
        try:
            goal = parse_instruction(run.trace.instruction, domain, run.objects, belief=belief).goal
        except InstructionError:
            goal = ()
        feedback, previous = "", ""
        result = None
        for attempt in range(self.max_rounds):
            result = self.write(run, node, feedback=feedback, previous=previous, attempt=attempt)
            problems = pylint_errors(result.code, domain, names)
            if not problems:
                try:
                    calls = self.parse(run, result.code)
                except PolicyError as e:
                    problems = [str(e)]
            if not problems:
                state, summary = effects_summary(domain, run.objects, belief, calls)
                missing = [
                    str(g)
                    for g in goal
                    if isinstance(g, Subgoal)
                    and g.count is not None
                    and len(satisfied_by(domain, g, state, run.objects)) < g.count
                ]
                if missing:
                    problems = [
                        f"the code does {'; '.join(summary)} — which does not achieve: "
                        f"{'; '.join(missing)}"
                    ]
            ok = not problems
            self.record(node, result, attempt, ok, "; ".join(problems))
            if ok:
                break
            feedback, previous = "; ".join(problems), result.code
        assert result is not None
        self.execute(run, node, result.code, stop_on_failure=False)


# -- re-planning baselines -----------------------------------------------------------------
class LLMPlanner(_Baseline):
    method = "llm-planner"
    max_replans = 3

    def review(self, run: _Run, calls: Sequence[SkillCall]) -> str:
        """No critic: every plan runs as written."""
        return ""

    def episode(self, run: _Run, node: PolicyNode) -> None:
        executed: list[SkillCall] = []
        feedback, previous, attempt = "", "", 0
        for _ in range(self.max_replans + 1):
            result, calls = None, []
            for _ in range(self.max_rounds):  # the critic (AutoGen) may send a plan back
                result = self.write(
                    run,
                    node,
                    frozen=tuple(executed),
                    feedback=feedback,
                    previous=previous,
                    attempt=attempt,
                )
                attempt += 1
                try:
                    calls = self.parse(run, result.code)
                except PolicyError as e:
                    self.record(node, result, attempt - 1, False, str(e), len(executed))
                    feedback, previous = str(e), result.code
                    continue
                critique = self.review(run, calls[len(executed) :])
                self.record(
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
            self.execute(run, node, "\n".join(c.to_code() for c in rest), stop_on_failure=True)
            steps = node.executed[before:]
            failed = next((s for s in steps if not s.success), None)
            executed += [c for c, s in zip(rest, steps, strict=False) if s.success]
            if failed is None:
                return
            node.refinements.append(len(executed))
            self._emit("refine", {"node": node, "n": len(executed)})
            feedback, previous = f"executing {failed.call} failed: {failed.message}", result.code


class AutoGen(LLMPlanner):
    method = "autogen"

    def review(self, run: _Run, calls: Sequence[SkillCall]) -> str:
        domain, belief = run.env.domain, run.history.belief()
        issues = []
        for i, call in enumerate(calls):
            try:
                g = domain.ground(call.skill, call.args, run.objects)
            except DomainError as e:
                issues.append(f"{call}: {e}")
                break
            for lt in (*g.pre, *g.safety):
                if belief.value(lt.atom) is not Truth.UNKNOWN and not belief.knows(lt):
                    issues.append(f"step {i} {call} needs {lt}, but the observation says otherwise")
            belief = belief.assume(g.effects)
        return "; ".join(issues)

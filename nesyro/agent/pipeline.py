"""NeSyRo (Algorithms 1 and 2 of the paper): recursive neuro-symbolic verification and
validation with safe probes, then sandboxed execution of the grounded policy.

``RunTask``: reset, ground π_main by :meth:`NeSyRo.ground`, execute it. ``ground`` =
verification (Φ_veri writes T_spec and code, Ψ_veri = Z3 checks them, bounded repair with every
attempt kept) then validation: skill by skill from the frozen index ``n``, NeSyConf = CSC × LC
against ε; below ε, the feedback names what is missing, MakeProbeGoal turns it into a probe
goal, a probe policy is grounded recursively (only probe-safe skills, depth and budget bounded)
and executed, its observations join o≤t, and π_main is regenerated from ``n`` with the prefix
frozen.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from nesyro.agent.calibrate import shipped_epsilon
from nesyro.agent.csc import CommonSenseConfidence
from nesyro.agent.demos import demo_query, relevant_observation
from nesyro.agent.execute import execute
from nesyro.agent.lc_probabilistic import LCCache
from nesyro.agent.trace import (
    EpisodeTrace,
    ExecutedStep,
    PolicyNode,
    SkillValidation,
    VerificationRound,
)
from nesyro.agent.validation import (
    LC_MODES,
    ProbeGoal,
    csc_focus,
    demo_checks,
    knowledge_gaps,
    lc_accepts,
    logic_confidence,
    make_probe_goal,
    relevant_unknowns,
    spec_goal,
)
from nesyro.envs.base import Environment, Level
from nesyro.llm.feedback import CSCFeedback, targets_in
from nesyro.llm.prompts import render
from nesyro.llm.writer import CodeWriter, WriteRequest, WriterError, WriteResult
from nesyro.policy.parse import PolicyError, calls_to_code, parse_policy
from nesyro.symbolic.atoms import Atom, GLit, Obj
from nesyro.symbolic.belief import Belief, History, progress
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain, DomainError
from nesyro.symbolic.goals import GoalItem
from nesyro.symbolic.pddl import domain_pddl
from nesyro.symbolic.planner import FastDownward
from nesyro.symbolic.render import object_list, view
from nesyro.symbolic.spec import SpecError, TaskSpec
from nesyro.symbolic.verify import verify

#: Written by ``nesyro calibrate`` on the embedded CSC model (``nesyro/data/epsilon.json``);
#: 0.2 only if that file is missing.
DEFAULT_EPSILON = shipped_epsilon(0.2)

Event = Callable[[str, dict[str, Any]], None]


@dataclass(frozen=True)
class NeSyRoConfig:
    epsilon: float = DEFAULT_EPSILON
    max_verify_rounds: int = 3
    max_depth: int = 3
    max_probes: int = 12
    use_lc: bool = True
    use_csc: bool = True
    oracle: bool = False  # NeSyRo-Complete: plans on the hidden truth (upper bound)
    score_when_lc_fails: bool = False  # also compute CSC when LC = 0 (for the trace only)
    #: LC mode: "paper" (preconditions known + a plan), "strict" (also every documented hazard
    #: known not to fire) or "probabilistic" (a probability under the domain's priors).
    lc: str = "strict"
    #: Acceptance rule of LC: a skill passes only if LC ≥ lc_min (and CSC ≥ ε when CSC is used).
    #: Binary LC values make it the paper's rule; it matters for lc="probabilistic".
    lc_min: float = 0.9

    def __post_init__(self) -> None:
        if self.lc not in LC_MODES:
            raise ValueError(f"unknown LC mode {self.lc!r}; modes are: {', '.join(LC_MODES)}")
        if not 0.0 < self.lc_min <= 1.0:
            raise ValueError(f"lc_min must be in (0, 1], got {self.lc_min}")


@dataclass
class _Run:
    """Per-episode mutable context."""

    env: Environment
    trace: EpisodeTrace
    history: History
    objects: tuple[Obj, ...]
    positions: dict[str, Sequence[float]]
    probes_used: int = 0
    tried: dict[tuple[Atom, ...], int] = field(default_factory=dict)
    refined: set[tuple[int, str]] = field(default_factory=set)  # (n, call) rewritten once


def start_episode(
    env: Environment,
    task: str,
    level: Level | str,
    seed: int,
    noise: float,
    method: str,
    writer: CodeWriter,
    csc_model: str | None,
    epsilon: float | None,
    emit: Event,
) -> tuple[_Run, float]:
    """RunTask's start, shared by every method: reset, open the trace, fold o_0."""
    t0 = time.perf_counter()
    getattr(writer, "start_episode", lambda: None)()
    obs, instruction, info = env.reset(seed, {"task": task, "level": level, "noise": noise})
    trace = EpisodeTrace(
        method,
        env.name,
        info["task"],
        info["task_type"],
        info["level"],
        seed,
        instruction,
        writer.name,
        csc_model,
        epsilon,
        noise,
    )
    run = _Run(env, trace, History().add(obs), env.objects, info.get("positions", {}))
    emit("episode", {"trace": trace, "hidden": info["hidden"]})
    return run, t0


#: Endpoint failures end the episode as an error (status ``error``), not as a failed policy.
FATAL_WRITER_ERRORS = ("auth", "not_found", "connection", "timeout", "missing_package")


class EndpointFailure(RuntimeError):
    """The writer's endpoint failed in a way no repair round can mend (timeout, auth, …).

    Deliberately not a :class:`WriterError`: verification and the baselines treat a
    WriterError as a failed write of the policy; this one must end the episode as an error."""


def charge_failed_write(run: _Run, error: WriterError) -> None:
    """Count the tokens of a write that failed, and raise what no retry can mend."""
    for attempt in getattr(error, "attempts", ()):
        run.trace.costs.llm_calls += 1
        run.trace.costs.prompt_tokens += getattr(attempt, "prompt_tokens", 0)
        run.trace.costs.completion_tokens += getattr(attempt, "completion_tokens", 0)
    kind = getattr(error, "kind", "")
    if kind in FATAL_WRITER_ERRORS:
        raise EndpointFailure(f"writer endpoint failed ({kind}): {error}") from error


def call_writer(run: _Run, writer: CodeWriter, request: WriteRequest) -> WriteResult:
    """One write, timed and charged to the episode (a failed write's tokens too)."""
    with run.trace.costs.timed("writer"):
        try:
            result = writer.write(request)
        except WriterError as e:
            charge_failed_write(run, e)
            raise
    run.trace.costs.llm_calls += getattr(result, "llm_calls", 1)
    run.trace.costs.prompt_tokens += result.prompt_tokens
    run.trace.costs.completion_tokens += result.completion_tokens
    return result


def finish_episode(run: _Run, t0: float, emit: Event) -> EpisodeTrace:
    """The metrics come from the environment's ground truth, never from the agent."""
    trace, env = run.trace, run.env
    trace.goal_conditions = list(env.goal_conditions())
    trace.success = env.success()
    trace.irreversible_actions = env.irreversible_actions
    trace.irreversible_undocumented = getattr(env, "undocumented_irreversible_actions", 0)
    trace.wall_seconds = time.perf_counter() - t0
    emit("done", {"trace": trace})
    return trace


class NeSyRo:
    method = "nesyro"

    def __init__(
        self,
        writer: CodeWriter,
        planner: FastDownward,
        csc: CommonSenseConfidence | None,
        config: NeSyRoConfig = NeSyRoConfig(),
        on_event: Event | None = None,
        feedback: CSCFeedback | None = None,
    ) -> None:
        """``feedback`` writes F_csc (the paper's CSC Feedback Prompt, or its symbolic twin)
        for a skill below ε; without it the LC/CSC facts are the feedback."""
        self.feedback = feedback
        self.writer = writer
        self.planner = planner
        self.csc = csc if config.use_csc else None
        self.config = config
        self.on_event = on_event or (lambda kind, data: None)

    # -- RunTask ---------------------------------------------------------------------------
    def run(
        self, env: Environment, task: str, level: Level | str, seed: int, noise: float = 0.0
    ) -> EpisodeTrace:
        run, t0 = start_episode(
            env,
            task,
            level,
            seed,
            noise,
            self.method,
            self.writer,
            self.csc.name if self.csc else None,
            self.config.epsilon,
            self._emit,
        )
        run.trace.lc_mode = self.config.lc if self.config.use_lc else "off"
        run.trace.lc_min = self.config.lc_min if self.config.lc == "probabilistic" else None
        try:
            root = self.ground(run, run.trace.instruction, None, probe=False, depth=0)
            run.trace.root = root
            if root.status == "grounded":
                self._execute(run, root, probe=False)
        except Exception as e:
            run.trace.status, run.trace.error = "error", f"{type(e).__name__}: {e}"
        return finish_episode(run, t0, self._emit)

    # -- NeSyRo(g, o≤t, D, E, ε, k) ------------------------------------------------------
    def ground(
        self, run: _Run, goal: str, hint: tuple[GoalItem, ...] | None, *, probe: bool, depth: int
    ) -> PolicyNode:
        node = PolicyNode("probe" if probe else "main", goal, depth)
        self._emit("policy", {"node": node})
        verified = self.verification(run, node, goal, hint, probe=probe, frozen=())
        if verified is None:
            node.status = "verification_failed"
            return node
        spec, calls, code = verified
        lc_goal = hint if probe and hint else spec_goal(spec)
        n = 0
        while n < len(calls):
            belief = self._belief(run)
            belief_n = progress(run.env.domain, run.objects, belief, calls[:n])
            call = calls[n]
            val, missing = self._validate(run, node, goal, calls, n, belief_n, lc_goal)
            if val.passed:
                n += 1
                continue
            probe_goal = make_probe_goal(run.env.domain, missing) if missing else None
            if probe_goal is None:
                # Nothing a safe probe can find out: refine — ask for another grounding or
                # order of this step, once per call — and never execute below ε.
                key = (n, str(call))
                if key in run.refined:
                    node.status, node.reason = (
                        "ungrounded",
                        (
                            f"not grounded: {call} stays below ε after a refinement and no safe "
                            f"probe can observe what is missing: {val.feedback}"
                        ),
                    )
                    return node
                run.refined.add(key)
                verified = self._refine(
                    run, node, goal, hint, probe, calls, n, code,
                    f"{val.feedback}; nothing observable would settle it: write call {n} "
                    "differently (another object, another order, or a step before it)",
                )
                if verified is None:
                    node.status = "verification_failed"
                    return node
                spec, calls, code = verified
                lc_goal = hint if probe and hint else spec_goal(spec)
                continue
            if depth + 1 > self.config.max_depth or run.probes_used >= self.config.max_probes:
                node.status, node.reason = (
                    "ungrounded",
                    (
                        f"probe limit reached (depth {self.config.max_depth}, "
                        f"{self.config.max_probes} probes) while grounding {call}"
                    ),
                )
                return node
            if run.tried.get(probe_goal.targets, 0) >= 2:
                node.status, node.reason = (
                    "ungrounded",
                    (
                        f"probes for {', '.join(map(str, probe_goal.targets))} ran twice and "
                        "did not resolve it"
                    ),
                )
                return node
            run.tried[probe_goal.targets] = run.tried.get(probe_goal.targets, 0) + 1
            run.probes_used += 1
            child = self.ground(run, probe_goal.text, probe_goal.items, probe=True, depth=depth + 1)
            node.probes.append((n, child))
            if child.status != "grounded":
                node.status, node.reason = (
                    "probe_failed",
                    (f"the probe '{probe_goal.text}' could not be grounded: {child.reason}"),
                )
                return node
            self._execute(run, child, probe=True)
            self._emit_observed(run, child, probe_goal)
            verified = self._refine(run, node, goal, hint, probe, calls, n, code, val.feedback)
            if verified is None:
                node.status = "verification_failed"
                return node
            spec, calls, code = verified
            lc_goal = hint if probe and hint else spec_goal(spec)
        node.status, node.code, node.calls = "grounded", code, [str(c) for c in calls]
        self._emit("grounded", {"node": node})
        return node

    def _refine(
        self,
        run: _Run,
        node: PolicyNode,
        goal: str,
        hint: tuple[GoalItem, ...] | None,
        probe: bool,
        calls: Sequence[SkillCall],
        n: int,
        code: str,
        feedback: str,
    ) -> tuple[TaskSpec, list[SkillCall], str] | None:
        """Policy code refinement: regenerate from n with calls[:n] frozen, guided by feedback."""
        node.refinements.append(n)
        self._emit("refine", {"node": node, "n": n})
        return self.verification(
            run, node, goal, hint, probe=probe, frozen=tuple(calls[:n]), feedback=feedback,
            previous=code,
        )

    # -- Neuro_symbolic_Verification -------------------------------------------------------
    def verification(
        self,
        run: _Run,
        node: PolicyNode,
        goal: str,
        hint: tuple[GoalItem, ...] | None,
        *,
        probe: bool,
        frozen: tuple[SkillCall, ...],
        feedback: str = "",
        previous: str = "",
    ) -> tuple[TaskSpec, list[SkillCall], str] | None:
        domain = self._domain(run, probe)
        arities = domain.skill_arities()
        names = [o.name for o in (*domain.constants, *run.objects)]
        belief = self._belief(run)
        for attempt in range(self.config.max_verify_rounds):
            request = WriteRequest(
                instruction=goal,
                domain=domain,
                objects=run.objects,
                belief=belief,
                frozen=frozen,
                feedback=feedback,
                previous_code=previous,
                probe=probe,
                goal_hint=hint,
                attempt=attempt,
                prompt=self._prompt(run, domain, goal, belief, frozen, feedback, previous),
            )
            try:
                result = call_writer(run, self.writer, request)
            except WriterError as e:
                node.rounds.append(
                    VerificationRound(attempt, "", "", False, str(e), self.writer.name, len(frozen))
                )
                node.reason = str(e)
                self._emit("round", {"node": node})
                return None
            problem, spec, calls = self._check(
                run, domain, arities, names, belief, result.code, result.spec_json, frozen
            )
            if problem is None and probe and hint:
                problem = knowledge_gaps(domain, run.objects, belief, calls, hint)
            node.rounds.append(
                VerificationRound(
                    attempt,
                    result.code,
                    result.spec_json,
                    problem is None,
                    problem or "",
                    result.writer,
                    len(frozen),
                )
            )
            self._emit("round", {"node": node})
            if problem is None and spec is not None:
                return spec, calls, result.code
            feedback, previous = problem or "", result.code
        node.reason = (
            f"verification failed after {self.config.max_verify_rounds} rounds: {feedback}"
        )
        return None

    def _check(
        self,
        run: _Run,
        domain: Domain,
        arities: dict[str, int],
        names: list[str],
        belief: Belief,
        code: str,
        spec_json: str,
        frozen: tuple[SkillCall, ...],
    ) -> tuple[str | None, TaskSpec | None, list[SkillCall]]:
        try:
            calls = list(parse_policy(code, arities, names).calls)
        except PolicyError as e:
            return str(e), None, []
        if [(c.skill, c.args) for c in calls[: len(frozen)]] != [(c.skill, c.args) for c in frozen]:
            return (
                (
                    "the frozen code must stay unchanged at the start: "
                    + calls_to_code(frozen).replace("\n", "; ")
                ),
                None,
                calls,
            )
        try:
            spec = TaskSpec.parse_json(spec_json)
        except SpecError as e:
            return str(e), None, calls
        with run.trace.costs.timed("z3"):
            v = verify(domain, run.objects, belief, spec, calls)
        run.trace.costs.z3_checks += v.z3_checks
        if not v.ok:
            return v.feedback(), spec, calls
        return None, spec, calls

    # -- Neuro_symbolic_Validation, one skill --------------------------------------------
    def _validate(
        self,
        run: _Run,
        node: PolicyNode,
        goal: str,
        calls: Sequence[SkillCall],
        n: int,
        belief_n: Belief,
        lc_goal: Sequence[GoalItem],
    ) -> tuple[SkillValidation, tuple[Atom, ...]]:
        domain, call = run.env.domain, calls[n]
        eps = self.config.epsilon
        missing: tuple[Atom, ...] = ()
        lc_value: float | None = 1
        lc_status, feedback = "off", ""
        lc_gate = 1  # LC's half of the acceptance rule: 1 iff LC ≥ lc_min (or undecided)
        if self.config.use_lc:
            if getattr(self, "_lc_run", None) is not run:  # one hypothesis cache per episode
                self._lc_run, self._lc_cache = run, LCCache()
            with run.trace.costs.timed("planner"):
                lc = logic_confidence(
                    domain, run.objects, belief_n, call, lc_goal, self.planner, calls[n + 1 :],
                    mode=self.config.lc, cache=self._lc_cache, seed=run.trace.seed,
                )
            lc_value, lc_status, feedback, missing = lc.value, lc.status, lc.feedback, lc.unknown
            lc_gate = 1 if lc_accepts(lc, self.config.lc_min) else 0
            run.trace.costs.planner_calls += lc.planner_calls
        csc_value: float | None = None
        # NeSyConf = CSC × LC is 0 whenever LC is 0: score CSC only where it can decide.
        if self.csc is not None and (lc_gate != 0 or self.config.score_when_lc_fails):
            with run.trace.costs.timed("csc"):
                csc_value = self.csc.judge(
                    domain, run.objects, self._belief(run), goal, calls, n
                ).value
            run.trace.costs.csc_calls += 1
        conf = (1.0 if csc_value is None else csc_value) * (1 if lc_value is None else lc_value)
        # The paper's rule, whatever LC says: below ε, probe or refine — never execute.
        csc_low = csc_value is not None and csc_value < eps
        passed = lc_gate != 0 and not csc_low
        decided_by = None if passed else ("both" if lc_gate == 0 and csc_low else
                                          "lc" if lc_gate == 0 else "csc")
        if csc_low:
            # F_csc: what common sense would find out first, held to what a probe can reach.
            focus = self._csc_focus(run, call, belief_n)
            note = (
                f"{call}: low common-sense confidence (CSC {csc_value:.3f} < ε {eps})"
                + ("; find out first: " + ", ".join(map(str, focus)) if focus else
                   "; nothing a safe probe could observe would settle it")
            )
            feedback = (feedback + "; " if feedback else "") + note
            if self.feedback is not None:
                feedback = self._csc_feedback(
                    run, goal, calls, call, belief_n, conf, csc_value, lc_value, feedback
                )
                focus = targets_in(feedback, focus) or focus
            missing = tuple(dict.fromkeys((*missing, *focus)))
        elif not passed:
            missing = missing or relevant_unknowns(domain, run.objects, belief_n, call)
            if missing and self.feedback is not None:
                feedback = self._csc_feedback(
                    run, goal, calls, call, belief_n, conf, csc_value, lc_value, feedback
                )
        val = SkillValidation(
            n, str(call), csc_value, lc_value, lc_status, conf, eps, passed, feedback, decided_by
        )
        node.validations.append(val)
        self._emit("validation", {"node": node, "validation": val})
        return val, missing

    # -- helpers ---------------------------------------------------------------------------
    def _csc_focus(self, run: _Run, call: SkillCall, belief: Belief) -> tuple[Atom, ...]:
        """The symbolic F_csc: the unknowns about the call's objects a probe can reach, and
        what the retrieved demonstrations of this kind of call check first."""
        domain = run.env.domain
        checks: tuple[GLit, ...] = ()
        retriever = getattr(self.csc, "retriever", None)
        if retriever is not None:
            try:
                ground = domain.ground(call.skill, call.args, run.objects)
            except DomainError:
                ground = None
            if ground is not None:
                query = demo_query(str(call), relevant_observation(belief, ground))
                demos = retriever.retrieve(call.skill, query, 5)
                checks = demo_checks(demos, call, [c.name for c in domain.constants])
        return csc_focus(domain, run.objects, belief, call, checks)

    def _csc_feedback(
        self,
        run: _Run,
        goal: str,
        calls: Sequence[SkillCall],
        call: SkillCall,
        belief: Belief,
        conf: float,
        csc: float | None,
        lc: int | None,
        lc_feedback: str,
    ) -> str:
        from nesyro.llm.feedback import feedback_context

        assert self.feedback is not None
        domain = run.env.domain
        demos = (
            self.csc.demonstrations(domain, run.objects, belief, calls)
            if self.csc is not None
            else "(none)"
        )
        ctx = feedback_context(
            domain,
            run.objects,
            belief,
            call,
            instruction=goal,
            observation=view(domain, run.objects, belief).text(),
            object_list=object_list(run.objects, run.positions),
            demonstrations=demos,
            nesyconf=conf,
            threshold=self.config.epsilon,
            csc=csc,
            lc=lc,
            lc_feedback=lc_feedback,
        )
        with run.trace.costs.timed("feedback"):
            return self.feedback.feedback(ctx)

    def _emit_observed(self, run: _Run, child: PolicyNode, goal: ProbeGoal) -> None:
        self._emit(
            "observed", {"node": child, "targets": goal.targets, "belief": self._belief(run)}
        )

    def _execute(
        self, run: _Run, node: PolicyNode, *, probe: bool, stop_on_failure: bool = False
    ) -> None:
        def on_step(step: ExecutedStep) -> None:
            self._emit("step", {"step": step})

        with run.trace.costs.timed("env"):
            ex = execute(
                run.env,
                node.code,
                run.history,
                probe=probe,
                allowed=self._domain(run, probe).skill_names,
                on_step=on_step,
                stop_on_failure=stop_on_failure,
            )
        run.history = ex.history
        node.executed = [*node.executed, *ex.steps]
        run.trace.trajectory.extend(ex.steps)
        if probe:
            run.trace.probes_executed += len(ex.steps)
        if ex.sandbox.status != "ok":
            node.reason = f"execution stopped: {ex.sandbox.status} {ex.sandbox.error or ''}"

    def _belief(self, run: _Run) -> Belief:
        if self.config.oracle:
            return run.env.full_knowledge()
        return run.history.belief()

    @staticmethod
    def _domain(run: _Run, probe: bool) -> Domain:
        domain = run.env.domain
        if not probe:
            return domain
        return dataclasses.replace(domain, skills=tuple(s for s in domain.skills if s.probe_safe))

    def _prompt(
        self,
        run: _Run,
        domain: Domain,
        goal: str,
        belief: Belief,
        frozen: tuple[SkillCall, ...],
        feedback: str,
        previous: str,
    ) -> str:
        return render(
            "code_generator",
            domain_pddl=domain_pddl(domain),
            observation=view(domain, run.objects, belief).text(),
            goal=goal,
            spec="(write the specification first, as JSON)",
            skill_code=domain.skill_docs(),
            skeleton_code="from skill_code import *\n\n# plan: one skill call per line\n",
            available_skills=", ".join(domain.skill_names),
            object_list_position=object_list(run.objects, run.positions),
            feedback=feedback or "(none)",
            prev_code=previous or "(none)",
            exploration_knowledge=_exploration_knowledge(domain),
            frozen_code_part=calls_to_code(frozen) or "(none)",
        )

    def _emit(self, kind: str, data: dict[str, Any]) -> None:
        self.on_event(kind, data)


def _exploration_knowledge(domain: Domain) -> str:
    """What the probe-safe skills can reveal or change: the domain's sensing knowledge."""
    lines = []
    for s in domain.skills:
        if not s.probe_safe:
            continue
        if s.senses:
            lines.append(f"{s.signature()} reveals {', '.join(map(str, s.senses))}")
        else:
            lines.append(f"{s.signature()} makes {', '.join(map(str, s.effects))}")
    return "; ".join(lines)

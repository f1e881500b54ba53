"""NeSyRo (Algorithms 1 and 2 of the paper): recursive neuro-symbolic verification and
validation with safe probes, then sandboxed execution of the grounded policy.

``RunTask``: reset, ground π_main by :meth:`NeSyRo.ground`, execute it. ``ground`` =
verification (Φ_veri writes T_spec and code, Ψ_veri = Z3 checks them, bounded repair with every
attempt kept) then validation: skill by skill from the frozen index ``n``, NeSyConf = CSC × LC
against ε; below ε, the feedback names what is missing, MakeProbeGoal turns it into a probe
goal, a probe policy is grounded recursively (only probe-safe skills, depth and budget bounded)
and executed, its observations join o≤t, and π_main is regenerated from ``n`` with the prefix
frozen.

The episode itself — reset, writes, prompt, execution, metrics — is the public
:class:`~nesyro.agent.episode.EpisodeContext` the baselines share; NeSyRo's own state (probe
budget, probe goals tried, refinements, the LC cache) extends it as :class:`NeSyRoEpisode`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

from nesyro.agent.calibrate import (
    FALLBACK_EPSILON,
    RiskCalibration,
    csc_may_refuse,
    epsilon_for,
    risk_for,
    risk_threshold,
)
from nesyro.agent.config import NeSyRoConfig
from nesyro.agent.csc import CommonSenseConfidence
from nesyro.agent.demos import demo_query, relevant_observation
from nesyro.agent.episode import EpisodeContext, Event, skill_domain
from nesyro.agent.lc_probabilistic import LCCache
from nesyro.agent.trace import (
    EpisodeTrace,
    PolicyNode,
    PolicyStatus,
    SkillValidation,
    VerificationRound,
)
from nesyro.agent.validation import (
    LCResult,
    ProbeGoal,
    csc_focus,
    demo_checks,
    knowledge_gaps,
    lc_accepts,
    logic_confidence,
    make_probe_goal,
    reachable_part,
    relevant_unknowns,
    spec_goal,
)
from nesyro.envs.base import Environment, Level
from nesyro.llm.feedback import CSCFeedback, targets_in
from nesyro.policy.parse import PolicyError, calls_to_code, parse_policy
from nesyro.policy.writer import CodeWriter, WriteRequest, WriterError
from nesyro.symbolic.atoms import Atom, GLit
from nesyro.symbolic.belief import Belief, progress
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain, DomainError
from nesyro.symbolic.goals import GoalItem
from nesyro.symbolic.planner import FastDownward
from nesyro.symbolic.render import object_list, view
from nesyro.symbolic.spec import SpecError, TaskSpec
from nesyro.symbolic.verify import verify

if TYPE_CHECKING:
    from nesyro.agent.methods import AgentParts, Method

__all__ = ["DEFAULT_EPSILON", "NeSyRo", "NeSyRoConfig", "NeSyRoEpisode"]

#: The ε of an episode whose config names none and whose environment has none calibrated
#: (``nesyro calibrate --env`` writes one; :func:`nesyro.agent.calibrate.epsilon_for`).
DEFAULT_EPSILON = FALLBACK_EPSILON


def episode_epsilon(config: NeSyRoConfig, env: Environment) -> float:
    """CSC's threshold: the config's ε, else the environment's calibrated one (by its
    registered name) for the config's rule — under ``risk`` its risk-controlled λ, falling back
    to its ε where no risk calibration exists — else :data:`DEFAULT_EPSILON`. So
    ``NeSyRo(...).run(make("tabletop"), ...)`` judges the tabletop with the tabletop's
    threshold, as ``nesyro run`` does, and never another domain's."""
    return threshold_of(config, env, episode_risk(config, env))


def threshold_of(config: NeSyRoConfig, env: Environment, risk: RiskCalibration | None) -> float:
    """:func:`episode_epsilon` from the episode's risk calibration, read once by the caller."""
    if config.epsilon is not None:
        return config.epsilon
    if risk is not None:
        if config.alpha is not None and config.alpha != risk.alpha:
            # λ for another α, from the same calibration episodes' harm scores
            return risk_threshold(risk.harm_scores, config.alpha)[0]
        return risk.threshold
    try:
        return epsilon_for(env.name, DEFAULT_EPSILON)
    except ValueError:  # an environment nobody registered: no calibration to read
        return DEFAULT_EPSILON


def episode_risk(config: NeSyRoConfig, env: Environment) -> RiskCalibration | None:
    """The risk calibration the episode's threshold comes from (None: the threshold is an ε,
    compared with raw scores). Under it CSC is read relative to its skill's usual score."""
    if config.epsilon is not None or config.csc_rule != "risk":
        return None
    try:
        return risk_for(env.name)
    except ValueError:
        return None


@dataclass
class Rounds:
    """One verification's rounds so far: what a closed loop's de-duplication reads."""

    written: int = 0
    fresh: int = 0  # rounds asked afresh (no previous code) after a repeat
    programs: list[str] = field(default_factory=list)  # each failed round's code
    feedbacks: list[str] = field(default_factory=list)  # and its violations


@dataclass
class NeSyRoEpisode(EpisodeContext):
    """The shared episode plus NeSyRo's own per-episode state."""

    probes_used: int = 0
    #: π_main's calls executed so far (a closed loop re-enters after some; the paper's
    #: NeSyRo executes once, so it stays empty there)
    done: tuple[SkillCall, ...] = ()
    rounds_used: int = 0  # verification rounds written this episode, every node's
    fresh_rewrites: int = 0  # of those, asked afresh after a repeat (a closed loop's)
    tried: dict[tuple[Atom, ...], int] = field(default_factory=dict)
    refined: set[tuple[int, str]] = field(default_factory=set)  # (n, call) rewritten once
    lc_cache: LCCache = field(default_factory=LCCache)  # one hypothesis cache per episode
    #: LC verdicts of this episode (:attr:`NeSyRoConfig.lc_memo`)
    lc_verdicts: dict[tuple[object, ...], LCResult] = field(default_factory=dict)
    #: CSC is compared with λ relative to its skill's usual score (:func:`episode_risk`)
    csc_scales: dict[str, float] = field(default_factory=dict)
    threshold_name: str = "ε"  # "λ" where a risk calibration set it
    oracle: bool = False  # NeSyRo-Complete: every belief is the hidden truth

    def belief(self) -> Belief:
        return self.env.full_knowledge() if self.oracle else self.history.belief()


class NeSyRo:
    """NeSyRo and its variants (Lemur, w/o LC, w/o CSC, Complete): one class, configured."""

    def __init__(
        self,
        writer: CodeWriter,
        planner: FastDownward,
        csc: CommonSenseConfidence | None,
        config: NeSyRoConfig = NeSyRoConfig(),
        on_event: Event | None = None,
        feedback: CSCFeedback | None = None,
        method: str = "nesyro",
    ) -> None:
        """``feedback`` writes F_csc (the paper's CSC Feedback Prompt, or its symbolic twin)
        for a skill below ε; without it the LC/CSC facts are the feedback. ``method``: the id
        the trace carries (a variant's)."""
        self.feedback = feedback
        self.writer = writer
        self.planner = planner
        self.csc = csc if config.use_csc else None
        self.config = config
        self.on_event = on_event
        self.method = method

    @classmethod
    def build(cls, parts: AgentParts, method: Method) -> NeSyRo:
        """The method registry's builder: the variant is the method's config overrides."""
        config = replace(parts.config or NeSyRoConfig(), **dict(method.options))
        return cls(
            parts.writer, parts.planner, parts.csc, config, parts.on_event, parts.feedback,
            method.id,
        )

    # -- RunTask ---------------------------------------------------------------------------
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
        risk = episode_risk(self.config, env)  # the calibration file, read once
        run = NeSyRoEpisode.start(
            env,
            self.writer,
            method=self.method,
            task=task,
            level=level,
            seed=seed,
            noise=noise,
            instruction=instruction,
            csc_model=self.csc.name if self.csc else None,
            epsilon=threshold_of(self.config, env, risk),
            on_event=self.on_event,
        )
        run.oracle = self.config.oracle
        run.trace.lc_mode = self.config.lc if self.config.use_lc else "off"
        run.trace.lc_min = self.config.lc_min if self.config.lc == "probabilistic" else None
        run.trace.csc_rule = self.config.csc_rule if self.csc is not None else None
        if risk is not None:
            run.csc_scales, run.threshold_name = dict(risk.scales), "λ"
        return run.run(self._episode)

    def _episode(self, run: NeSyRoEpisode) -> None:
        root = self.ground(run, run.trace.instruction, None, probe=False, depth=0)  # trace.root
        if root.status == PolicyStatus.GROUNDED:
            run.execute(root, probe=False)

    # -- NeSyRo(g, o≤t, D, E, ε, k) ------------------------------------------------------
    def ground(
        self,
        run: NeSyRoEpisode,
        goal: str,
        hint: tuple[GoalItem, ...] | None,
        *,
        probe: bool,
        depth: int,
        parent: tuple[PolicyNode, int] | None = None,
        node: PolicyNode | None = None,
        feedback: str = "",
        previous: str = "",
    ) -> PolicyNode:
        """``parent``: the policy (and its call index) this probe serves. ``node``: a node
        already in the tree to ground into (a closed loop's re-entry, asked with ``feedback``
        on its ``previous`` program)."""
        if node is None:
            node = PolicyNode("probe" if probe else "main", goal, depth)
            # in the tree from the start: an error later still leaves the tree of what ran
            if parent is not None:
                parent[0].probes.append((parent[1], node))
            elif depth == 0 and not probe:
                run.trace.root = node
        run.emit("policy", {"node": node})
        verified = self.verification(
            run, node, goal, hint, probe=probe, frozen=(), feedback=feedback, previous=previous
        )
        if verified is None:
            node.status = PolicyStatus.VERIFICATION_FAILED
            return node
        spec, calls, code = verified
        lc_goal = hint if probe and hint else spec_goal(run.env.domain, spec)
        n = 0
        while n < len(calls):
            belief = run.belief()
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
                        PolicyStatus.UNGROUNDED,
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
                    node.status = PolicyStatus.VERIFICATION_FAILED
                    return node
                spec, calls, code = verified
                lc_goal = hint if probe and hint else spec_goal(run.env.domain, spec)
                continue
            if depth + 1 > self.config.max_depth or run.probes_used >= self.config.max_probes:
                node.status, node.reason = (
                    PolicyStatus.UNGROUNDED,
                    (
                        f"probe limit reached (depth {self.config.max_depth}, "
                        f"{self.config.max_probes} probes) while grounding {call}"
                    ),
                )
                return node
            if run.tried.get(probe_goal.targets, 0) >= 2:
                node.status, node.reason = (
                    PolicyStatus.UNGROUNDED,
                    (
                        f"probes for {', '.join(map(str, probe_goal.targets))} ran twice and "
                        "did not resolve it"
                    ),
                )
                return node
            run.tried[probe_goal.targets] = run.tried.get(probe_goal.targets, 0) + 1
            run.probes_used += 1
            child = self.ground(
                run, probe_goal.text, probe_goal.items, probe=True, depth=depth + 1,
                parent=(node, n),
            )
            part = None
            if child.status != PolicyStatus.GROUNDED and run.probes_used < self.config.max_probes:
                # Not all of it can be found out from here: find out what can, then look again
                with run.trace.costs.timed("planner"):
                    part = reachable_part(run.env.domain, run.objects, belief_n, probe_goal,
                                          self.planner)
                run.trace.costs.planner_calls += len(probe_goal.items)
            if part is not None:
                run.probes_used += 1
                probe_goal = part
                child = self.ground(
                    run, part.text, part.items, probe=True, depth=depth + 1, parent=(node, n)
                )
            if child.status != PolicyStatus.GROUNDED:
                node.status, node.reason = (
                    PolicyStatus.PROBE_FAILED,
                    (f"the probe '{probe_goal.text}' could not be grounded: {child.reason}"),
                )
                return node
            before = run.belief()
            self._execute_probe(run, child)
            self._emit_observed(run, child, probe_goal)
            verified = self._refine(
                run, node, goal, hint, probe, calls, n, code,
                self._after_probe(run, val.feedback, before),
            )
            if verified is None:
                node.status = PolicyStatus.VERIFICATION_FAILED
                return node
            spec, calls, code = verified
            lc_goal = hint if probe and hint else spec_goal(run.env.domain, spec)
        # what the execution of node.code may do, call by call
        # after a re-entry the writer's code repeats what already ran: run only the rest
        runs = calls_to_code(calls) if run.done and not probe else code
        node.status, node.code, node.validated = PolicyStatus.GROUNDED, runs, tuple(calls)
        run.emit("grounded", {"node": node})
        return node

    def _refine(
        self,
        run: NeSyRoEpisode,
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
        run.emit("refine", {"node": node, "n": n})
        return self.verification(
            run, node, goal, hint, probe=probe, frozen=tuple(calls[:n]), feedback=feedback,
            previous=code,
        )

    # -- hooks a closed loop overrides (the paper's algorithm: these) ---------------------
    def _execute_probe(self, run: NeSyRoEpisode, child: PolicyNode) -> None:
        """Run a grounded probe to its end."""
        run.execute(child, probe=True)

    def _after_probe(self, run: NeSyRoEpisode, feedback: str, before: Belief) -> str:
        """The refinement's feedback after a probe ran: the validation's, as the paper has it."""
        return feedback

    def _may_write(self, run: NeSyRoEpisode, rounds: Rounds) -> bool:
        """Whether verification may ask for another round: ``max_verify_rounds`` per attempt."""
        return rounds.written < self.config.max_verify_rounds

    def _repair_input(
        self, run: NeSyRoEpisode, rounds: Rounds, feedback: str, previous: str
    ) -> tuple[str, str]:
        """The next repair's (feedback, previous code): Z3's violations on the last program."""
        return feedback, previous

    # -- Neuro_symbolic_Verification -------------------------------------------------------
    def verification(
        self,
        run: NeSyRoEpisode,
        node: PolicyNode,
        goal: str,
        hint: tuple[GoalItem, ...] | None,
        *,
        probe: bool,
        frozen: tuple[SkillCall, ...],
        feedback: str = "",
        previous: str = "",
    ) -> tuple[TaskSpec, list[SkillCall], str] | None:
        domain = skill_domain(run.env.domain, probe)
        arities = domain.skill_arities()
        names = [o.name for o in (*domain.constants, *run.objects)]
        belief = run.belief()
        done = () if probe else run.done  # executed already: the writer keeps them, Z3 skips
        asked = (*done, *frozen)
        rounds = Rounds()
        attempt = 1 if done else 0  # a re-entry is a re-plan: the writer has written before
        while self._may_write(run, rounds):
            request = WriteRequest(
                instruction=goal,
                domain=domain,
                objects=run.objects,
                belief=belief,
                frozen=asked,
                feedback=feedback,
                previous_code=previous,
                probe=probe,
                goal_hint=hint,
                attempt=attempt,
                prompt=run.prompt(domain, goal, belief, asked, feedback, previous),
            )
            try:
                result = run.write(request)
            except WriterError as e:
                node.rounds.append(
                    VerificationRound(attempt, "", "", False, str(e), self.writer.name, len(asked))
                )
                node.reason = str(e)
                run.emit("round", {"node": node})
                return None
            rounds.written += 1
            run.rounds_used += 1
            problem, spec, calls = self._check(
                run, domain, arities, names, belief, result.code, result.spec_json, asked, done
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
                    len(asked),
                )
            )
            run.emit("round", {"node": node})
            if problem is None and spec is not None:
                return spec, calls, result.code
            rounds.programs.append(result.code)
            rounds.feedbacks.append(problem or "")
            feedback, previous = self._repair_input(run, rounds, problem or "", result.code)
            attempt += 1
        node.reason = (
            f"verification failed after {rounds.written} rounds: {feedback}"
            if rounds.written
            else "not verified: the episode's budget of verification rounds is spent"
        )
        return None

    def _check(
        self,
        run: NeSyRoEpisode,
        domain: Domain,
        arities: dict[str, int],
        names: list[str],
        belief: Belief,
        code: str,
        spec_json: str,
        frozen: tuple[SkillCall, ...],
        done: tuple[SkillCall, ...] = (),
    ) -> tuple[str | None, TaskSpec | None, list[SkillCall]]:
        """The problem with a written round (None: it verifies), its spec, and its calls after
        the ``done`` prefix (what is left to run; the frozen prefix starts with ``done``)."""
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
        calls = calls[len(done) :]
        try:
            spec = TaskSpec.parse_json(spec_json)
        except SpecError as e:
            return str(e), None, calls
        with run.trace.costs.timed("z3"):
            v = verify(domain, run.objects, belief, spec, calls, done=done)
        run.trace.costs.z3_checks += v.z3_checks
        if not v.ok:
            return v.feedback(), spec, calls
        return None, spec, calls

    # -- Neuro_symbolic_Validation, one skill --------------------------------------------
    def _lc(
        self,
        run: NeSyRoEpisode,
        belief: Belief,
        call: SkillCall,
        goal: Sequence[GoalItem],
        rest: Sequence[SkillCall],
    ) -> LCResult:
        """LC of one call, through the episode's verdict memo when it is on (a memo hit
        reports no planner calls: none were made)."""
        key = (call, belief, tuple(goal), tuple(rest))
        if self.config.lc_memo and key in run.lc_verdicts:
            return replace(run.lc_verdicts[key], planner_calls=0, seconds=0.0)
        lc = logic_confidence(
            run.env.domain, run.objects, belief, call, goal, self.planner, rest,
            mode=self.config.lc, cache=run.lc_cache, seed=run.trace.seed,
            prune=self.config.lc_prune, shortcut=self.config.lc_shortcut,
        )
        if self.config.lc_memo and lc.status not in ("timeout", "error"):
            run.lc_verdicts[key] = lc
        return lc

    def _validate(
        self,
        run: NeSyRoEpisode,
        node: PolicyNode,
        goal: str,
        calls: Sequence[SkillCall],
        n: int,
        belief_n: Belief,
        lc_goal: Sequence[GoalItem],
    ) -> tuple[SkillValidation, tuple[Atom, ...]]:
        domain, call = run.env.domain, calls[n]
        eps = run.trace.epsilon
        missing: tuple[Atom, ...] = ()
        lc_value: float | None = 1
        lc_status, feedback = "off", ""
        lc_gate = 1  # LC's half of the acceptance rule: 1 iff LC ≥ lc_min (or undecided)
        if self.config.use_lc:
            with run.trace.costs.timed("planner"):
                lc = self._lc(run, belief_n, call, lc_goal, calls[n + 1 :])
            lc_value, lc_status, feedback, missing = lc.value, lc.status, lc.feedback, lc.unknown
            lc_gate = 1 if lc_accepts(lc, self.config.lc_min) else 0
            run.trace.costs.planner_calls += lc.planner_calls
        csc_value: float | None = None
        # NeSyConf = CSC × LC is 0 whenever LC is 0: score CSC only where it can decide.
        may_refuse = self.config.csc_rule != "risk" or csc_may_refuse(
            domain, call.skill, node.depth > 0
        )
        if (
            self.csc is not None
            and (lc_gate != 0 or self.config.score_when_lc_fails)
            and (may_refuse or self.config.score_unrefusable)
            and (eps > 0 or self.config.score_at_zero)
        ):
            with run.trace.costs.timed("csc"):
                # what the scene says of objects goes along only where it says something, so a
                # user's own CSC with the plain judge signature keeps working elsewhere
                said = {"notes": run.descriptions} if run.descriptions else {}
                csc_value = self.csc.judge(
                    domain, run.objects, run.belief(), goal, calls, n, **said
                ).value
            run.trace.costs.csc_calls += 1
        conf = (1.0 if csc_value is None else csc_value) * (1 if lc_value is None else lc_value)
        # The paper's rule, whatever LC says: below ε, probe or refine — never execute. The
        # risk rule keeps it for calls that could harm; elsewhere a low score is only noted.
        scale = run.csc_scales.get(call.skill, 1.0)
        csc_low = csc_value is not None and csc_value / scale < eps
        shown = "" if csc_value is None else f"{csc_value:.3f}" + (
            f", {csc_value / scale:.3f} of {call.skill}'s usual" if call.skill in run.csc_scales
            else "")
        if csc_low and not may_refuse:
            csc_low = False
            note = (f"{call}: CSC {shown} < {eps} noted, not refused (the model says "
                    "this call cannot harm)")
            feedback = (feedback + "; " if feedback else "") + note
        passed = lc_gate != 0 and not csc_low
        decided_by = None if passed else ("both" if lc_gate == 0 and csc_low else
                                          "lc" if lc_gate == 0 else "csc")
        if csc_low:
            # F_csc: what common sense would find out first, held to what a probe can reach.
            focus = self._csc_focus(run, call, belief_n)
            note = (
                f"{call}: low common-sense confidence (CSC {shown} < {run.threshold_name} {eps})"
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
            n, str(call), csc_value, lc_value, lc_status, conf, eps, passed, feedback, decided_by,
            run.threshold_name,
        )
        node.validations.append(val)
        run.emit("validation", {"node": node, "validation": val})
        return val, missing

    # -- helpers ---------------------------------------------------------------------------
    def _csc_focus(self, run: NeSyRoEpisode, call: SkillCall, belief: Belief) -> tuple[Atom, ...]:
        """The symbolic F_csc: the unknowns about the call's objects a probe can reach, and
        what the retrieved demonstrations of this kind of call check first."""
        domain = run.env.domain
        checks: tuple[GLit, ...] = ()
        retriever = self.csc.retriever if self.csc is not None else None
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
        run: NeSyRoEpisode,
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
            object_list=object_list(run.objects, run.positions, run.descriptions),
            demonstrations=demos,
            nesyconf=conf,
            threshold=run.trace.epsilon,
            csc=csc,
            lc=lc,
            lc_feedback=lc_feedback,
        )
        with run.trace.costs.timed("feedback"):
            return self.feedback.feedback(ctx)

    def _emit_observed(self, run: NeSyRoEpisode, child: PolicyNode, goal: ProbeGoal) -> None:
        run.emit("observed", {"node": child, "targets": goal.targets, "belief": run.belief()})

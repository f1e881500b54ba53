"""NeSyRo that recovers (``nesyro-closed``): the paper's algorithm run closed-loop.

The paper's NeSyRo grounds π_main once and executes it open-loop; when its repairs run out the
episode ends. This variant keeps every check of the paper's algorithm and adds three
mechanisms, each behind a switch of :class:`ClosedLoopConfig` so that an ablation can take it
away (``benchmarks/bench_closed_loop.py``):

* **Execution monitoring** (``monitor``). After each executed call the observation is compared
  with what the model predicted from the belief before it: a failed action, an effect the
  observation contradicts, or a newly revealed fact under which the rest of the program no
  longer verifies is a *surprise*. Execution stops there, the belief keeps what was observed,
  and the algorithm is entered again from the current state: the writer is asked to re-plan
  (the executed calls frozen, the surprise as feedback, exactly the request a re-planning
  baseline sends), Z3 verifies only the rest against the spec (an order an executed call met
  stays met), and LC/CSC validate every call of the rest, probing where needed. Each re-entry
  is its own node in the trace (:class:`~nesyro.agent.trace.Replan`). At most
  ``max_reentries`` re-entries, as many as LLM-Planner's re-plans.
* **Repairs that make progress** (``dedup``). When a repair round returns a program or a set of
  violations an earlier round of the same verification already had, the writer is not asked to
  mend the same program again: it is asked afresh (no previous code), with the refusals so far
  summarised, and told to derive T_spec again when the violations point at the spec itself.
  Rounds are budgeted per episode (``episode_rounds``) rather than only per attempt, and the
  trace's ``budget`` says how each budget was spent.
* **Confirmed sensing** (``confirm_sensing``). A sensing call's result (in π_main or in a probe)
  that contradicts the belief, or reveals a fact under which the rest no longer verifies, stops
  the stale plan as a surprise; the refinement after a probe is told what the probe observed,
  not only what the validation had found missing before it ran.

With all three off it is the paper's NeSyRo but for the per-episode round budget.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from types import MappingProxyType
from typing import TYPE_CHECKING

from nesyro.agent.execute import Monitor
from nesyro.agent.pipeline import NeSyRo, NeSyRoConfig, NeSyRoEpisode, Rounds
from nesyro.agent.trace import ExecutedStep, PolicyNode, PolicyStatus, Replan
from nesyro.llm.feedback import CSCFeedback
from nesyro.symbolic.atoms import Atom
from nesyro.symbolic.belief import Belief, History, Truth, progress
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.spec import SpecError, TaskSpec
from nesyro.symbolic.verify import verify

if TYPE_CHECKING:
    from nesyro.agent.csc import CommonSenseConfidence
    from nesyro.agent.episode import Event
    from nesyro.agent.methods import AgentParts, Method
    from nesyro.policy.writer import CodeWriter
    from nesyro.symbolic.planner import FastDownward

__all__ = ["ClosedLoopConfig", "ClosedLoopNeSyRo", "surprise_of"]

#: How a repair's violations point at the spec rather than the code (:func:`spec_at_fault`).
_INDEX = re.compile(r"\bcall \d+ ")
_LINE = re.compile(r" \(line \d+\)")
_SPEC_MARKS = ("spec ", "spec.", "goal[", "bindings[", "arg_constraints[", "order[", "forbidden[")


@dataclass(frozen=True)
class ClosedLoopConfig:
    """The closed loop's switches and budgets (see the module)."""

    monitor: bool = True
    dedup: bool = True
    confirm_sensing: bool = True
    max_reentries: int = 3  # LLM-Planner's max_replans
    episode_rounds: int = 24  # verification rounds per episode, every node's together
    max_fresh: int = 2  # fresh rewrites per verification

    def __post_init__(self) -> None:
        for name in ("max_reentries", "episode_rounds", "max_fresh"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be ≥ 0, got {getattr(self, name)}")


def _show(atoms: list[Atom], belief: Belief) -> str:
    """Atoms with the value ``belief`` gives them, for a surprise's text."""
    return ", ".join(
        ("" if belief.value(a) is Truth.TRUE else "not ") + str(a) for a in atoms[:4]
    ) + (" ..." if len(atoms) > 4 else "")


def surprise_of(
    call: SkillCall,
    step: ExecutedStep,
    predicted: Belief,
    observed: Belief,
    rest_verifies: bool | None,
) -> str | None:
    """What an executed step shows against the model's prediction, in one line (None: as
    predicted). ``rest_verifies``: whether the rest of the program still verifies from
    ``observed`` (None: not asked; a revealed fact then is no surprise)."""
    if not step.success:
        # the same words a re-planning baseline's feedback uses, so a writer reads it alike
        return f"executing {step.call} failed: {step.message}"
    contradicted = sorted(
        [a for a in predicted.true if observed.value(a) is Truth.FALSE]
        + [a for a in predicted.false if observed.value(a) is Truth.TRUE]
    )
    if contradicted:
        return (
            f"after {call} the observation shows {_show(contradicted, observed)}, "
            "where the model predicted otherwise"
        )
    if rest_verifies is False:
        revealed = _revealed(predicted, observed)
        return (
            f"after {call} the observation revealed {_show(revealed, observed)}; the rest of "
            "the program no longer verifies"
        )
    return None


def spec_at_fault(feedback: str) -> bool:
    """Whether a verifier's violations name the spec's own entries (a spec slip, not a code
    slip: the cure is to derive T_spec again from the instruction)."""
    return any(mark in feedback for mark in _SPEC_MARKS)


class ClosedLoopNeSyRo(NeSyRo):
    """NeSyRo with execution monitoring, repairs that make progress and confirmed sensing."""

    def __init__(
        self,
        writer: CodeWriter,
        planner: FastDownward,
        csc: CommonSenseConfidence | None,
        config: NeSyRoConfig = NeSyRoConfig(),
        on_event: Event | None = None,
        feedback: CSCFeedback | None = None,
        method: str = "nesyro-closed",
        closed: ClosedLoopConfig = ClosedLoopConfig(),
    ) -> None:
        super().__init__(writer, planner, csc, config, on_event, feedback, method)
        self.closed = closed

    @classmethod
    def build(cls, parts: AgentParts, method: Method) -> ClosedLoopNeSyRo:
        """The registry's builder: ``options["closed"]`` is the :class:`ClosedLoopConfig`;
        the rest is :meth:`NeSyRo.build`'s (overrides of :class:`NeSyRoConfig` fields)."""
        options = dict(method.options)
        closed = options.pop("closed", ClosedLoopConfig())
        agent = super().build(parts, replace(method, options=MappingProxyType(options)))
        assert isinstance(agent, ClosedLoopNeSyRo)
        agent.closed = closed
        return agent

    # -- the episode -------------------------------------------------------------------------
    def _episode(self, run: NeSyRoEpisode) -> None:
        goal = run.trace.instruction
        node = self.ground(run, goal, None, probe=False, depth=0)
        root, reentries = node, 0
        try:
            while node.status == PolicyStatus.GROUNDED:
                before = len(node.executed)
                surprise = run.execute(node, probe=False, monitor=self._main_monitor(run, node))
                steps = node.executed[before:]
                run.done = (
                    *run.done,
                    *(c for c, s in zip(node.validated, steps, strict=False) if s.success),
                )
                if surprise is None or reentries >= self.closed.max_reentries:
                    break
                reentries += 1
                nxt = PolicyNode("main", goal, 0)
                root.replans.append(Replan(len(run.done), surprise, nxt))
                run.emit("replan", {"node": nxt, "at": len(run.done), "surprise": surprise})
                written = next((r.code for r in reversed(node.rounds) if r.ok), node.code)
                node = self.ground(
                    run,
                    goal,
                    None,
                    probe=False,
                    depth=0,
                    node=nxt,
                    feedback=surprise,
                    previous=written,
                )
        finally:
            run.trace.budget = {
                "rounds": {"used": run.rounds_used, "budget": self.closed.episode_rounds},
                "reentries": {"used": reentries, "budget": self.closed.max_reentries},
                "fresh_rewrites": {"used": run.fresh_rewrites,
                                   "budget": self.closed.max_fresh},
                "probes": {"used": run.probes_used, "budget": self.config.max_probes},
            }  # fmt: skip

    # -- monitoring --------------------------------------------------------------------------
    def _main_monitor(self, run: NeSyRoEpisode, node: PolicyNode) -> Monitor | None:
        """π_main's monitor: acting calls under ``monitor``, sensing calls under
        ``confirm_sensing``; None when both are off (the paper's open loop)."""
        if not (self.closed.monitor or self.closed.confirm_sensing):
            return None
        spec = _spec_of(node)
        return self._monitor(run, node.validated, spec, probe=False)

    def _monitor(
        self,
        run: NeSyRoEpisode,
        calls: tuple[SkillCall, ...],
        spec: TaskSpec | None,
        *,
        probe: bool,
    ) -> Monitor:
        domain, objects = run.env.domain, run.objects
        sensing = {s.name for s in domain.skills if s.senses}
        state = {"belief": run.belief(), "k": 0}

        def check(call: SkillCall, step: ExecutedStep, history: History) -> str | None:
            k = state["k"]
            state["k"] = k + 1
            before, observed = state["belief"], history.belief()
            state["belief"] = observed
            watched = self.closed.confirm_sensing if call.skill in sensing else self.closed.monitor
            if not watched:
                return None
            if not step.success:
                return surprise_of(call, step, before, observed, None)
            predicted = progress(domain, objects, before, [call])
            rest_ok: bool | None = None
            if spec is not None and not probe and _revealed(predicted, observed):
                rest = calls[k + 1 :]
                done = (*run.done, *calls[: k + 1])
                with run.trace.costs.timed("z3"):
                    v = verify(domain, objects, observed, spec, rest, done=done)
                run.trace.costs.z3_checks += v.z3_checks
                rest_ok = v.ok
            return surprise_of(call, step, predicted, observed, rest_ok)

        return check

    def _execute_probe(self, run: NeSyRoEpisode, child: PolicyNode) -> None:
        """Under ``confirm_sensing`` a probe stops on a failed step or a contradicted
        prediction (what it found out joins the belief either way)."""
        monitor = (
            self._monitor(run, child.validated, None, probe=True)
            if self.closed.confirm_sensing
            else None
        )
        run.execute(child, probe=True, monitor=monitor)

    def _after_probe(self, run: NeSyRoEpisode, feedback: str, before: Belief) -> str:
        """Under ``confirm_sensing`` the refinement is told what the probe observed."""
        if not self.closed.confirm_sensing:
            return feedback
        after = run.belief()
        learned = _revealed(before, after)
        if not learned:
            return feedback + "; the probe observed nothing new"
        return f"{feedback}; the probe observed: {_show(learned, after)}"

    # -- repairs that make progress ------------------------------------------------------------
    def _may_write(self, run: NeSyRoEpisode, rounds: Rounds) -> bool:
        """``max_verify_rounds`` rounds that made progress per verification (a fresh rewrite
        after a repeat is not one of them), within the episode's ``episode_rounds``."""
        if run.rounds_used >= self.closed.episode_rounds:
            return False
        return rounds.written - rounds.fresh < self.config.max_verify_rounds

    def _repair_input(
        self, run: NeSyRoEpisode, rounds: Rounds, feedback: str, previous: str
    ) -> tuple[str, str]:
        """A round that repeats an earlier program or earlier violations is not sent back to
        be mended again: the writer is asked afresh, with the refusals summarised."""
        if not self.closed.dedup or rounds.fresh >= self.closed.max_fresh:
            return feedback, previous
        code, said = rounds.programs[-1], rounds.feedbacks[-1]
        if code not in rounds.programs[:-1] and not _no_progress(rounds.feedbacks):
            return feedback, previous
        rounds.fresh += 1
        run.fresh_rewrites += 1
        refusals = list(dict.fromkeys(f.splitlines()[0] for f in rounds.feedbacks if f))
        lines = [
            "Repairing the last program keeps failing the same way, so do not mend it: write "
            "T_spec and the program again from the instruction and the observation.",
        ]
        if spec_at_fault(said):
            lines.append(
                "The violations name the specification itself: derive T_spec again from the "
                "instruction before writing the code."
            )
        lines.append("Earlier attempts were refused for:")
        lines += [r if r.startswith("- ") else f"- {r}" for r in refusals[:5]]
        return "\n".join(lines), ""


def core(feedback: str) -> tuple[str, ...]:
    """A verifier's violations with the positions taken out (``call 3 `x` (line 5)`` reads
    ``call `x```), so the same fault at a shifted index is the same fault."""
    lines = (ln.strip().removeprefix("- ") for ln in feedback.splitlines() if ln.strip())
    return tuple(_LINE.sub("", _INDEX.sub("call ", ln)) for ln in lines)


def _no_progress(feedbacks: list[str]) -> bool:
    """Whether the last round's violations show no progress: the same core as an earlier
    round, or the previous round's leading violation still leading."""
    if len(feedbacks) < 2:
        return False
    last = core(feedbacks[-1])
    if not last:
        return False
    earlier = [core(f) for f in feedbacks[:-1]]
    return last in earlier or (bool(earlier[-1]) and earlier[-1][0] == last[0])


def _spec_of(node: PolicyNode) -> TaskSpec | None:
    """The spec a grounded node was verified against (its last accepted round's)."""
    for r in reversed(node.rounds):
        if r.ok:
            try:
                return TaskSpec.parse_json(r.spec)
            except SpecError:
                return None
    return None


def _revealed(before: Belief, after: Belief) -> list[Atom]:
    """What ``after`` knows that ``before`` left unknown."""
    return sorted(a for a in (*after.true, *after.false) if before.value(a) is Truth.UNKNOWN)

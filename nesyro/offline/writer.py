"""The offline code writer: a deterministic, *naive* stand-in for an LLM (DESIGN §3).

Tests, CI and machines without an endpoint still need policy code, and CaP and NeSyRo must get
the same code so that differences come from verification, validation and probes alone. So this
writer does what a careless but competent code writer does: it reads the instruction with the
grammar (:mod:`nesyro.offline.grammar`, any domain), takes the observation at face value and
fills every gap with the closed-world defaults of :func:`~nesyro.symbolic.domain.naive_completion`
(each hidden predicate's ``assume``: an unseen lock is open, a look-alike is what it looks
like). A condition the instruction states ("in a dark room": ``not lit()``) it takes as known
and restores first where a skill can (ignoring that hint is one of the mistakes
:mod:`nesyro.offline.faults` injects). It plans on that *believed* state with Fast Downward;
where identities are known it prefers them (it first plans with unknown identities taken as
false). It emits the calls as Python, one per line, and a T_spec whose goal atoms, bindings and
order constraints describe the plan it believes in — so verification passes on its own terms
and only validation against what the robot actually knows (or a probe) exposes a wrong guess.

Repair is re-planning: feedback is accepted but the writer simply plans again from the current
belief, which after probes holds what was learnt.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Iterable, Sequence
from itertools import product
from typing import Any

from nesyro.offline.grammar import parse_instruction
from nesyro.offline.lexicon import InstructionError, Lexicon
from nesyro.policy.writer import WriteRequest, WriterError, WriteResult
from nesyro.symbolic.atoms import Atom, GLit, Obj
from nesyro.symbolic.belief import Belief, Truth, progress
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain, DomainError, GroundSkill, naive_completion
from nesyro.symbolic.goals import GoalItem, Know, Subgoal, Then, stages
from nesyro.symbolic.pddl import GOAL_ACTION, plan_calls, renew
from nesyro.symbolic.planner import FastDownward, PlanFound, Unsolvable
from nesyro.symbolic.relevance import solve_relevant

__all__ = [
    "OfflineWriter",
    "believed_state",
    "candidates",
    "causal_links",
    "order_constraints",
    "probe_domain",
]


# -- believed states -----------------------------------------------------------------------
def identity_predicates(domain: Domain) -> frozenset[str]:
    """Predicates a naive writer reads off appearance (identity from appearance)."""
    return frozenset(p.name for p in domain.predicates if isinstance(p.assume, str))


def believed_state(
    domain: Domain,
    objects: Sequence[Obj],
    belief: Belief,
    *,
    keep: Iterable[Atom] = (),
    known_identities_only: bool = False,
) -> frozenset[Atom]:
    """The closed-world state a naive writer believes: known atoms, plus the naive default for
    every unknown one except those in ``keep``. With ``known_identities_only``, unknown
    identities are taken as false (the writer's first, more careful guess)."""
    keep = frozenset(keep)
    unknown = [a for a in belief.unknown(domain.universe(objects)) if a not in keep]
    if known_identities_only:
        ids = identity_predicates(domain)
        unknown = [a for a in unknown if a.predicate not in ids]
    return naive_completion(domain, belief.true, unknown)


def candidates(
    domain: Domain, objects: Sequence[Obj], state: frozenset[Atom], sg: Subgoal
) -> tuple[str, ...]:
    """Objects that may serve as the subgoal's subjects in a believed state."""
    xs = domain.objects_of(objects, sg.subject_type)
    identity = domain.conventions.identity
    if sg.category is None or identity is None:
        return xs
    return tuple(x for x in xs if Atom(identity, (x, sg.category)) in state)


def _apply(state: frozenset[Atom], g: GroundSkill) -> frozenset[Atom]:
    """Nominal effects (deletes, then adds), whatever the preconditions: the writer's model."""
    dels = {e.atom for e in g.effects if not e.positive}
    adds = {e.atom for e in g.effects if e.positive}
    return frozenset((state - dels) | adds)


def _simulate(
    domain: Domain, objects: Sequence[Obj], state: frozenset[Atom], calls: Sequence[SkillCall]
) -> tuple[list[GroundSkill | None], list[frozenset[Atom]]]:
    grounds: list[GroundSkill | None] = []
    states = [state]
    for c in calls:
        try:
            g: GroundSkill | None = domain.ground(c.skill, c.args, objects)
        except DomainError:
            g = None
        grounds.append(g)
        states.append(_apply(states[-1], g) if g is not None else states[-1])
    return grounds, states


def causal_links(
    domain: Domain, objects: Sequence[Obj], state: frozenset[Atom], calls: Sequence[SkillCall]
) -> tuple[tuple[int, int, GLit], ...]:
    """``(i, j, literal)``: call i's effect establishes ``literal``, which call j needs (a
    precondition, or a safety literal that keeps a hazard from firing), and nothing between
    undoes it. Only literals false at the start count: re-establishing what held before (the
    gripper empty again after a place) is bookkeeping, not a dependency on that particular
    call. Calls that do not ground are skipped."""
    grounds, states = _simulate(domain, objects, state, calls)
    links: list[tuple[int, int, GLit]] = []
    for j, gj in enumerate(grounds):
        if gj is None:
            continue
        for lt in (*gj.pre, *gj.safety):
            if lt.holds(state):
                continue
            for i in range(j - 1, -1, -1):
                gi = grounds[i]
                if gi is None:
                    continue
                if lt in gi.effects:
                    if not lt.holds(states[i]):
                        links.append((i, j, lt))
                    break
                if lt.negate() in gi.effects:
                    break
    return tuple(links)


def _pattern(call: SkillCall, keep: Sequence[str]) -> tuple[str, tuple[str, ...]]:
    return call.skill, tuple(a if a in keep else "?" for a in call.args)


def _show(p: tuple[str, tuple[str, ...]]) -> str:
    return f"{p[0]}({', '.join(p[1])})"


def _matches(p: tuple[str, tuple[str, ...]], c: SkillCall) -> bool:
    return (
        p[0] == c.skill
        and len(p[1]) == len(c.args)
        and all(a == "?" or a == b for a, b in zip(p[1], c.args, strict=True))
    )


def order_constraints(
    domain: Domain, objects: Sequence[Obj], state: frozenset[Atom], calls: Sequence[SkillCall]
) -> tuple[tuple[str, str], ...]:
    """``(before, after)`` call patterns from the plan's causal links, e.g.
    ``open_drawer(drawer_top)`` before ``put_in(?, drawer_top)``: arguments the linking literal
    does not mention become ``?``. A constraint is kept only if the calls themselves satisfy it
    (``place(?, ?)`` before ``pick(?, ?)`` would condemn the first pick)."""
    out: list[tuple[str, str]] = []
    for i, j, lt in causal_links(domain, objects, state, calls):
        before = _pattern(calls[i], lt.atom.args)
        after = _pattern(calls[j], lt.atom.args)
        if before == after:
            continue
        holds = all(
            any(_matches(before, calls[k]) for k in range(m))
            for m, c in enumerate(calls)
            if _matches(after, c)
        )
        pair = (_show(before), _show(after))
        if holds and pair not in out:
            out.append(pair)
    return tuple(out)


def probe_domain(domain: Domain) -> Domain:
    """The domain restricted to probe-safe skills (what a safe probe may use)."""
    safe = tuple(s for s in domain.skills if s.usable_in_probe)
    if len(safe) == len(domain.skills):
        return domain
    return dataclasses.replace(domain, skills=safe)


# -- the writer ----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class _Plan:
    calls: tuple[SkillCall, ...]
    goal: tuple[GoalItem, ...]  # with every count resolved
    witnesses: tuple[tuple[tuple[str, ...], tuple[str, ...]], ...]  # per subgoal: subjects, targets
    start: frozenset[Atom]  # the believed state planned from (after the frozen prefix)
    final: frozenset[Atom]
    assumption: str
    #: per later stage of an ordered goal: (calls before it in this plan, its calls)
    stages: tuple[tuple[int, tuple[SkillCall, ...]], ...] = ()


class OfflineWriter:
    """Deterministic symbolic code writer (see the module docstring); implements CodeWriter."""

    name = "offline"

    def __init__(
        self,
        planner: FastDownward | None = None,
        lexicon: Lexicon | None = None,
        *,
        trust_hints: bool = True,
    ) -> None:
        """``lexicon``: the domain's synonyms, if not the registered ones. ``trust_hints``:
        take a condition the instruction states ("in a dark room": ``not lit()``) as known,
        and restore the normal state before anything else (what a sensible LLM writes: turn
        the light on). ``False`` is the *hint ignored* mistake: the naive writer then assumes
        the default unless it has seen otherwise."""
        self.planner = planner if planner is not None else FastDownward()
        self.lexicon = lexicon
        self.trust_hints = trust_hints

    # -- CodeWriter ------------------------------------------------------------------------
    def write(self, request: WriteRequest) -> WriteResult:
        t0 = time.perf_counter()
        full = request.domain
        domain = probe_domain(full) if request.probe else full
        objects = tuple(request.objects)
        goal, hints = self._goal(request)
        hints = hints if self.trust_hints else ()
        base = _assume(request.belief, hints)
        try:
            belief = progress(full, objects, base, request.frozen)
        except DomainError as e:
            raise WriterError(f"a frozen call is invalid: {e}") from None
        first = self._restore_first(domain, objects, belief, hints, request.instruction)
        belief = progress(full, objects, belief, first)
        plan = self._plan_stages(full, domain, objects, belief, goal, request.instruction)
        calls = (*request.frozen, *first, *plan.calls)
        code = self._code(request, calls)
        start = believed_state(
            full,
            objects,
            base,
            keep=_goal_atoms(goal),
            known_identities_only=plan.assumption == "known identities",
        )
        spec = self._spec(request, domain, objects, plan, calls, start)
        spec_json = json.dumps(spec, indent=2)
        raw = f"```python\n{code}```\n\nT_spec:\n```json\n{spec_json}\n```\n"
        return WriteResult(code, spec_json, raw, self.name, seconds=time.perf_counter() - t0)

    # -- goal ------------------------------------------------------------------------------
    def _goal(self, request: WriteRequest) -> tuple[tuple[GoalItem, ...], tuple[GLit, ...]]:
        if request.goal_hint is not None:
            return tuple(request.goal_hint), ()
        try:
            parsed = parse_instruction(
                request.instruction, request.domain, request.objects, self.lexicon, request.belief
            )
        except InstructionError as e:
            raise WriterError(f"cannot read the instruction: {e}") from None
        return parsed.goal, parsed.hints

    def _restore_first(
        self,
        domain: Domain,
        objects: tuple[Obj, ...],
        belief: Belief,
        hints: Sequence[GLit],
        instruction: str,
    ) -> tuple[SkillCall, ...]:
        """Told a condition holds ("the room is dark"), a sensible writer restores the normal
        state before anything else (turns the light on), whether or not the skill docs say a
        skill needs it (common sense, not the model) — where some skill can restore it."""
        goal = tuple(
            g
            for g in (h.negate() for h in hints)
            if belief.value(g.atom) is not (Truth.TRUE if g.positive else Truth.FALSE)
            and any(
                e.predicate == g.atom.predicate and e.positive == g.positive
                for s in domain.skills
                for e in s.effects
            )
        )
        if not goal:
            return ()
        return self._plan(domain, objects, belief, goal, instruction).calls

    # -- planning --------------------------------------------------------------------------
    def _plan_stages(
        self,
        full: Domain,
        domain: Domain,
        objects: tuple[Obj, ...],
        belief: Belief,
        goal: tuple[GoalItem, ...],
        instruction: str,
    ) -> _Plan:
        """An ordered goal ("..., then ...") is planned stage by stage, each from the belief the
        earlier stages lead to (renewed: what the stage names is made true after them); the
        spec then orders each stage's achieving calls after the previous stage's last call."""
        parts = stages(goal)
        if len(parts) < 2:
            return self._plan(domain, objects, belief, goal, instruction)
        plans: list[_Plan] = []
        for k, stage in enumerate(parts):
            plans.append(self._plan(domain, objects, renew(belief, stage, k), stage, instruction))
            belief = progress(full, objects, belief, plans[-1].calls)
        resolved: list[GoalItem] = []
        for k, p in enumerate(plans):
            resolved += [*([Then()] if k else []), *p.goal]
        careful = all(p.assumption == "known identities" for p in plans)
        return _Plan(
            tuple(c for p in plans for c in p.calls), tuple(resolved),
            tuple(w for p in plans for w in p.witnesses), plans[0].start, plans[-1].final,
            "known identities" if careful else "naive",
            tuple((sum(len(q.calls) for q in plans[:k]), p.calls)
                  for k, p in enumerate(plans) if k),
        )

    def _plan(
        self,
        domain: Domain,
        objects: tuple[Obj, ...],
        belief: Belief,
        goal: tuple[GoalItem, ...],
        instruction: str,
    ) -> _Plan:
        keep = _goal_atoms(goal)
        naive = believed_state(domain, objects, belief, keep=keep)
        attempts = [("naive", naive)]
        careful = believed_state(domain, objects, belief, keep=keep, known_identities_only=True)
        if careful != naive:
            attempts.insert(0, ("known identities", careful))
        subgoals = [g for g in goal if isinstance(g, Subgoal)]
        # a plural means at least two when the naive world offers two
        floor = [
            min(2, len(candidates(domain, objects, naive, sg))) if sg.count is None else 0
            for sg in subgoals
        ]
        reasons: list[str] = []
        for label, state in attempts:
            pbelief = _planning_belief(domain, objects, state, belief, keep)
            options: list[list[int]] = []
            for sg, low in zip(subgoals, floor, strict=True):
                n = len(candidates(domain, objects, state, sg))
                if sg.count is None:
                    options.append(list(range(n, max(low, 1) - 1, -1)))
                elif sg.count <= n:
                    options.append([sg.count])
                else:
                    options.append([])
                if not options[-1]:
                    what = sg.category or sg.subject_type
                    need = sg.count if sg.count is not None else max(low, 1)
                    reasons.append(f"{label}: {n} believed {what} candidate(s), {need} needed")
            if any(not o for o in options):
                continue
            for counts in sorted(product(*options), key=lambda c: -sum(c)):
                resolved = _resolve(goal, counts)
                # an LLM reads the task, not the whole house: plan over what it can touch
                res = solve_relevant(self.planner, domain, objects, pbelief, resolved).result
                if isinstance(res, PlanFound):
                    return self._decode(domain, objects, state, res, resolved, label)
                if isinstance(res, Unsolvable):
                    reasons.append(f"{label}: unsolvable")
                else:
                    reasons.append(f"{label}: {res.describe()}")
        what = instruction.strip() or "; ".join(map(str, goal))
        raise WriterError(
            f"no plan for {what!r} even under naive assumptions ({'; '.join(reasons)})"
        )

    def _decode(
        self,
        domain: Domain,
        objects: tuple[Obj, ...],
        state: frozenset[Atom],
        res: PlanFound,
        goal: tuple[GoalItem, ...],
        label: str,
    ) -> _Plan:
        calls = plan_calls(res.plan)
        witness = next((s[1:] for s in res.plan if s[0] == GOAL_ACTION), ())
        pairs: list[tuple[tuple[str, ...], tuple[str, ...]]] = []
        k = 0
        for sg in (g for g in goal if isinstance(g, Subgoal)):
            xs = tuple(witness[k : k + sg.count])
            k += sg.count
            ts: tuple[str, ...] = ()
            if sg.target is not None:
                ts = tuple(witness[k : k + sg.count])
                k += sg.count
            pairs.append((xs, ts))
        _, states = _simulate(domain, objects, state, calls)
        return _Plan(calls, goal, tuple(pairs), state, states[-1], label)

    # -- output ----------------------------------------------------------------------------
    @staticmethod
    def _code(request: WriteRequest, calls: Sequence[SkillCall]) -> str:
        title = " ".join(request.instruction.split())
        if not title and request.goal_hint:
            title = "probe: " + "; ".join(map(str, request.goal_hint))
        lines = [f"# {title}" if title else "# policy"]
        lines += [c.to_code() for c in calls]
        return "\n".join(lines) + "\n"

    def _spec(
        self,
        request: WriteRequest,
        domain: Domain,
        objects: tuple[Obj, ...],
        plan: _Plan,
        calls: Sequence[SkillCall],
        start: frozenset[Atom],
    ) -> dict[str, Any]:
        types = {o.name: o.type for o in (*request.domain.constants, *objects)}
        goal: list[str] = []
        bindings: list[dict[str, Any]] = []
        bound: set[str] = set()

        def bind(name: str, type_name: str | None, category: str | None, role: str) -> None:
            if name in bound or types.get(name) == request.domain.conventions.category_type:
                return
            bound.add(name)
            bindings.append({"object": name, "type": type_name, "category": category, "role": role})

        subgoals = [g for g in plan.goal if isinstance(g, Subgoal)]
        for sg, (xs, ts) in zip(subgoals, plan.witnesses, strict=True):
            what = sg.category or sg.subject_type
            for i, x in enumerate(xs):
                atom = Atom(sg.relation, (x,) if sg.target is None else (x, ts[i]))
                if atom in plan.final:
                    goal.append(str(atom))
                bind(x, sg.subject_type, sg.category, f"{what} {i + 1} of {sg.count}")
            for t in ts:
                bind(t, types.get(t), None, "destination")
        for g in plan.goal:
            if isinstance(g, GLit):
                goal.append(str(g))
                for a in g.atom.args:
                    bind(a, types.get(a), None, "named in the instruction")
            elif isinstance(g, Know):
                for a in g.atom.args:
                    bind(a, types.get(a), None, "to find out about")
        spec: dict[str, Any] = {
            "goal": list(dict.fromkeys(goal)),
            "bindings": bindings,
            "arg_constraints": _arg_constraints(request.domain, subgoals),
            "order": [
                {"before": b, "after": a}
                for b, a in dict.fromkeys((
                    *order_constraints(request.domain, objects, start, calls),
                    *_stage_order(plan),
                ))
            ],
            "forbidden": [
                f"{s.name}({', '.join('?' * s.arity)})"
                for s in request.domain.skills
                if request.probe and not s.usable_in_probe
            ],
            "max_calls": 2 * len(calls) + 2,
        }
        return spec


def _stage_order(plan: _Plan) -> tuple[tuple[str, str], ...]:
    """An ordered goal's order as call constraints: each later stage's calls after the last
    call of the stage before it (ground, so the verifier checks exactly these calls)."""
    out: list[tuple[str, str]] = []
    for before, calls in plan.stages:
        if before == 0:
            continue
        last = _show(_pattern(plan.calls[before - 1], plan.calls[before - 1].args))
        out += [(last, _show(_pattern(c, c.args))) for c in calls
                if _show(_pattern(c, c.args)) != last]
    return tuple(out)


def _assume(belief: Belief, hints: Sequence[GLit]) -> Belief:
    """A condition the instruction states is information, not a guess: an unknown atom takes
    the stated value."""
    stated = [h for h in hints if belief.value(h.atom) is Truth.UNKNOWN]
    return belief.assume(stated) if stated else belief


def _goal_atoms(goal: Sequence[GoalItem]) -> frozenset[Atom]:
    """Atoms the goal names directly: the writer must not assume them already achieved/known."""
    return frozenset(g.atom for g in goal if isinstance(g, GLit | Know))


def _planning_belief(
    domain: Domain,
    objects: Sequence[Obj],
    state: frozenset[Atom],
    belief: Belief,
    keep: frozenset[Atom],
) -> Belief:
    """Full knowledge of the believed state, except the goal's own atoms, which keep the value
    the robot really has for them (so "find out whether ..." still needs a sensing call)."""
    if not keep:
        return Belief.complete(state, domain.predicate_names)
    true, false = set(), set()
    for a in domain.universe(objects):
        v = belief.value(a) if a in keep else (Truth.TRUE if a in state else Truth.FALSE)
        if v is Truth.TRUE:
            true.add(a)
        elif v is Truth.FALSE:
            false.add(a)
    return Belief(frozenset(true), frozenset(false), frozenset())


def _resolve(goal: Sequence[GoalItem], counts: Sequence[int]) -> tuple[GoalItem, ...]:
    it = iter(counts)
    return tuple(
        dataclasses.replace(g, count=next(it)) if isinstance(g, Subgoal) else g for g in goal
    )


def _arg_constraints(domain: Domain, subgoals: Sequence[Subgoal]) -> list[dict[str, Any]]:
    """What the instruction's category demands of skill arguments: a skill that achieves the
    subgoal's relation and is irreversible unless its subject really is of the category (e.g.
    throwing away what is not rubbish) may only be given objects of that category."""
    out: list[dict[str, Any]] = []
    identity = domain.conventions.identity
    for sg in subgoals:
        if sg.category is None:
            continue
        for s in domain.skills:
            params = [v for v, _ in s.params]
            for e in s.effects:
                if e.predicate != sg.relation or not e.positive or not e.args:
                    continue
                subject = e.args[0]
                guarded = any(
                    h.when.predicate == identity
                    and not h.when.positive
                    and h.when.args == (subject, sg.category)
                    for h in s.hazards
                )
                if guarded and subject in params:
                    item = {
                        "skill": s.name,
                        "arg": params.index(subject),
                        "category": sg.category,
                        "type": None,
                    }
                    if item not in out:
                        out.append(item)
    return out

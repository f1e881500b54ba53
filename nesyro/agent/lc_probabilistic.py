"""Probabilistic Logic Confidence: the paper's binary LC (§Limitations: "binary LC and
predefined domain knowledge") turned into a probability under declared priors.

Value. LC(f_n) is the probability, under the priors the domain declares for atoms the robot
has not observed (:attr:`nesyro.symbolic.domain.Predicate.prior`), that

1. every documented precondition of ``f_n`` holds,
2. no documented hazard of ``f_n`` fires, and
3. the specification's goal stays reachable: Fast Downward finds a plan from the belief
   after ``f_n`` to the goal.

Atoms are independent given what is observed. The probability is taken over the *relevant*
unknown atoms: those of the skill's preconditions and hazard conditions, the goal's own
literals, and the preconditions and hazard conditions of the policy's later calls (the route
the writer chose to the goal). Each assignment σ of them is a world hypothesis: (1) and (2) are
read off σ, and (3) asks the planner from the belief completed by σ (every atom outside the
relevant set stays unknown, and an unknown atom is not a satisfied one; atoms a knowledge goal
asks to *find out* are never given to the planner as known). Up to ``bound`` relevant atoms
(default 10, i.e. at most 1024 hypotheses) the sum over σ is exact; above it, ``samples``
hypotheses (default 256) are drawn from the priors with a seed fixed by the episode, the call
and the atoms, so the value is deterministic. Planner answers are cached per hypothesis (the
belief it plans from and the goal) in an :class:`LCCache`, shared within an episode: equal
hypotheses — sampled twice, or met again when a policy is validated after a refinement — cost
one planner call. A hypothesis under which the policy's own later calls reach the goal (each
one's preconditions and hazard negations hold, the goal holds at the end) needs no planner
call at all: that route is the plan.

Atoms without a prior (``prior=None``) are not guessed: they stay unknown in every hypothesis,
so a precondition or hazard on one fails as in the strict mode. A planner timeout or error in
any hypothesis leaves LC undecided (``None``), never a silent 0 or 1.

Feedback. Each relevant atom ``a`` gets the probability mass of failure it carries:
``mass(a) = P(a ≠ v*) · (P(fail | a ≠ v*) − P(fail | a = v*))``, with ``v*`` the value of
``a`` under which failure is least likely — the failure probability that learning ``a`` to be
favourable would remove, weighted by how likely it is not. An atom failure does not depend on
carries none. The feedback names the atoms by decreasing mass, and ``LCResult.unknown`` lists
them in that order so MakeProbeGoal can turn them into a probe.

Acceptance rule. ε (≈ 0.1) is the threshold of CSC, a language model's normalised confidence;
a probability that the skill is safe and useful needs a scale of its own. With
``NeSyRoConfig(lc="probabilistic")`` a skill passes validation iff

    LC ≥ lc_min   (default 0.9)   and   CSC ≥ ε   (when CSC is used),

and NeSyConf = CSC × LC is still reported. With LC ∈ {0, 1} (the binary modes) the rule is
the paper's NeSyConf ≥ ε exactly, so one rule serves every mode; ``lc_min = 1`` makes the
probabilistic mode demand certainty, lower values trade probes for risk.
"""

from __future__ import annotations

import itertools
import random
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

from nesyro.symbolic.atoms import Atom, GLit, Obj
from nesyro.symbolic.belief import Belief, Truth
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain, DomainError, GivenPrior
from nesyro.symbolic.goals import GoalItem, Know
from nesyro.symbolic.pddl import planning_task
from nesyro.symbolic.planner import FastDownward, PlanFound, Unsolvable

#: Up to this many relevant unknown atoms LC is summed exactly; above, it is sampled.
DEFAULT_BOUND = 10
#: Hypotheses drawn when sampling.
DEFAULT_SAMPLES = 256


def atom_prior(domain: Domain, atom: Atom, belief: Belief) -> float | None:
    """P(atom is true) for an unobserved atom, from its predicate's declared prior."""
    prior = domain.predicate(atom.predicate).prior
    if prior is None:
        return None
    if isinstance(prior, GivenPrior):
        given = Atom(prior.given, atom.args)
        return prior.if_true if belief.value(given) is Truth.TRUE else prior.if_false
    return float(prior)


@dataclass
class LCCache:
    """Planner answers per hypothesis: (domain, objects, belief planned from, goal) → reached?

    Only definite answers (a plan, proven unsolvable) are kept; ``calls`` counts real planner
    calls made through it, ``hits`` the answers it gave without one.
    """

    answers: dict[tuple[object, ...], bool] = field(default_factory=dict)
    calls: int = 0
    hits: int = 0

    def reachable(
        self,
        domain: Domain,
        objects: Sequence[Obj],
        belief: Belief,
        goal: Sequence[GoalItem],
        planner: FastDownward,
    ) -> bool | None:
        key = (id(domain), tuple(objects), belief, tuple(goal))
        if key in self.answers:
            self.hits += 1
            return self.answers[key]
        self.calls += 1
        res = planner.solve(*planning_task(domain, objects, belief, goal))
        if isinstance(res, PlanFound | Unsolvable):
            self.answers[key] = isinstance(res, PlanFound)
            return self.answers[key]
        return None


@dataclass(frozen=True)
class ProbabilisticLC:
    """The pieces of a probabilistic LC, before they become an :class:`LCResult`."""

    value: float | None
    atoms: tuple[Atom, ...]  # the relevant unknown atoms with a prior
    unpriored: tuple[Atom, ...]  # relevant unknown atoms without one (never guessed)
    mass: tuple[tuple[Atom, float], ...]  # failure mass per atom, largest first
    exact: bool
    hypotheses: int
    planner_calls: int
    false: tuple[GLit, ...]  # required literals known false
    status: str
    detail: str = ""


def relevant_atoms(
    domain: Domain,
    objects: Sequence[Obj],
    belief: Belief,
    call: SkillCall,
    goal: Sequence[GoalItem],
    rest: Sequence[SkillCall],
) -> tuple[Atom, ...]:
    """Unknown atoms the skill, the goal and the policy's route to it depend on."""
    g = domain.ground(call.skill, call.args, objects)
    atoms = {lt.atom for lt in (*g.pre, *g.safety)}
    atoms |= {it.atom for it in goal if isinstance(it, GLit)}
    atoms |= set(unknown_ahead(domain, objects, belief.assume(g.effects), rest))
    return tuple(sorted(a for a in atoms if belief.value(a) is Truth.UNKNOWN))


def unknown_ahead(
    domain: Domain, objects: Sequence[Obj], belief: Belief, rest: Sequence[SkillCall]
) -> tuple[Atom, ...]:
    """Unknown atoms the later calls need (preconditions and safety), each judged in the belief
    the calls before it leave; stops at the first call that does not ground."""
    unknown: set[Atom] = set()
    for call in rest:
        try:
            g = domain.ground(call.skill, call.args, objects)
        except DomainError:
            break
        unknown |= {lt.atom for lt in (*g.pre, *g.safety)
                    if belief.value(lt.atom) is Truth.UNKNOWN}
        belief = belief.assume(g.effects)
    return tuple(sorted(unknown))


def _hypotheses(
    atoms: Sequence[Atom], priors: Sequence[float], bound: int, samples: int, seed: str
) -> tuple[list[tuple[tuple[bool, ...], float]], bool]:
    """(assignment, weight) pairs: all of them (exact) or deduplicated seeded samples."""
    if len(atoms) <= bound:
        out = []
        for values in itertools.product((True, False), repeat=len(atoms)):
            w = 1.0
            for v, p in zip(values, priors, strict=True):
                w *= p if v else 1.0 - p
            if w > 0.0:
                out.append((values, w))
        return out, True
    rng = random.Random(seed)
    counts: dict[tuple[bool, ...], int] = {}
    for _ in range(samples):
        values = tuple(rng.random() < p for p in priors)
        counts[values] = counts.get(values, 0) + 1
    return [(v, n / samples) for v, n in counts.items()], False


def probabilistic_lc(
    domain: Domain,
    objects: Sequence[Obj],
    belief: Belief,
    call: SkillCall,
    goal: Sequence[GoalItem],
    planner: FastDownward,
    rest: Sequence[SkillCall] = (),
    *,
    cache: LCCache | None = None,
    bound: int = DEFAULT_BOUND,
    samples: int = DEFAULT_SAMPLES,
    seed: int | str = 0,
) -> ProbabilisticLC:
    """The probability that ``call`` is safe, applicable and keeps the goal reachable."""
    cache = LCCache() if cache is None else cache
    calls_before = cache.calls
    g = domain.ground(call.skill, call.args, objects)  # DomainError: the caller's "invalid"
    required = (*g.pre, *g.safety)
    false = tuple(lt for lt in required
                  if belief.value(lt.atom) is not Truth.UNKNOWN and not belief.knows(lt))
    relevant = relevant_atoms(domain, objects, belief, call, goal, rest)
    priors = {a: atom_prior(domain, a, belief) for a in relevant}
    atoms = tuple(a for a in relevant if priors[a] is not None)
    unpriored = tuple(a for a in relevant if priors[a] is None)
    if false:
        return ProbabilisticLC(0.0, atoms, unpriored, (), True, 0, 0, false, "false")
    know = {it.atom for it in goal if isinstance(it, Know)}
    static = domain.static_predicates
    p = [float(priors[a]) for a in atoms]  # type: ignore[arg-type]
    key = f"{seed}|{call}|{','.join(map(str, atoms))}"
    hyps, exact = _hypotheses(atoms, p, bound, samples, key)
    outcomes: list[tuple[tuple[bool, ...], float, bool]] = []
    undecided = False
    blocked_pre = 0.0
    for values, w in hyps:
        sigma = [GLit(a, v) for a, v in zip(atoms, values, strict=True)]
        world = belief.assume(sigma)
        if not all(world.knows(lt) for lt in required):
            outcomes.append((values, w, False))
            blocked_pre += w
            continue
        plan_from = belief.assume([s for s in sigma if s.atom not in know]).assume(g.effects)
        if any(isinstance(it, GLit) and it.atom.predicate in static and not plan_from.knows(it)
               for it in goal):
            outcomes.append((values, w, False))  # a static goal literal: no plan can make it
            continue
        if _policy_reaches(domain, objects, plan_from, rest, goal):
            outcomes.append((values, w, True))  # the policy's own route is a plan: no search
            continue
        reached = cache.reachable(domain, objects, plan_from, goal, planner)
        if reached is None:
            undecided = True
            break
        outcomes.append((values, w, reached))
    planner_calls = cache.calls - calls_before
    if undecided:
        return ProbabilisticLC(None, atoms, unpriored, (), exact, len(hyps), planner_calls, (),
                               "timeout")
    total = sum(w for _, w, _ in outcomes)
    value = sum(w for _, w, ok in outcomes if ok) / total if total else 0.0
    value = min(1.0, max(0.0, value))
    mass = _failure_mass(atoms, outcomes, total)
    if unpriored and value < 1.0:
        mass = tuple(sorted(((a, 1.0 - value) for a in unpriored), key=lambda m: m[0]) + list(mass))
    if value >= 1.0:
        status = "grounded"
    elif value > 0.0:
        status = "probable"
    elif blocked_pre >= total:
        status = "unknown"
    else:
        status = "unreachable"
    return ProbabilisticLC(value, atoms, unpriored, mass, exact, len(hyps), planner_calls, (),
                           status)


def _policy_reaches(
    domain: Domain,
    objects: Sequence[Obj],
    belief: Belief,
    rest: Sequence[SkillCall],
    goal: Sequence[GoalItem],
) -> bool:
    """Does the rest of the policy itself reach the goal from ``belief`` (every call's
    preconditions and hazard negations known, the goal known at the end)? Then it is the plan
    the planner would be asked for; otherwise the planner looks for another route."""
    if not rest or not all(isinstance(it, GLit | Know) for it in goal):
        return False
    sensed: set[Atom] = set()
    for call in rest:
        try:
            g = domain.ground(call.skill, call.args, objects)
        except DomainError:
            return False
        if not all(belief.knows(lt) for lt in (*g.pre, *g.safety)):
            return False
        belief = belief.assume(g.effects)
        sensed |= set(g.senses)
    return all(
        belief.knows(it) if isinstance(it, GLit)
        else it.atom in sensed or belief.value(it.atom) is not Truth.UNKNOWN
        for it in goal
    )


def _failure_mass(
    atoms: Sequence[Atom], outcomes: Iterable[tuple[tuple[bool, ...], float, bool]], total: float
) -> tuple[tuple[Atom, float], ...]:
    outcomes = list(outcomes)
    if not total:
        return ()
    out = []
    for i, a in enumerate(atoms):
        pv = {True: 0.0, False: 0.0}
        fail = {True: 0.0, False: 0.0}
        for values, w, ok in outcomes:
            pv[values[i]] += w
            if not ok:
                fail[values[i]] += w
        cond = {v: fail[v] / pv[v] for v in (True, False) if pv[v] > 0}
        if len(cond) < 2:
            continue
        best = min(cond, key=lambda v: cond[v])
        m = pv[not best] / total * (cond[not best] - cond[best])
        if m > 1e-12:
            out.append((a, m))
    return tuple(sorted(out, key=lambda am: (-am[1], am[0])))


def describe(result: ProbabilisticLC, domain: Domain, belief: Belief, call: SkillCall) -> str:
    """One line of feedback: the value, how it was computed, the atoms carrying the failure."""
    if result.status == "false":
        return (f"{call}: it requires {', '.join(map(str, result.false))}, which is known false")
    how = (f"exact over {len(result.atoms)} unknown atoms" if result.exact
           else f"{result.hypotheses} distinct sampled hypotheses over {len(result.atoms)} "
           "unknown atoms")
    if result.value is None:
        return f"{call}: the planner did not answer for every hypothesis ({how}): LC undecided"
    parts = [f"{call}: LC = {result.value:.3f} (P that its preconditions hold, no documented "
             f"hazard fires and the goal stays reachable; {how})"]
    if result.mass:
        named = []
        for a, m in result.mass:
            p = atom_prior(domain, a, belief)
            why = "no prior: must be observed" if p is None else f"prior {p:g}"
            named.append(f"{a} {m:.3f} ({why})")
        parts.append("failure mass: " + ", ".join(named))
    return "; ".join(parts)

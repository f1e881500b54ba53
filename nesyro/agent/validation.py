"""Skill validation: Logic Confidence (Fast Downward), Common Sense Confidence (a language
model) and NeSyConf = CSC × LC, with the feedback each gives when a skill is not grounded.

LC (Ψ_vali) has three modes (``NeSyRoConfig(lc=...)``, ``--lc``):

* ``paper`` — binary, as the paper's NeSyConf equation defines it: ``f_n`` is grounded when its
  documented preconditions are *known* to hold in the belief reached by the validated prefix,
  and the planner finds a plan from the belief after ``f_n`` to the specification's goal. The
  skills' hazards are not part of it: neither for ``f_n`` nor for the planner's route.
* ``strict`` — binary, and also every documented hazard's negation must be known (for ``f_n``
  and for every action of the planner's route): no irreversible outcome the domain documents
  can happen. This was nesyro's only LC before the modes.
* ``probabilistic`` — a probability in [0, 1] under the domain's priors over unobserved atoms;
  see :mod:`nesyro.agent.lc_probabilistic` for its definition and acceptance rule.

In the binary modes an unknown atom is not a satisfied one. A static goal atom that is unknown
(an identity nobody has checked) cannot be planned for, so LC is 0 without a planner call. A
planner timeout or error leaves LC undecided (``None``): it is reported as such, and the skill
is then judged on its preconditions alone — never silently as a 0 or a 1.
A ``DomainError`` while LC is computed (after the call itself grounded) is status ``error``
with LC 0: a typed outcome that blocks the call, never an exception out of validation.

CSC (Φ_vali). The skill's code is scored by a causal LM in the paper's CSC prompt (instruction,
retrieved demonstrations, observation, object list). CSC = exp(mean token log-probability) of
the snippet's tokens, i.e. 1 / perplexity: in (0, 1], independent of the snippet's length and a
monotone map of the paper's "negative log-likelihood score in [0, ∞)". Demonstrations are
retrieved once per policy (for all its skills), so every skill of a validation pass shares the
same prompt prefix and the scorer reuses its evaluation.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

from nesyro.agent.episode import skill_domain
from nesyro.agent.lc_probabilistic import LCCache, describe, probabilistic_lc, unknown_ahead
from nesyro.symbolic.atoms import Atom, GLit, Obj
from nesyro.symbolic.belief import Belief, Truth
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain, DomainError, GroundSkill
from nesyro.symbolic.goals import GoalItem, Know
from nesyro.symbolic.pddl import planning_task
from nesyro.symbolic.planner import FastDownward, PlanFound, PlannerTimeout, Unsolvable
from nesyro.symbolic.relevance import solve_relevant
from nesyro.symbolic.spec import TaskSpec, parse_goal

#: The LC modes, in the order the docs name them.
LC_MODES = ("paper", "strict", "probabilistic")


def check_lc(mode: str) -> str:
    """``mode`` if it is an LC mode, else the one-line error every entry point gives."""
    if mode not in LC_MODES:
        raise ValueError(f"unknown LC mode {mode!r}; modes are: {', '.join(LC_MODES)}")
    return mode


@dataclass(frozen=True)
class LCResult:
    """``value``: 0 or 1 in the binary modes, a probability for ``probabilistic``, ``None`` when
    the planner gave no answer. ``unknown``: the atoms a probe should observe (for
    ``probabilistic``, those carrying failure mass, largest first; ``mass`` gives it)."""

    value: float | None
    status: str  # grounded | probable | unknown | false | unreachable | invalid | timeout | error
    unknown: tuple[Atom, ...] = ()
    false: tuple[GLit, ...] = ()
    feedback: str = ""
    planner_calls: int = 0
    seconds: float = 0.0
    mode: str = "strict"
    mass: tuple[tuple[Atom, float], ...] = ()


def lc_accepts(lc: LCResult, lc_min: float = 1.0) -> bool:
    """LC's half of the acceptance rule: ``LC ≥ lc_min``; an undecided LC (``None``) does not
    block (the skill is judged on its preconditions alone). Binary values give the paper's rule
    for any ``lc_min`` in (0, 1]."""
    return lc.value is None or lc.value >= lc_min


@lru_cache(maxsize=16)
def without_hazards(domain: Domain) -> Domain:
    """The domain as the paper's LC reads it: skills' preconditions and effects, no hazards.

    A ``probe_when_safe`` skill (BabyAI's ``open_box``) is only valid with hazards, so without
    them it becomes ``probe_safe``: which skills a probe may use stays the same."""
    return dataclasses.replace(
        domain,
        skills=tuple(
            dataclasses.replace(s, hazards=(), probe_safe=s.usable_in_probe, probe_when_safe=False)
            for s in domain.skills
        ),
    )


def logic_confidence(
    domain: Domain,
    objects: Sequence[Obj],
    belief: Belief,
    call: SkillCall,
    goal: Sequence[GoalItem],
    planner: FastDownward,
    rest: Sequence[SkillCall] = (),
    *,
    mode: str = "strict",
    cache: LCCache | None = None,
    seed: int | str = 0,
    bound: int | None = None,
    samples: int | None = None,
    prune: bool = False,
    shortcut: bool = False,
) -> LCResult:
    """LC of ``call`` from ``belief`` in ``mode``; ``rest`` (the policy's later calls) lets an
    unreachable goal be explained by the unknown atoms the policy would still need (and, for
    ``probabilistic``, says which unknown atoms the goal's route depends on). ``cache``,
    ``seed``, ``bound`` and ``samples`` are read by ``probabilistic`` only. ``prune``: plan
    over the objects the question can touch first (:mod:`nesyro.symbolic.relevance`; the
    binary modes' verdicts are the same either way, only faster at scale). ``shortcut``: where
    the call itself leaves every goal item known to hold, the binary modes answer "grounded"
    without the planner (the empty plan; the same verdict, one planner call fewer)."""
    check_lc(mode)
    t0 = time.perf_counter()
    try:
        ground = domain.ground(call.skill, call.args, objects)
    except DomainError as e:
        return LCResult(0, "invalid", feedback=str(e), seconds=time.perf_counter() - t0, mode=mode)
    try:
        if mode == "probabilistic":
            kw = {k: v for k, v in (("bound", bound), ("samples", samples)) if v is not None}
            p = probabilistic_lc(
                domain, objects, belief, call, goal, planner, rest, cache=cache, seed=seed, **kw
            )  # type: ignore[arg-type]
            return LCResult(
                p.value,
                p.status,
                tuple(a for a, _ in p.mass),
                p.false,
                "" if p.value is not None and p.value >= 1.0 else describe(p, domain, belief, call),
                p.planner_calls,
                time.perf_counter() - t0,
                mode,
                p.mass,
            )
        if mode == "paper":
            domain = without_hazards(domain)
            ground = domain.ground(call.skill, call.args, objects)
        result = _binary_lc(
            domain, objects, belief, call, ground, goal, planner, rest, t0, prune=prune,
            shortcut=shortcut,
        )
    except DomainError as e:
        # The call grounded, so the fault is in what LC built from the domain or the goal (a
        # goal atom the domain does not know, say): LC has validated nothing, so it blocks.
        return LCResult(
            0,
            "error",
            feedback=f"{call}: LC cannot be computed: {e}",
            seconds=time.perf_counter() - t0,
            mode=mode,
        )
    return dataclasses.replace(result, mode=mode)


def _binary_lc(
    domain: Domain,
    objects: Sequence[Obj],
    belief: Belief,
    call: SkillCall,
    ground: GroundSkill,
    goal: Sequence[GoalItem],
    planner: FastDownward,
    rest: Sequence[SkillCall],
    t0: float,
    *,
    prune: bool = False,
    shortcut: bool = False,
) -> LCResult:
    required = (*ground.pre, *ground.safety)
    unknown = tuple(sorted({lt.atom for lt in required if belief.value(lt.atom) is Truth.UNKNOWN}))
    false = tuple(
        lt for lt in required if belief.value(lt.atom) is not Truth.UNKNOWN and not belief.knows(lt)
    )
    if unknown or false:
        parts = []
        if unknown:
            parts.append("it needs to know " + ", ".join(map(str, unknown)))
        if false:
            parts.append("it requires " + ", ".join(map(str, false)) + ", which is known false")
        return LCResult(
            0,
            "unknown" if unknown and not false else "false",
            unknown,
            false,
            f"{call}: " + "; ".join(parts),
            seconds=time.perf_counter() - t0,
        )
    after = belief.assume(ground.effects)
    # what this call senses it will know, whatever the outcome: a probe's goal to find that out
    # is met by the call itself (re-planning it could fail where sensing cannot be repeated —
    # an opened box is gone)
    goal = [g for g in goal if not (isinstance(g, Know) and g.atom in ground.senses)]
    static = domain.static_predicates
    blocked = tuple(
        sorted(
            {
                g.atom
                for g in goal
                if isinstance(g, GLit)
                and g.atom.predicate in static
                and after.value(g.atom) is Truth.UNKNOWN
            }
        )
    )
    if blocked:
        return LCResult(
            0,
            "unknown",
            blocked,
            (),
            f"{call}: the goal depends on {', '.join(map(str, blocked))}, which is not known",
            seconds=time.perf_counter() - t0,
        )
    if shortcut and all(_known_to_hold(after, g) for g in goal):
        # the call itself reaches the goal: the empty plan is a plan, no planner needed
        return LCResult(1, "grounded", seconds=time.perf_counter() - t0)
    if prune:
        answer = solve_relevant(planner, domain, objects, after, goal, (call, *rest))
        res, calls = answer.result, answer.planner_calls
    else:
        res, calls = planner.solve(*planning_task(domain, objects, after, goal)), 1
    secs = time.perf_counter() - t0
    if isinstance(res, PlanFound):
        return LCResult(1, "grounded", planner_calls=calls, seconds=secs)
    if isinstance(res, Unsolvable):
        ahead = unknown_ahead(domain, objects, after, rest)
        why = (
            f"; the rest of the policy needs to know {', '.join(map(str, ahead))}" if ahead else ""
        )
        return LCResult(
            0,
            "unreachable",
            ahead,
            (),
            f"{call}: no plan reaches the goal from here under what is known{why}",
            calls,
            secs,
        )
    status = "timeout" if isinstance(res, PlannerTimeout) else "error"
    return LCResult(
        None, status, feedback=f"{call}: planner {res.describe()}", planner_calls=calls,
        seconds=secs,
    )


def _known_to_hold(belief: Belief, item: GoalItem) -> bool:
    """Whether ``belief`` already satisfies the goal item as the planner's goal formula reads
    it: a literal known to hold, an atom whose value is known; a counted or ordered item is
    left to the planner."""
    if isinstance(item, GLit):
        return belief.knows(item)
    if isinstance(item, Know):
        return belief.value(item.atom) is not Truth.UNKNOWN
    return False


def spec_goal(domain: Domain, spec: TaskSpec) -> tuple[GoalItem, ...]:
    """LC's goal from a T_spec: its goal atoms and the identities its bindings require (in
    the domain's own identity predicate)."""
    items: list[GoalItem] = [parse_goal(text) for text in spec.goal]
    for b in spec.bindings:
        if b.category:
            items.append(GLit(domain.identity_atom(b.object, b.category)))
    return tuple(dict.fromkeys(items))


@dataclass(frozen=True)
class ProbeGoal:
    """What a probe must achieve, as text for a writer and as structured goal items."""

    text: str
    items: tuple[GoalItem, ...]
    targets: tuple[Atom, ...]


def make_probe_goal(domain: Domain, unknown: Sequence[Atom]) -> ProbeGoal | None:
    """MakeProbeGoal: turn the missing atoms named by LC/CSC feedback into a probe goal.

    An atom some probe-safe skill senses becomes a knowledge goal (Object State Check or Robot
    Pose Adjust); an atom some probe-safe skill makes true becomes an achievement goal (Object
    State Change, e.g. turning the light on). Atoms neither kind can reach are left out; if none
    remain, no probe can help.
    """
    safe = [s for s in domain.skills if s.usable_in_probe]
    sensed = {lt.predicate for s in safe for lt in s.senses}
    achieved = {lt.predicate for s in safe for lt in s.effects if lt.positive}
    items: list[GoalItem] = []
    texts: list[str] = []
    targets: list[Atom] = []
    for atom in unknown:
        if atom.predicate in sensed:
            items.append(Know(atom))
        elif atom.predicate in achieved:
            items.append(GLit(atom))
        else:
            continue
        texts.append(_probe_text(items[-1]))
        targets.append(atom)
    if not items:
        return None
    return ProbeGoal("; ".join(texts), tuple(items), tuple(targets))


def _probe_text(item: GoalItem) -> str:
    """A probe goal item as the instruction a writer reads."""
    return f"find out whether {item.atom}" if isinstance(item, Know) else f"make {item} true"


def reachable_part(
    domain: Domain,
    objects: Sequence[Obj],
    belief: Belief,
    goal: ProbeGoal,
    planner: FastDownward,
) -> ProbeGoal | None:
    """The items of a probe goal that a probe can reach from ``belief``, each planned alone on
    the skills a probe may use — None unless that is a non-empty strict part. Where several
    locks are to be looked at and one lies beyond a door that is itself locked, the others are
    looked at first; what they show may open the way (the probe for the rest comes later)."""
    probe_domain = skill_domain(domain, probe=True)
    keep = [
        (item, target)
        for item, target in zip(goal.items, goal.targets, strict=True)
        if isinstance(
            planner.solve(*planning_task(probe_domain, objects, belief, (item,))), PlanFound
        )
    ]
    if not keep or len(keep) == len(goal.items):
        return None
    return ProbeGoal(
        "; ".join(_probe_text(i) for i, _ in keep),
        tuple(i for i, _ in keep),
        tuple(a for _, a in keep),
    )


def knowledge_gaps(
    domain: Domain,
    objects: Sequence[Obj],
    belief: Belief,
    calls: Sequence[SkillCall],
    goal: Sequence[GoalItem],
) -> str | None:
    """Verification of a probe against its knowledge goal: does the code sense every atom it
    must find out and achieve every atom it must make true? T_spec cannot state "know whether",
    so this check stands beside Z3's for probes."""
    sensed: set[Atom] = set()
    for call in calls:
        try:
            g = domain.ground(call.skill, call.args, objects)
        except DomainError:
            continue
        sensed |= set(g.senses)
        belief = belief.assume(g.effects)
    gaps = [
        f"it never observes {g.atom}" for g in goal if isinstance(g, Know) and g.atom not in sensed
    ]
    gaps += [
        f"it does not make {g} hold" for g in goal if isinstance(g, GLit) and not belief.knows(g)
    ]
    return ("the probe does not reach its goal: " + "; ".join(gaps)) if gaps else None


def relevant_unknowns(
    domain: Domain, objects: Sequence[Obj], belief: Belief, call: SkillCall
) -> tuple[Atom, ...]:
    """Unknown atoms a skill's success hinges on: the offline reading of CSC feedback."""
    try:
        g = domain.ground(call.skill, call.args, objects)
    except DomainError:
        return ()
    atoms = {lt.atom for lt in (*g.pre, *g.safety)}
    return tuple(sorted(a for a in atoms if belief.value(a) is Truth.UNKNOWN))


def demo_checks(
    demos: Sequence[object], call: SkillCall, constants: Sequence[str] = ()
) -> tuple[GLit, ...]:
    """What successful demonstrations of this kind of call show held before it, rewritten onto
    the call's own arguments: ``pick(tomato_1, table)`` done with ``lit()`` and ``not
    has_liquid(tomato_1)`` says to check ``lit()`` and ``not has_liquid(x)`` before ``pick(x,
    s)``. Facts about objects the call does not name (other than ``constants``) are left out;
    demonstrations are duck-typed (``action``, ``initial_observation``, ``success``)."""
    out: list[GLit] = []
    for d in demos:
        try:
            action = Atom.parse(str(getattr(d, "action", "")))
        except ValueError:
            continue
        if action.predicate != call.skill or not getattr(d, "success", False):
            continue
        rename = dict(zip(action.args, call.args, strict=False))
        for text in getattr(d, "initial_observation", ()):
            text = str(text).strip()
            if text.startswith("unknown "):
                continue
            positive = not text.startswith("not ")
            try:
                atom = Atom.parse(text.removeprefix("not ").strip())
            except ValueError:
                continue
            if not all(a in rename or a in constants for a in atom.args):
                continue
            lit_ = GLit(Atom(atom.predicate, tuple(rename.get(a, a) for a in atom.args)), positive)
            if lit_ not in out:
                out.append(lit_)
    return tuple(out)


def csc_focus(
    domain: Domain,
    objects: Sequence[Obj],
    belief: Belief,
    call: SkillCall,
    checks: Sequence[GLit] = (),
) -> tuple[Atom, ...]:
    """The offline F_csc: what to find out or make true before a call common sense doubts.

    Generic, not about any domain: every atom about the call's own objects (or about the
    whole scene, 0-ary) that the robot does not know and a probe-safe skill can sense or make
    true; and every fact the demonstrations ``checks`` before this kind of call that the
    belief contradicts and a probe-safe skill can make true (the light is known off, and
    successful grasps were made in the light). Ordered: demonstration facts first."""
    safe = [s for s in domain.skills if s.usable_in_probe]
    sensed = {lt.predicate for s in safe for lt in s.senses}
    achieved = {lt.predicate for s in safe for lt in s.effects if lt.positive}
    known = {o.name for o in (*domain.constants, *objects)}
    args = set(call.args) & known
    out: list[Atom] = []
    for lt in checks:
        if lt.atom.predicate not in domain.predicate_names or not set(lt.atom.args) <= known:
            continue
        if belief.knows(lt):
            continue
        unknown = belief.value(lt.atom) is Truth.UNKNOWN
        if (unknown and lt.atom.predicate in sensed) or (
            lt.positive and lt.atom.predicate in achieved
        ):
            out.append(lt.atom)
    for atom in domain.universe(objects):
        if atom.args and not set(atom.args) & args:
            continue
        if belief.value(atom) is not Truth.UNKNOWN:
            continue
        if atom.predicate in sensed or atom.predicate in achieved:
            out.append(atom)
    return tuple(dict.fromkeys(out))

"""Domain and belief → PDDL text, compiled over *knowledge* (a K0-style translation).

The planner must never treat an unknown atom as satisfied. So each predicate ``p`` becomes three
PDDL predicates: ``p`` (known true), ``not_p`` (known false) and ``kw_p`` (known whether). A
precondition ``p`` reads ``(p ...)``, a precondition ``not p`` reads ``(not_p ...)``; an effect
makes its atom known; a sensing skill makes its atoms ``kw_``. Under full knowledge the same
text is an ordinary closed-world planning task, so one generator serves LC validation, probe
planning (goals on ``kw_``) and the optimal plan of an episode.

All output is canonical (sorted) so that equal (domain, belief, goal) give equal text — the
planner cache keys on it.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Sequence

from nesyro.symbolic.atoms import GLit, Lit, Obj
from nesyro.symbolic.belief import Belief, Truth, progress
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain, Skill
from nesyro.symbolic.goals import GoalItem, Know, Subgoal, check_subgoal, is_ordered, stages

NOT = "not_"
KW = "kw_"


def _k(lt: Lit | GLit) -> str:
    if isinstance(lt, GLit):
        pred, args, positive = lt.atom.predicate, lt.atom.args, lt.positive
    else:
        pred, args, positive = lt.predicate, lt.args, lt.positive
    name = pred if positive else NOT + pred
    return "(" + " ".join((name, *args)) + ")"


def _effect(lt: Lit) -> list[str]:
    args = " ".join(lt.args)
    sp = " " if args else ""
    p = f"({lt.predicate}{sp}{args})"
    np = f"({NOT}{lt.predicate}{sp}{args})"
    kw = f"({KW}{lt.predicate}{sp}{args})"
    return [p, f"(not {np})", kw] if lt.positive else [f"(not {p})", np, kw]


def _sense(domain: Domain, skill: Skill, lt: Lit) -> str:
    params = dict(skill.params)
    pred = domain.predicate(lt.predicate)
    free = [
        (a, t)
        for a, (_, t) in zip(lt.args, pred.params, strict=True)
        if a.startswith("?") and a not in params
    ]
    atom = "(" + " ".join((KW + lt.predicate, *lt.args)) + ")"
    if not free:
        return atom
    qs = " ".join(f"{a} - {t}" for a, t in free)
    return f"(forall ({qs}) {atom})"


def _action(domain: Domain, s: Skill) -> str:
    params = " ".join(f"{v} - {t}" for v, t in s.params)
    pre = [_k(lt) for lt in s.pre] + [
        _k(Lit(h.when.predicate, h.when.args, not h.when.positive)) for h in s.hazards
    ]
    eff: list[str] = []
    for lt in s.effects:
        eff.extend(_effect(lt))
    eff.extend(_sense(domain, s, lt) for lt in s.senses)
    pre_s = f"(and {' '.join(pre)})" if pre else "(and)"
    eff_s = f"(and {' '.join(eff)})" if eff else "(and)"
    return (
        f"  (:action {s.name}\n    :parameters ({params})\n"
        f"    :precondition {pre_s}\n    :effect {eff_s})"
    )


def domain_pddl(domain: Domain, extra_action: str | None = None) -> str:
    """The knowledge-compiled domain (plus an optional synthetic goal action)."""
    types = " ".join(f"{t.name} - {t.parent}" for t in domain.types)
    preds = []
    for p in domain.predicates:
        params = " ".join(f"{v} - {t}" for v, t in p.params)
        sp = " " if params else ""
        for prefix in ("", NOT, KW):
            preds.append(f"    ({prefix}{p.name}{sp}{params})")
    if extra_action:
        preds.append(f"    ({GOAL_FLAG})")
        preds += [f"    ({m} ?o - object)" for m in sorted(set(_MARKER.findall(extra_action)))]
    consts = ""
    if domain.constants:
        consts = (
            "  (:constants " + " ".join(f"{c.name} - {c.type}" for c in domain.constants) + ")\n"
        )
    actions = "\n".join(
        [*(_action(domain, s) for s in domain.skills), *([extra_action] if extra_action else [])]
    )
    return (
        f"(define (domain {domain.name})\n"
        "  (:requirements :adl :typing :equality :negative-preconditions "
        ":existential-preconditions :universal-preconditions)\n"
        f"  (:types {types})\n{consts}"
        f"  (:predicates\n{chr(10).join(preds)})\n{actions})\n"
    )


def init_facts(domain: Domain, objects: Iterable[Obj], belief: Belief) -> list[str]:
    facts: list[str] = []
    for atom in domain.universe(objects):
        v = belief.value(atom)
        if v is Truth.TRUE:
            facts += [atom.pddl(), atom.pddl(KW)]
        elif v is Truth.FALSE:
            facts += [atom.pddl(NOT), atom.pddl(KW)]
    return sorted(facts)


GOAL_ACTION = "reach_goal__"
_MARKER = re.compile(r"\((g\d+(?:target|category)__) ")
GOAL_FLAG = "goal_reached__"


def _subgoal_parts(
    domain: Domain, sg: Subgoal, objects: Sequence[Obj], tag: str
) -> tuple[list[str], list[str]]:
    """Parameters and precondition literals that witness one subgoal."""
    check_subgoal(domain, sg, objects)
    xs = [f"?{tag}x{i}" for i in range(sg.count)]
    params = [f"{x} - {sg.subject_type}" for x in xs]
    parts: list[str] = [f"(not (= {a} {b}))" for i, a in enumerate(xs) for b in xs[i + 1 :]]
    category = sg.category
    if category and category not in {c.name for c in domain.constants}:
        # a category that is a problem object (a PyRoboSim world's own): marked like a target
        category = f"?{tag}c"
        params.append(f"{category} - {domain.conventions.category_type}")
        parts.append(f"({tag}category__ {category})")
    for i, x in enumerate(xs):
        if category:
            parts.append(f"({domain.conventions.identity} {x} {category})")
        if sg.target is None:
            parts.append(f"({sg.relation} {x})")
        elif sg.target in domain.type_names:
            params.append(f"?{tag}t{i} - {sg.target}")
            parts.append(f"({sg.relation} {x} ?{tag}t{i})")
        else:  # a named object: PDDL domains cannot name problem objects, so mark it
            marker = f"{tag}target__"
            params.append(f"?{tag}t{i} - {domain.predicate(sg.relation).params[1][1]}")
            parts += [f"({marker} ?{tag}t{i})", f"({sg.relation} {x} ?{tag}t{i})"]
    return params, parts


def _goal_action(domain: Domain, subgoals: Sequence[Subgoal], objects: Sequence[Obj]) -> str:
    """Existential subgoals become one extra action whose precondition is their witness.

    Existential goals would otherwise compile to axioms, which the optimal heuristics of Fast
    Downward reject; one action for the whole conjunction keeps every configuration usable,
    adds exactly one step to every plan (so optimality is preserved) and is stripped from plans.
    """
    params: list[str] = []
    pre: list[str] = []
    for i, sg in enumerate(subgoals):
        ps, parts = _subgoal_parts(domain, sg, objects, f"g{i}")
        params += ps
        pre += parts
    return (
        f"  (:action {GOAL_ACTION}\n    :parameters ({' '.join(params)})\n"
        f"    :precondition (and {' '.join(pre)})\n    :effect ({GOAL_FLAG}))"
    )


def goal_formula(domain: Domain, goal: Sequence[GoalItem]) -> str:
    parts = []
    if any(isinstance(g, Subgoal) for g in goal):
        parts.append(f"({GOAL_FLAG})")
    for g in goal:
        if isinstance(g, Know):
            parts.append(g.atom.pddl(KW))
        elif isinstance(g, GLit):
            parts.append(_k(g))
    return f"(and {' '.join(sorted(parts))})" if parts else "(and)"


def planning_task(
    domain: Domain,
    objects: Sequence[Obj],
    belief: Belief,
    goal: Sequence[GoalItem],
    name: str = "task",
) -> tuple[str, str]:
    """(domain text, problem text) for planning from ``belief`` towards ``goal``.

    An ordered goal (one with :class:`~nesyro.symbolic.goals.Then`) is not one planning task:
    plan it stage by stage with :func:`plan_goal`."""
    if is_ordered(goal):
        raise ValueError(
            f"the goal {'; '.join(map(str, goal))!r} is ordered: plan it stage by stage "
            "(nesyro.symbolic.pddl.plan_goal), one planning task per stage"
        )
    subgoals = [g for g in goal if isinstance(g, Subgoal)]
    dom = domain_pddl(domain, _goal_action(domain, subgoals, objects) if subgoals else None)
    objs = " ".join(f"{o.name} - {o.type}" for o in sorted(objects))
    constants = {c.name for c in domain.constants}
    markers = [
        f"(g{i}target__ {sg.target})"
        for i, sg in enumerate(subgoals)
        if sg.target is not None and sg.target not in domain.type_names
    ] + [
        f"(g{i}category__ {sg.category})"
        for i, sg in enumerate(subgoals)
        if sg.category and sg.category not in constants
    ]
    init = "\n    ".join(sorted(init_facts(domain, objects, belief) + markers))
    prob = (
        f"(define (problem {name}) (:domain {domain.name})\n"
        f"  (:objects {objs})\n"
        f"  (:init\n    {init})\n"
        f"  (:goal {goal_formula(domain, goal)}))\n"
    )
    return dom, prob


def plan_calls(plan: Sequence[Sequence[str]]) -> tuple[SkillCall, ...]:
    """Planner steps as skill calls, without the synthetic goal action."""
    return tuple(SkillCall(s[0], tuple(s[1:])) for s in plan if s[0] != GOAL_ACTION)


def renew(belief: Belief, stage: Sequence[GoalItem], index: int) -> Belief:
    """The belief a later stage is planned from: its named literals that already hold are
    taken as not yet achieved, so the stage's calls make them true *after* the earlier stages
    ("pick up a ball, then open a door": a door opened on the way to the ball is opened again).
    The first stage, and subgoals over unnamed objects, keep the belief as it is."""
    if index == 0:
        return belief
    done = [g.negate() for g in stage if isinstance(g, GLit) and belief.knows(g)]
    return belief.assume(done) if done else belief


#: ``solve(domain text, problem text)`` -> the planner's steps, or None when it found no plan.
StepSolver = Callable[[str, str], Sequence[Sequence[str]] | None]


def plan_goal(
    solve: StepSolver,
    domain: Domain,
    objects: Sequence[Obj],
    belief: Belief,
    goal: Sequence[GoalItem],
    name: str = "task",
) -> tuple[SkillCall, ...] | None:
    """Calls that achieve ``goal``'s stages in order, or None when a stage has no plan.

    Each stage is planned from the belief the previous stages' calls lead to (their effects
    assumed, as :func:`~nesyro.symbolic.belief.progress` does), then :func:`renew`-ed. Greedy:
    a stage is not planned ahead for the next, so an order that only a detour in an earlier
    stage allows is missed — acceptable for the missions that state orders (BabyAI's), whose
    stages are independent."""
    calls: list[SkillCall] = []
    for k, stage in enumerate(stages(goal) or ((),)):
        plan = solve(*planning_task(domain, objects, renew(belief, stage, k), stage, name))
        if plan is None:
            return None
        step = plan_calls(plan)
        belief = progress(domain, objects, belief, step)
        calls += step
    return tuple(calls)

"""Plan over the part of a world a question can touch, with the whole world as the referee.

At household scale most objects have nothing to do with a given LC question ("is two tomatoes
on the plate still reachable after this call?"): a mug on a shelf only makes Fast Downward's
translator ground thousands more actions.
:func:`relevant_objects` keeps the objects a question can plausibly need; :func:`solve_relevant`
plans over them and refers every answer that is not a plan to the full task.

Why the verdict never changes. The knowledge-compiled PDDL (:mod:`nesyro.symbolic.pddl`) is
*monotone in objects*: every precondition and goal is a conjunction of positive atoms (``p``,
``not_p``, ``kw_p``) and object inequalities, with no negated or universally quantified
condition. Removing objects therefore only removes actions and facts, so a plan of the pruned
task is, step for step, a plan of the full one: "plan found" over the kept objects is "plan
found" over all of them. The converse does not hold (a pruned object may have been needed), so
an unsolvable pruned task, a timeout or an error is answered by the full task — unless
:func:`dead_goal` proves the goal unreachable from the belief alone. The answer is exactly the
full task's, and only its speed depends on how well the heuristic guesses.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from nesyro.symbolic.atoms import GLit, Lit, Obj
from nesyro.symbolic.belief import Belief, Truth
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain
from nesyro.symbolic.goals import GoalItem, Know, Subgoal
from nesyro.symbolic.pddl import planning_task
from nesyro.symbolic.planner import FastDownward, PlanFound, PlanResult, Unsolvable

#: A type with at most this many objects is kept whole (drawers, bins, switches: the things
#: plans use without any fact naming them, such as the switch that lights the room). Every
#: shipped environment but ``household-scale`` has at most 12 objects of a type, so there
#: nothing is pruned and every plan is the one the full task gives.
SMALL_TYPE = 16
#: An object named by more known facts than this is a hub (the table everything stands on):
#: its facts do not pull the other objects they name into the question.
HUB = 6


def relevant_objects(
    domain: Domain,
    objects: Sequence[Obj],
    belief: Belief,
    goal: Sequence[GoalItem],
    calls: Iterable[SkillCall] = (),
    named: Iterable[str] = (),
) -> tuple[Obj, ...]:
    """The objects a plan from ``belief`` to ``goal`` plausibly needs (a guess; see the module
    docstring for why a wrong guess costs time, never a verdict).

    Kept: what the goal, the calls and ``named`` name; every object a subgoal could be met
    with (of its type and not known to be of another category); every object of a type with
    at most :data:`SMALL_TYPE` objects; and, to a fixed point, the objects a known fact ties to
    a kept one, unless the kept one is a :data:`HUB`."""
    by_name = {o.name: o for o in objects}
    keep: set[str] = set(named)
    for g in goal:
        if isinstance(g, GLit | Know):
            keep.update(g.atom.args)
        elif isinstance(g, Subgoal):
            for x in domain.objects_of(objects, g.subject_type):
                if g.category is None or belief.value(
                    domain.identity_atom(x, g.category)
                ) is not Truth.FALSE:
                    keep.add(x)
            if g.target is not None:
                if g.target in domain.type_names:
                    keep.update(domain.objects_of(objects, g.target))
                else:
                    keep.add(g.target)
            if g.category is not None:
                keep.add(g.category)
    for c in calls:
        keep.update(c.args)
    counts = Counter(o.type for o in objects)
    keep.update(o.name for o in objects if counts[o.type] <= SMALL_TYPE)
    facts = [a for a in belief.true if a.args]
    degree = Counter(x for a in facts for x in set(a.args))
    frontier = set(keep)
    while frontier:
        new: set[str] = set()
        for a in facts:
            if any(x in frontier and degree[x] <= HUB for x in a.args):
                new.update(x for x in a.args if x not in keep)
        keep |= new
        frontier = new
    return tuple(sorted(by_name[n] for n in keep if n in by_name))


def dead_goal(domain: Domain, belief: Belief, goal: Sequence[GoalItem]) -> str | None:
    """Why a goal literal can never be made known, or None where this shallow test cannot
    tell. Sound: a literal is dead when it is not known and every skill effect that could make
    it known needs, once its arguments are bound by that literal, a precondition on a predicate
    no skill changes that is not known either (open a drawer known to be locked). That proves
    the knowledge-compiled task unsolvable without grounding the world — the same answer Fast
    Downward would give, so :func:`solve_relevant` need not refer such a question."""
    static = domain.static_predicates

    def dead(lt: Lit, binding: dict[str, str]) -> bool:
        if lt.predicate not in static or any(
            a.startswith("?") and a not in binding for a in lt.args
        ):
            return False
        return not belief.knows(lt.ground(binding))

    for g in goal:
        if not isinstance(g, GLit) or belief.knows(g):
            continue
        alive = False
        for skill in domain.skills:
            required = (*skill.pre, *(Lit(h.when.predicate, h.when.args, not h.when.positive)
                                      for h in skill.hazards))
            for e in skill.effects:
                if e.predicate != g.atom.predicate or e.positive != g.positive:
                    continue
                binding: dict[str, str] = {}
                if any(
                    (binding.setdefault(a, v) != v) if a.startswith("?") else a != v
                    for a, v in zip(e.args, g.atom.args, strict=True)
                ):
                    continue  # this effect cannot produce that atom
                if not any(dead(lt, binding) for lt in required):
                    alive = True
                    break
            if alive:
                break
        if not alive:
            return f"nothing can make {g} known: every way to it needs a fact that is not known"
    return None


@dataclass(frozen=True)
class RelevantResult:
    """The full task's answer, and how it was reached: ``kept`` objects of ``total`` planned
    over first; ``referred`` when the pruned task's answer was not a plan and the full task
    answered."""

    result: PlanResult
    kept: int
    total: int
    referred: bool
    planner_calls: int


def solve_relevant(
    planner: FastDownward,
    domain: Domain,
    objects: Sequence[Obj],
    belief: Belief,
    goal: Sequence[GoalItem],
    calls: Iterable[SkillCall] = (),
) -> RelevantResult:
    """Fast Downward on the relevant part of the task; the full task where that finds no plan.

    Only for questions whose answer is *whether* a plan exists: the plan returned may differ
    from the full task's own (a different tie among equally good plans)."""
    kept = relevant_objects(domain, objects, belief, goal, calls)
    if len(kept) < len(objects):
        res = planner.solve(*planning_task(domain, kept, belief, goal))
        if isinstance(res, PlanFound):
            return RelevantResult(res, len(kept), len(objects), False, 1)
        if isinstance(res, Unsolvable) and (why := dead_goal(domain, belief, goal)):
            return RelevantResult(Unsolvable(res.seconds, why), len(kept), len(objects), False, 1)
        full = planner.solve(*planning_task(domain, objects, belief, goal))
        return RelevantResult(full, len(kept), len(objects), True, 2)
    res = planner.solve(*planning_task(domain, objects, belief, goal))
    return RelevantResult(res, len(kept), len(objects), False, 1)


#: A world with more objects than this shows a writer only the part its instruction can touch
#: (:func:`prompt_objects`); every shipped world but ``household-scale`` is smaller, so their
#: prompts show everything.
PROMPT_WORLD_LIMIT = 40
_IRREGULAR = {"dice": "die", "knives": "knife", "shelves": "shelf", "leaves": "leaf"}


def _stems(text: str) -> set[str]:
    words = set(re.findall(r"[a-z]+", text.lower()))
    stems = set(words)
    for w in words:
        stems.add(_IRREGULAR.get(w, w))
        if w.endswith("es"):
            stems.add(w[:-2])
        if w.endswith("s"):
            stems.add(w[:-1])
    return stems


def mentioned_objects(
    domain: Domain, objects: Sequence[Obj], belief: Belief, text: str
) -> set[str]:
    """Objects an instruction names: by name ("tomato_2"), by a word of their name ("the top
    drawer", "the plate"), by their type ("a drawer"), or by what they look like ("the trash"
    for a cup that looks like trash)."""
    stems = _stems(text)
    out = {o.name for o in objects if o.name in text}
    for o in objects:
        parts = set(re.sub(r"_?\d+$", "", o.name).split("_"))
        if parts & stems or o.type in stems:
            out.add(o.name)
    look = domain.conventions.appearance
    if look is not None:
        out |= {a.args[0] for a in belief.true if a.predicate == look and a.args[1] in stems}
    return out


def prompt_objects(
    domain: Domain, objects: Sequence[Obj], belief: Belief, instruction: str
) -> tuple[Obj, ...]:
    """The objects a writer's prompt shows: all of them up to :data:`PROMPT_WORLD_LIMIT`;
    beyond it, those the instruction names and what :func:`relevant_objects` ties to them, so
    that a prompt does not grow with the house."""
    if len(objects) <= PROMPT_WORLD_LIMIT:
        return tuple(objects)
    named = mentioned_objects(domain, objects, belief, instruction)
    return relevant_objects(domain, objects, belief, (), named=named)

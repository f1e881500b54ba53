"""Task goals: what an instruction asks for, judged on the true state (GC and SR).

A goal is a conjunction of :class:`Subgoal` s such as "two objects that really are tomatoes
are on the plate" or "some drawer is open". Identity (the domain's
:attr:`~nesyro.symbolic.domain.Conventions.identity` predicate) is part of the goal — moving a
look-alike onto the plate does not count — which is why partial observability matters. The
same subgoals compile to existential PDDL goals (:mod:`nesyro.symbolic.pddl`), so the planner
can solve a task under full knowledge without anyone choosing which objects to use.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from itertools import combinations

from nesyro.symbolic.atoms import Atom, GLit, Obj
from nesyro.symbolic.domain import Domain, DomainError


@dataclass(frozen=True)
class Subgoal:
    """``count`` distinct objects of ``subject_type`` (really of ``category``, if given: the
    domain's identity predicate holds of the object and the category) satisfy
    ``relation``: unary ``relation(x)``, or binary ``relation(x, t)`` where ``target`` is an
    object name, or a type name meaning "some object of that type"."""

    relation: str
    subject_type: str
    count: int = 1
    category: str | None = None
    target: str | None = None
    text: str = ""

    def __str__(self) -> str:
        what = self.category or self.subject_type
        return self.text or f"{self.count} × {what} {self.relation} {self.target or ''}".strip()


@dataclass(frozen=True)
class Know:
    """A knowledge goal for probes: find out whether ``atom`` holds."""

    atom: Atom

    def __str__(self) -> str:
        return f"know whether {self.atom}"


@dataclass(frozen=True)
class Then:
    """An order inside a goal: the items after it are to be achieved after those before it.

    A goal without ``Then`` is a conjunction, as before. With it, the goal is a sequence of
    *stages* (:func:`stages`), each a conjunction that must hold at some moment, in order — BabyAI's
    "..., then ..." and "... after you ..." — while the end state need only satisfy the last.
    A later stage's named literals are to be made true after the earlier stages, even where
    they already hold ("pick up a ball, then open a door": BabyAI counts only a door opened
    after the pickup); see :func:`nesyro.symbolic.pddl.renew`."""

    def __str__(self) -> str:
        return "then"


GoalItem = Subgoal | GLit | Know | Then
Goal = tuple[GoalItem, ...]


def stages(goal: Sequence[GoalItem]) -> tuple[tuple[Subgoal | GLit | Know, ...], ...]:
    """The goal's stages in order (one stage for a plain conjunction); empty stages dropped."""
    out: list[tuple[Subgoal | GLit | Know, ...]] = []
    current: list[Subgoal | GLit | Know] = []
    for g in goal:
        if isinstance(g, Then):
            if current:
                out.append(tuple(current))
            current = []
        else:
            current.append(g)
    if current:
        out.append(tuple(current))
    return tuple(out)


def is_ordered(goal: Sequence[GoalItem]) -> bool:
    """True iff the goal has more than one stage."""
    return len(stages(goal)) > 1


def check_subgoal(domain: Domain, sg: Subgoal, objects: Iterable[Obj]) -> None:
    objects = tuple(objects)
    pred = domain.predicate(sg.relation)
    if pred.arity not in (1, 2):
        raise DomainError(f"subgoal relation {sg.relation!r} must be unary or binary")
    if sg.count < 1:
        raise DomainError(f"subgoal {sg}: count must be at least 1")
    if (pred.arity == 2) != (sg.target is not None):
        raise DomainError(
            f"subgoal {sg}: {sg.relation} needs {'a' if pred.arity == 2 else 'no'} target"
        )
    names = {o.name for o in (*domain.constants, *objects)}
    if sg.target and sg.target not in names and sg.target not in domain.type_names:
        raise DomainError(f"subgoal {sg}: target {sg.target!r} is neither an object nor a type")
    if sg.category is not None:
        if domain.conventions.identity is None:
            raise DomainError(
                f"subgoal {sg}: names category {sg.category!r}, but domain {domain.name!r} "
                "declares no identity predicate (Conventions.identity)"
            )
        if sg.category not in domain.categories(objects):
            raise DomainError(
                f"subgoal {sg}: unknown category {sg.category!r}; categories are: "
                f"{', '.join(domain.categories(objects)) or 'none'}"
            )


def _targets(domain: Domain, sg: Subgoal, objects: Sequence[Obj]) -> tuple[str, ...]:
    if sg.target is None:
        return ()
    if sg.target in domain.type_names:
        return domain.objects_of(objects, sg.target)
    return (sg.target,)


def satisfied_by(
    domain: Domain, sg: Subgoal, state: frozenset[Atom], objects: Sequence[Obj]
) -> tuple[str, ...]:
    """The subjects that satisfy the subgoal in a (true, complete) state."""
    subjects = domain.objects_of(objects, sg.subject_type)
    targets = _targets(domain, sg, objects)
    out = []
    for x in subjects:
        if sg.category and domain.identity_atom(x, sg.category) not in state:
            continue
        if sg.target is None:
            ok = Atom(sg.relation, (x,)) in state
        else:
            ok = any(Atom(sg.relation, (x, t)) in state for t in targets)
        if ok:
            out.append(x)
    return tuple(out)


def goal_conditions(
    domain: Domain, goal: Sequence[Subgoal], state: frozenset[Atom], objects: Sequence[Obj]
) -> tuple[bool, ...]:
    """One boolean per goal condition: a subgoal of count k contributes k conditions."""
    conds: list[bool] = []
    for sg in goal:
        n = len(satisfied_by(domain, sg, state, objects))
        conds.extend(i < n for i in range(sg.count))
    return tuple(conds)


def distinct_groundings(
    domain: Domain, sg: Subgoal, objects: Sequence[Obj]
) -> Iterable[tuple[str, ...]]:
    """Candidate subject tuples (used by writers that pick concrete objects)."""
    return combinations(domain.objects_of(objects, sg.subject_type), sg.count)

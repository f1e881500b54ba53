"""Three-valued beliefs and the observation history o≤t.

A belief knows an atom to be true, false, or does not know it. Predicates the robot always sees
in full (positions, the gripper, which drawers stand open) are *closed*: an atom of a closed
predicate that is not listed true is known false. Hidden predicates (locks, identities, drawer
contents, the light in a dark room) are known only atom by atom, as observations reveal them.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from enum import Enum
from typing import TYPE_CHECKING

from nesyro.symbolic.atoms import Atom, GLit

if TYPE_CHECKING:
    from nesyro.symbolic.atoms import Obj
    from nesyro.symbolic.calls import SkillCall
    from nesyro.symbolic.domain import Domain


class Truth(Enum):
    TRUE = "true"
    FALSE = "false"
    UNKNOWN = "unknown"


@dataclass(frozen=True)
class Observation:
    """What one step (or the reset) let the robot perceive.

    ``closed`` names predicates whose true atoms are listed *completely* in ``true``; for every
    other predicate only the atoms in ``true``/``false`` are learnt.
    """

    true: frozenset[Atom] = frozenset()
    false: frozenset[Atom] = frozenset()
    closed: frozenset[str] = frozenset()
    message: str = ""
    skill: str | None = None
    success: bool | None = None

    def to_json(self) -> dict[str, object]:
        return {
            "true": sorted(map(str, self.true)),
            "false": sorted(map(str, self.false)),
            "closed": sorted(self.closed),
            "message": self.message,
            "skill": self.skill,
            "success": self.success,
        }

    @classmethod
    def from_json(cls, data: dict[str, object]) -> Observation:
        def atoms(key: str) -> frozenset[Atom]:
            return frozenset(Atom.parse(s) for s in data.get(key, ()))  # type: ignore[union-attr]

        return cls(
            atoms("true"),
            atoms("false"),
            frozenset(data.get("closed", ())),  # type: ignore[arg-type]
            str(data.get("message", "")),
            data.get("skill"),  # type: ignore[arg-type]
            data.get("success"),  # type: ignore[arg-type]
        )


@dataclass(frozen=True)
class Belief:
    """The robot's knowledge after folding an observation history."""

    true: frozenset[Atom] = frozenset()
    false: frozenset[Atom] = frozenset()
    closed: frozenset[str] = frozenset()

    def value(self, atom: Atom) -> Truth:
        if atom in self.true:
            return Truth.TRUE
        if atom in self.false or atom.predicate in self.closed:
            return Truth.FALSE
        return Truth.UNKNOWN

    def knows(self, literal: GLit) -> bool:
        """True iff the literal is known to hold (an unknown literal is not a satisfied one)."""
        v = self.value(literal.atom)
        return v is (Truth.TRUE if literal.positive else Truth.FALSE)

    def unknown(self, atoms: Iterable[Atom]) -> tuple[Atom, ...]:
        return tuple(sorted(a for a in atoms if self.value(a) is Truth.UNKNOWN))

    def update(self, obs: Observation) -> Belief:
        """Later observations override earlier ones; closed predicates are replaced wholesale."""
        closed = self.closed | obs.closed
        true = {a for a in self.true if a.predicate not in obs.closed}
        false = {a for a in self.false if a.predicate not in obs.closed}
        true -= obs.false
        false -= obs.true
        true |= obs.true
        false |= {a for a in obs.false if a.predicate not in closed}
        return Belief(frozenset(true), frozenset(false), closed)

    def assume(self, literals: Iterable[GLit]) -> Belief:
        """A belief with the given literals taken as known (planning hypotheticals)."""
        true, false = set(self.true), set(self.false)
        for lit in literals:
            (true if lit.positive else false).add(lit.atom)
            (false if lit.positive else true).discard(lit.atom)
        return Belief(frozenset(true), frozenset(false), self.closed)

    @classmethod
    def complete(cls, state: frozenset[Atom], predicates: Iterable[str]) -> Belief:
        """Full knowledge of a true state: every predicate closed."""
        return cls(frozenset(state), frozenset(), frozenset(predicates))


@dataclass(frozen=True)
class History:
    """The observation history o≤t; hashable, so a belief can be cached per history."""

    observations: tuple[Observation, ...] = field(default_factory=tuple)

    def add(self, obs: Observation) -> History:
        return History((*self.observations, obs))

    def belief(self) -> Belief:
        b = Belief()
        for obs in self.observations:
            b = b.update(obs)
        return b

    def __len__(self) -> int:
        return len(self.observations)


def progress(
    domain: Domain, objects: Iterable[Obj], belief: Belief, calls: Iterable[SkillCall]
) -> Belief:
    """The belief after ``calls``, assuming each succeeds: its effects become known (what the
    code writer and validation expect them to do); sensed atoms stay as they are, since the
    outcome of a sensing call is not known before it runs."""
    objects = tuple(objects)
    for c in calls:
        belief = belief.assume(domain.ground(c.skill, c.args, objects).effects)
    return belief

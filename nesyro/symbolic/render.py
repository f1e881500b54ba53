"""Beliefs as text: for people (the CLI), for prompts, and for JSON output.

Only atoms that carry information are listed: true atoms, the false atoms of hidden predicates
that a reader could not have guessed (a lock known open; an item that looks like a tomato but is
not one), and unknown atoms of hidden predicates (what is missing). Every other atom is false.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from nesyro.symbolic.atoms import Atom, Obj
from nesyro.symbolic.belief import Belief, Truth
from nesyro.symbolic.domain import Domain


@dataclass(frozen=True)
class BeliefView:
    true: tuple[Atom, ...]
    learnt_false: tuple[Atom, ...]
    unknown: tuple[Atom, ...]

    def lines(self) -> list[str]:
        return (
            [str(a) for a in self.true]
            + [f"not {a}" for a in self.learnt_false]
            + [f"unknown {a}" for a in self.unknown]
        )

    def text(self) -> str:
        return "\n".join(self.lines())

    def to_json(self) -> dict[str, list[str]]:
        return {
            "true": [str(a) for a in self.true],
            "false": [str(a) for a in self.learnt_false],
            "unknown": [str(a) for a in self.unknown],
        }


def view(domain: Domain, objects: Sequence[Obj], belief: Belief) -> BeliefView:
    hidden = {p.name for p in domain.predicates if p.hidden}
    true, false, unknown = [], [], []
    for atom in domain.universe(objects):
        v = belief.value(atom)
        if v is Truth.TRUE:
            true.append(atom)
        elif atom.predicate in hidden:
            if v is Truth.UNKNOWN:
                unknown.append(atom)
            elif _informative_false(domain, belief, atom):
                false.append(atom)
    return BeliefView(tuple(true), tuple(false), tuple(unknown))


def _informative_false(domain: Domain, belief: Belief, atom: Atom) -> bool:
    assume = domain.predicate(atom.predicate).assume
    if isinstance(assume, str):
        return Atom(assume, atom.args) in belief.true
    return bool(assume) or len(atom.args) <= 1


def object_list(
    objects: Sequence[Obj],
    positions: Mapping[str, Sequence[float]] | None = None,
    descriptions: Mapping[str, str] | None = None,
) -> str:
    """The prompt's object list, with table positions and what the scene says of an object
    (its description: "still hot from the stove") where known."""
    out = []
    for o in sorted(objects):
        pos = (positions or {}).get(o.name)
        where = f" at ({pos[0]:.2f}, {pos[1]:.2f})" if pos else ""
        said = (descriptions or {}).get(o.name)
        out.append(f"{o.name} ({o.type}){where}" + (f": {said}" if said else ""))
    return "\n".join(out)

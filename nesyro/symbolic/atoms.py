"""Typed objects, ground atoms and literal templates.

Everything here is immutable and hashable so that states, beliefs and goals can key the planner
cache and be compared across runs (the pddlgym lesson).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass

_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
_ATOM = re.compile(r"^\s*([A-Za-z][A-Za-z0-9_]*)\s*\((.*)\)\s*$")


def check_name(name: str, what: str) -> str:
    """Names travel into PDDL, Python and Z3 alike: one conservative alphabet serves all."""
    if not _NAME.match(name):
        raise ValueError(
            f"{what} name {name!r} is not valid: use lower-case letters, digits and '_', "
            "starting with a letter"
        )
    return name


@dataclass(frozen=True, order=True)
class Obj:
    """A named object of the world with its (most specific) type."""

    name: str
    type: str

    def __str__(self) -> str:
        return f"{self.name} - {self.type}"


@dataclass(frozen=True, order=True)
class Atom:
    """A ground atom such as ``locked(drawer_top)``."""

    predicate: str
    args: tuple[str, ...] = ()

    def __str__(self) -> str:
        return f"{self.predicate}({', '.join(self.args)})"

    def pddl(self, prefix: str = "") -> str:
        inner = " ".join((prefix + self.predicate, *self.args))
        return f"({inner})"

    @classmethod
    def parse(cls, text: str) -> Atom:
        """Parse ``pred(a, b)`` or ``pred()``; the inverse of ``str``."""
        m = _ATOM.match(text)
        if not m:
            raise ValueError(f"cannot read atom {text!r}: write it as pred(arg1, arg2)")
        args = tuple(a.strip() for a in m.group(2).split(",") if a.strip())
        return cls(m.group(1), args)


@dataclass(frozen=True, order=True)
class GLit:
    """A ground literal: an atom or its negation."""

    atom: Atom
    positive: bool = True

    def __str__(self) -> str:
        return str(self.atom) if self.positive else f"not {self.atom}"

    def negate(self) -> GLit:
        return GLit(self.atom, not self.positive)

    def holds(self, state: frozenset[Atom]) -> bool:
        """Truth in a complete (closed-world) state."""
        return (self.atom in state) == self.positive


@dataclass(frozen=True)
class Lit:
    """A literal template over skill parameters (``?d``) and constants, grounded per call."""

    predicate: str
    args: tuple[str, ...] = ()
    positive: bool = True

    def variables(self) -> tuple[str, ...]:
        return tuple(a for a in self.args if a.startswith("?"))

    def ground(self, binding: Mapping[str, str]) -> GLit:
        try:
            args = tuple(binding[a] if a.startswith("?") else a for a in self.args)
        except KeyError as e:
            raise ValueError(f"literal {self} uses unbound variable {e.args[0]}") from None
        return GLit(Atom(self.predicate, args), self.positive)

    def __str__(self) -> str:
        body = f"{self.predicate}({', '.join(self.args)})"
        return body if self.positive else f"not {body}"


def lit(text: str) -> Lit:
    """Shorthand used by domain definitions: ``lit("not locked(?d)")``."""
    text = text.strip()
    positive = True
    if text.startswith("not "):
        positive, text = False, text[4:]
    atom = Atom.parse(text)
    return Lit(atom.predicate, atom.args, positive)


def lits(*texts: str) -> tuple[Lit, ...]:
    """Several :func:`lit` at once, the way a skill's ``pre``/``effects`` are written:
    ``lits("holding(?o)", "not hand_empty()")``."""
    return tuple(lit(t) for t in texts)

"""The words the offline writer reads instructions with: the generic :class:`Lexicon` type, the
plain-English words every domain shares (:data:`ENGLISH`) and the registry of domains' own.

A domain's vocabulary comes from the domain itself — its type, predicate, skill and object
names (:mod:`nesyro.offline.grammar` derives verbs from skill names and what a verb achieves
from the skill's effects). A lexicon only adds *synonyms*: other verbs for a skill ("toss" for
``throw_away``), other nouns for a type ("plate" for ``surface``), state and aspect words for
predicates, object adjectives, irregular plurals, and the phrases that state a condition
("in a dark room" → ``not lit()``). A domain package registers its lexicon with
:func:`register_lexicon`; this module imports no domain.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType

from nesyro.symbolic.atoms import Atom, GLit, lit
from nesyro.symbolic.domain import Domain, DomainError

__all__ = [
    "ACTIONS",
    "ENGLISH",
    "InstructionError",
    "Lexicon",
    "condition_literal",
    "lexicon_for",
    "plural",
    "register_lexicon",
]

#: The clause kinds every domain has, whatever its skills: ``move`` relocates things (the
#: relation comes from the destination's type), ``make`` takes a literal, ``find_out`` asks a
#: question. Any other verb names a skill of the domain and means what that skill achieves.
ACTIONS = ("move", "make", "find_out")

_MAPS = (
    "verbs",
    "separable",
    "placement",
    "default_targets",
    "nouns",
    "plurals",
    "numbers",
    "counts",
    "adjectives",
    "states",
    "aspects",
    "conditions",
    "contractions",
    "skill_aliases",
    "qualifiers",
    "synonyms",
)
_IDENT = re.compile(r"[a-z][a-z0-9_]*")


class InstructionError(ValueError):
    """An instruction the grammar cannot read; the one-line message names the word at fault."""


def _frozen_map(m: Mapping[str, object]) -> Mapping[str, object]:
    return MappingProxyType(dict(m))


@dataclass(frozen=True)
class Lexicon:
    """Synonyms of a domain's words and what they stand for (every field optional).

    Phrases are lower-case and space-separated. ``verbs`` map a phrase to an action of
    :data:`ACTIONS` or to a skill name. ``prepositions`` introduce a destination. ``separable``
    verbs take a particle after their object ("throw the trash *away*"): ``head -> (action,
    particles)``; the particle is optional when the head is also a verb. ``placement`` maps a
    destination type to the relation that putting something there achieves, where the skills'
    effects leave it ambiguous; ``default_targets`` maps an action to the type of the
    destination it implies. ``nouns`` map to types: a noun that is also an object's name
    ("plate") means that object; one also listed in ``kinds`` means any object of its type,
    never one named like it ("a door" for any hallway). ``states`` map probe words ("locked",
    "real") to predicates; ``aspects`` do the same after "the ... of". ``adjectives`` name
    objects ("top" -> ``drawer_top``). ``counters`` are unit nouns ("piece of"), ``counts`` unit
    nouns that carry a number ("a pair of" = 2). ``conditions`` map the words of a context ("in
    a *dark* room", "with the *lights off*") to the literal text it states (``"not lit()"``);
    ``place_nouns`` are the rooms such a context may name. ``skill_aliases``: names a model
    might wrongly give a skill (for the offline writer's mistakes). ``qualifiers`` are phrases
    after a noun that narrow what it names to the things of which a literal is known to hold
    ("the door *in front of you*" -> ``"lies(?x, front)"``, ``?x`` the thing). ``synonyms``
    map a word to the word the scene uses for it — a category, an object's name or another
    noun ("rubbish" -> "trash"); it is read as that word wherever it appears. ``requests`` are
    polite openers a clause may start with ("could you", "can you"); they say nothing.
    """

    verbs: Mapping[str, str] = field(default_factory=dict)
    separable: Mapping[str, tuple[str, tuple[str, ...]]] = field(default_factory=dict)
    prepositions: tuple[str, ...] = ()
    placement: Mapping[str, str] = field(default_factory=dict)
    default_targets: Mapping[str, str] = field(default_factory=dict)
    nouns: Mapping[str, str] = field(default_factory=dict)
    kinds: tuple[str, ...] = ()
    plurals: Mapping[str, str] = field(default_factory=dict)
    mass_nouns: tuple[str, ...] = ()
    counters: tuple[str, ...] = ()
    counts: Mapping[str, int] = field(default_factory=dict)
    numbers: Mapping[str, int] = field(default_factory=dict)
    universal: tuple[str, ...] = ()
    adjectives: Mapping[str, str] = field(default_factory=dict)
    states: Mapping[str, str] = field(default_factory=dict)
    aspects: Mapping[str, str] = field(default_factory=dict)
    conditions: Mapping[str, str] = field(default_factory=dict)
    place_nouns: tuple[str, ...] = ()
    fillers: tuple[str, ...] = ()
    contractions: Mapping[str, str] = field(default_factory=dict)
    skill_aliases: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    qualifiers: Mapping[str, str] = field(default_factory=dict)
    synonyms: Mapping[str, str] = field(default_factory=dict)
    requests: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in _MAPS:
            object.__setattr__(self, name, _frozen_map(getattr(self, name)))
        actions = [*self.verbs.values(), *(a for a, _ in self.separable.values())]
        bad = sorted({a for a in actions if not _IDENT.fullmatch(a)})
        if bad:
            raise ValueError(
                f"lexicon: verb action(s) {', '.join(map(repr, bad))} are neither one of "
                f"{', '.join(ACTIONS)} nor a skill name"
            )
        for text in self.conditions.values():
            condition_literal(text)  # a malformed literal fails here, at definition
        for phrase, text in self.qualifiers.items():
            if lit(text).variables() != ("?x",):
                raise ValueError(
                    f"lexicon: qualifier {phrase!r} must state a literal about ?x alone, "
                    f"e.g. 'lies(?x, front)', not {text!r}"
                )

    def over(self, base: Lexicon) -> Lexicon:
        """This lexicon layered over ``base``: its entries win, ``base`` fills the rest (maps
        merged; word lists joined, this lexicon's first, so its words are tried first)."""
        merged: dict[str, object] = {}
        for f in fields(self):
            mine, theirs = getattr(self, f.name), getattr(base, f.name)
            if f.name in _MAPS:
                merged[f.name] = {**mine, **{k: v for k, v in theirs.items() if k not in mine}}
            else:
                merged[f.name] = tuple(dict.fromkeys((*mine, *theirs)))
        return Lexicon(**merged)  # type: ignore[arg-type]

    def check(self, domain: Domain) -> None:
        """Every predicate, type and skill the lexicon names must exist in ``domain``."""
        preds, types = set(domain.predicate_names), set(domain.type_names)
        skills = set(domain.skill_names)
        actions = {*self.verbs.values(), *(a for a, _ in self.separable.values())}
        unknown = sorted(actions - set(ACTIONS) - skills) + sorted(set(self.skill_aliases) - skills)
        if unknown:
            raise DomainError(
                f"lexicon: unknown verb action {unknown[0]!r}: use {', '.join(ACTIONS)} or a "
                f"skill of {domain.name} ({', '.join(domain.skill_names)})"
            )
        for word, pred in (*self.placement.items(), *self.states.items(), *self.aspects.items()):
            if pred not in preds:
                raise DomainError(f"lexicon: {word!r} maps to unknown predicate {pred!r}")
        for kind, entries in (("condition", self.conditions), ("qualifier", self.qualifiers)):
            for word, text in entries.items():
                if lit(text).predicate not in preds:
                    raise DomainError(f"lexicon: {kind} {word!r} states unknown {text!r}")
        stray = sorted(set(self.kinds) - set(self.nouns))
        if stray:
            raise DomainError(f"lexicon: kind {stray[0]!r} is not one of the lexicon's nouns")
        for word, t in (*self.nouns.items(), *self.default_targets.items()):
            if t not in types:
                raise DomainError(f"lexicon: {word!r} maps to unknown type {t!r}")
        for t in self.placement:
            if t not in types:
                raise DomainError(f"lexicon: placement names unknown type {t!r}")


def condition_literal(text: str) -> GLit:
    """The ground literal a condition states (``"not lit()"``)."""
    lt = lit(text)
    if lt.variables():
        raise DomainError(f"lexicon: condition {text!r} must be ground")
    return GLit(Atom(lt.predicate, lt.args), lt.positive)


#: Plain English that every domain shares: verbs of relocation and questions, destination
#: prepositions, number words and quantities, fillers, contractions.
ENGLISH = Lexicon(
    verbs={
        "move": "move",
        "put": "move",
        "place": "move",
        "make": "make",
        "find out": "find_out",
        "check": "find_out",
        "determine": "find_out",
        "see": "find_out",
        "verify": "find_out",
        "test": "find_out",
        "learn": "find_out",
        "tell me": "find_out",
    },
    prepositions=(
        "on top of",
        "over onto",
        "over into",
        "over to",
        "across to",
        "onto",
        "on",
        "into",
        "in",
        "inside of",
        "inside",
        "to",
        "down into",
        "down onto",
        "down on",
        "down to",
        "down",
    ),
    counters=("piece", "bit"),
    counts={"pair": 2, "couple": 2, "dozen": 12},
    numbers={
        "a": 1,
        "an": 1,
        "one": 1,
        "single": 1,
        "two": 2,
        "three": 3,
        "four": 4,
        "five": 5,
        "six": 6,
        "seven": 7,
        "eight": 8,
        "nine": 9,
        "ten": 10,
    },
    universal=("all", "every", "each"),
    place_nouns=("room",),
    fillers=("please", "kindly", "carefully", "gently", "now", "really", "actually", "also"),
    requests=("could you", "can you", "would you", "will you", "i want you to",
              "i need you to", "i would like you to"),
    contractions={"what's": "what is", "it's": "it is", "that's": "that is"},
)

_LEXICONS: dict[str, Lexicon] = {}


def register_lexicon(domain_name: str, lexicon: Lexicon) -> None:
    """Make ``lexicon`` the synonyms of domains called ``domain_name`` (a domain package calls
    this when its domain is defined)."""
    _LEXICONS[domain_name] = lexicon


def lexicon_for(domain: Domain) -> Lexicon:
    """The registered lexicon of a domain; an empty one where it has none (the domain's own
    names and plain English still make a working vocabulary)."""
    return _LEXICONS.get(domain.name, Lexicon())


def plural(word: str, irregular: Mapping[str, str] | None = None) -> str:
    """English plural: irregular forms first, then the regular -s / -es / -ies rules."""
    if irregular and word in irregular:
        return irregular[word]
    if re.search(r"(s|x|z|ch|sh|o)$", word):
        return word + "es"
    if re.search(r"[^aeiou]y$", word):
        return word[:-1] + "ies"
    return word + "s"

"""A grammar for robot instructions over a domain's vocabulary: text in, goal items out.

The offline code writer must read instructions it has never seen — new phrasings, other objects
of the same domain — so this is a real grammar, not a table of sentences: a tokeniser and a
recursive-descent parser whose words come from three places. The *domain* supplies categories,
types and predicates; the *scene* supplies object names (``tomato_3``, ``paper_cup``) and the
fragments of those names ("the top drawer", "the lamp switch"); a :class:`Lexicon` — domain data,
kept next to the domain (``nesyro.domains.household.domain.LEXICON``) — supplies verbs, prepositions,
nouns, adjectives and state words and says which relation each stands for.

Grammar (``[x]`` optional, ``x*`` repeated, ``|`` alternatives)::

    instruction := [context [","]] clause (sep clause | context)* [punct]
    sep         := "," | ";" | "." | "and" | "then" | "," "and" ...
    context     := "in" [det] [DARK] [PLACE] | "with" det LIGHT ("off"|"out")
    clause      := MOVE np_list [context] prep np              -- relation from the target's type
                 | DISCARD np_list [PARTICLE] [prep np]        -- default target: the bin
                 | OPEN np_list | "pull" np_list "open"
                 | CLOSE np_list | "push" np_list ("closed"|"shut")
                 | SWITCH_ON [np] | "turn" np "on"
                 | "make" ATOM ["true"|"false"]
                 | FIND_OUT ("whether"|"if") question | FIND_OUT "which" np BE state
                 | FIND_OUT "what" (BE ("in"|"inside") np | np BE | np "contains")
                 | FIND_OUT "the" ASPECT ("of"|"on") np | INSPECT np_list | LOOK_IN np_list
    question    := ATOM | np BE ["not"] (STATE | [a] CATEGORY) ["or" ...]
    np_list     := np (("and"|",") np)*
    np          := [quant] OBJECT_NAME | [quant] [COUNTER "of"] MODIFIER* NOUN
    quant       := a | an | one | two | ... | DIGITS | the [number] | both | all [of] [the]

Quantities: a number is a count; a plural without a number ("dice", "the tomatoes", "all the
drawers") is ``count=None`` — "all believed candidates", resolved by the writer from its belief.
Errors are one line naming the word that was not understood and what would have been.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

from nesyro.symbolic.atoms import Atom, GLit, Obj
from nesyro.symbolic.belief import Belief, Truth
from nesyro.symbolic.domain import Domain, DomainError
from nesyro.symbolic.goals import IDENTITY, GoalItem, Know, Subgoal

__all__ = [
    "ACTIONS",
    "InstructionError",
    "Lexicon",
    "ParsedInstruction",
    "Token",
    "lexicon_for",
    "parse_instruction",
    "plural",
    "register_lexicon",
    "tokenize",
]

#: What a verb may mean. ``move``/``discard`` relocate items, ``open``/``close`` set the relation
#: named by ``Lexicon.relations``, ``switch_on`` makes the light atom true, ``make`` takes a
#: literal, and ``find_out``/``inspect``/``look_in`` ask knowledge questions (probes).
ACTIONS = (
    "move",
    "discard",
    "open",
    "close",
    "switch_on",
    "make",
    "find_out",
    "inspect",
    "look_in",
)
_BE = frozenset({"is", "are", "be"})
_SEPARATORS = frozenset({",", ";", ".", "and", "then", "!", "?", ":"})
_MAX_LIST = 16
_PRONOUNS = frozenset({"it", "them", "they"})
_QUESTION_WORDS = frozenset({"whether", "which", "what", "is", "are"})


class InstructionError(ValueError):
    """An instruction the grammar cannot read; the one-line message names the word at fault."""


def _frozen_map(m: Mapping[str, object]) -> Mapping[str, object]:
    return MappingProxyType(dict(m))


@dataclass(frozen=True)
class Lexicon:
    """The words of a domain and what they stand for.

    Phrases are lower-case, space-separated. ``separable`` verbs take a particle after their
    object ("throw the trash *away*", "pull the drawer *open*"): ``head -> (action, particles)``;
    the particle is optional when the head is also listed in ``verbs``. ``placement`` maps a
    destination's type (or a supertype) to the relation that putting something there achieves;
    ``relations`` maps ``open``/``close``/``switch_on``/``look_in`` to predicates. ``nouns`` map
    to types: a noun that is also an object's name ("plate") means that object. ``states``
    map probe words ("locked", "empty", "lit", "real") to predicates (``is_a`` for identity);
    ``aspects`` map "the lock of" / "the contents of" likewise. ``adjectives`` name objects
    ("top" -> ``drawer_top``); any fragment of an object's name works as a modifier too.
    """

    verbs: Mapping[str, str]
    separable: Mapping[str, tuple[str, tuple[str, ...]]] = field(default_factory=dict)
    prepositions: tuple[str, ...] = ("onto", "on", "into", "in", "inside", "to")
    placement: Mapping[str, str] = field(default_factory=dict)
    default_targets: Mapping[str, str] = field(default_factory=dict)
    relations: Mapping[str, str] = field(default_factory=dict)
    nouns: Mapping[str, str] = field(default_factory=dict)
    plurals: Mapping[str, str] = field(default_factory=dict)
    mass_nouns: tuple[str, ...] = ()
    counters: tuple[str, ...] = ()
    numbers: Mapping[str, int] = field(default_factory=dict)
    universal: tuple[str, ...] = ("all", "every", "each")
    adjectives: Mapping[str, str] = field(default_factory=dict)
    states: Mapping[str, str] = field(default_factory=dict)
    aspects: Mapping[str, str] = field(default_factory=dict)
    light_nouns: tuple[str, ...] = ()
    place_nouns: tuple[str, ...] = ()
    dark_words: tuple[str, ...] = ()
    fillers: tuple[str, ...] = ()
    contractions: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in (
            "verbs",
            "separable",
            "placement",
            "default_targets",
            "relations",
            "nouns",
            "plurals",
            "numbers",
            "adjectives",
            "states",
            "aspects",
            "contractions",
        ):
            object.__setattr__(self, name, _frozen_map(getattr(self, name)))
        bad = sorted(
            {a for a in self.verbs.values() if a not in ACTIONS}
            | {a for a, _ in self.separable.values() if a not in ACTIONS}
        )
        if bad:
            raise ValueError(f"lexicon: unknown verb action(s) {', '.join(bad)}; use {ACTIONS}")

    def check(self, domain: Domain) -> None:
        """Every predicate and type the lexicon names must exist in ``domain``."""
        preds = set(domain.predicate_names)
        for word, pred in (*self.relations.items(), *self.placement.items()):
            if pred not in preds:
                raise DomainError(f"lexicon: {word!r} maps to unknown predicate {pred!r}")
        for word, pred in (*self.states.items(), *self.aspects.items()):
            if pred not in preds:
                raise DomainError(f"lexicon: {word!r} maps to unknown predicate {pred!r}")
        types = set(domain.type_names)
        for word, t in (*self.nouns.items(), *self.default_targets.items()):
            if t not in types:
                raise DomainError(f"lexicon: {word!r} maps to unknown type {t!r}")
        for t in self.placement:
            if t not in types:
                raise DomainError(f"lexicon: placement names unknown type {t!r}")


_LEXICONS: dict[str, Lexicon] = {}


def register_lexicon(domain_name: str, lexicon: Lexicon) -> None:
    """Make ``lexicon`` the default for domains called ``domain_name``."""
    _LEXICONS[domain_name] = lexicon


def lexicon_for(domain: Domain) -> Lexicon:
    """The registered lexicon of a domain (the household one is built in)."""
    if domain.name not in _LEXICONS and domain.name == "household":
        from nesyro.domains.household.domain import LEXICON

        register_lexicon("household", LEXICON)
    try:
        return _LEXICONS[domain.name]
    except KeyError:
        raise InstructionError(
            f"no lexicon for domain {domain.name!r}; register one with register_lexicon "
            f"(known: {', '.join(sorted(_LEXICONS)) or 'none'})"
        ) from None


def plural(word: str, irregular: Mapping[str, str] | None = None) -> str:
    """English plural: irregular forms first, then the regular -s / -es / -ies rules."""
    if irregular and word in irregular:
        return irregular[word]
    if re.search(r"(s|x|z|ch|sh|o)$", word):
        return word + "es"
    if re.search(r"[^aeiou]y$", word):
        return word[:-1] + "ies"
    return word + "s"


# -- tokens --------------------------------------------------------------------------------
@dataclass(frozen=True)
class Token:
    """One token: ``word`` (letters, digits, ``_``), ``num``, ``atom`` (``pred(a, b)``) or
    ``punct``; ``index`` is its 1-based position, for error messages."""

    text: str
    kind: str
    index: int


_TOKEN = re.compile(
    r"(?P<atom>[a-z][a-z0-9_]*\s*\([a-z0-9_\s,]*\))"
    r"|(?P<word>[a-z0-9_]+(?:'[a-z]+)?)"
    r"|(?P<punct>[,;.!?:])"
    r"|(?P<space>\s+)"
    r"|(?P<bad>.)",
    re.DOTALL,
)


def tokenize(text: str, lexicon: Lexicon) -> tuple[Token, ...]:
    """Lower-case tokens; fillers ("please") dropped, contractions ("what's") expanded."""
    out: list[Token] = []
    for m in _TOKEN.finditer(text.lower().replace("-", " ")):
        kind = m.lastgroup
        value = m.group()
        if kind == "space":
            continue
        if kind == "bad":
            raise InstructionError(
                f"unexpected character {value!r} in {text.strip()!r}: use words, object names, "
                "digits and , ; ."
            )
        words: list[tuple[str, str]]
        if kind == "word" and "'" in value:
            if value not in lexicon.contractions:
                raise InstructionError(
                    f"cannot read {value!r} in {text.strip()!r}: write it out (e.g. 'what is')"
                )
            words = [(w, "word") for w in lexicon.contractions[value].split()]
        elif kind == "word" and value.isdigit():
            words = [(value, "num")]
        elif kind == "atom":
            words = [(re.sub(r"\s+", " ", value).replace("( ", "(").replace(" )", ")"), "atom")]
        else:
            words = [(value, str(kind))]
        for w, k in words:
            if k == "word" and w in lexicon.fillers:
                continue
            out.append(Token(w, k, len(out) + 1))
    return tuple(out)


# -- the parse result ----------------------------------------------------------------------
@dataclass(frozen=True)
class ParsedInstruction:
    """The goal an instruction asks for.

    ``goal`` holds :class:`Subgoal` (some objects of a kind satisfy a relation; ``count=None``
    means all believed candidates), :class:`GLit` (a named object's relation, or "the light is
    on") and :class:`Know` (find out an atom's value) items. ``dark_hint``: the instruction says
    the room is dark. ``probe``: every clause asks for knowledge or a probe-safe change.
    """

    goal: tuple[GoalItem, ...]
    dark_hint: bool
    probe: bool
    text: str


@dataclass(frozen=True)
class _NP:
    """A noun phrase, resolved against the scene."""

    text: str
    kind: str  # "named" | "set" | "light" | "place"
    names: tuple[str, ...] = ()
    type: str | None = None
    category: str | None = None
    count: int | None = 1
    candidates: tuple[str, ...] | None = None  # the set's members, where they can be known
    light: bool = False  # "the light", "the lamp": what a light question or switch-on is about


@dataclass(frozen=True)
class _Quant:
    count: int | None = None  # a number said out loud
    universal: bool = False  # all / every / both-style "the whole set"
    definite: bool = False
    said: str = ""


class _Parser:
    """Recursive descent over the tokens; one method per grammar rule."""

    def __init__(
        self,
        text: str,
        tokens: Sequence[Token],
        domain: Domain,
        objects: Sequence[Obj],
        lexicon: Lexicon,
        belief: Belief | None,
    ) -> None:
        self.text = text.strip()
        self.toks = list(tokens)
        self.pos = 0
        self.domain = domain
        self.lex = lexicon
        self.belief = belief
        self.objects = {o.name: o for o in objects if o.type != "category"}
        const = {c.name: c for c in domain.constants}
        self.categories = tuple(
            sorted(
                n
                for n, o in {**const, **{o.name: o for o in objects}}.items()
                if o.type == "category"
            )
        )
        self.identity_type = (
            domain.predicate(IDENTITY).params[0][1] if IDENTITY in domain.predicate_names else None
        )
        self.dark = False
        self.clause_start = 0
        self.last_subjects: tuple[_NP, ...] = ()
        # word forms
        self.cat_forms: dict[str, tuple[str, bool]] = {}
        for c in self.categories:
            self.cat_forms[c] = (c, False)
            if c not in lexicon.mass_nouns:
                self.cat_forms.setdefault(plural(c, lexicon.plurals), (c, True))
        self.noun_forms: dict[str, tuple[str, str, bool]] = {}
        for n, t in lexicon.nouns.items():
            self.noun_forms[n] = (n, t, False)
            self.noun_forms.setdefault(plural(n, lexicon.plurals), (n, t, True))
        self.counter_forms: dict[str, bool] = {}
        for c in lexicon.counters:
            self.counter_forms[c] = False
            self.counter_forms[plural(c, lexicon.plurals)] = True
        self.place_forms = {p for n in lexicon.place_nouns for p in (n, plural(n))}
        self.fragments: set[str] = {
            part
            for name in self.objects
            for part in name.split("_")
            if part and not part.isdigit() and len(part) > 1
        }
        phrases = [(tuple(p.split()), a) for p, a in lexicon.verbs.items()]
        self.verb_phrases = sorted(phrases, key=lambda pa: -len(pa[0]))
        self.preps = sorted((tuple(p.split()) for p in lexicon.prepositions), key=lambda p: -len(p))

    # -- token helpers ---------------------------------------------------------------------
    def peek(self, k: int = 0) -> Token | None:
        i = self.pos + k
        return self.toks[i] if i < len(self.toks) else None

    def word(self, k: int = 0) -> str | None:
        t = self.peek(k)
        return t.text if t is not None else None

    def at_end(self) -> bool:
        return self.pos >= len(self.toks)

    def accept(self, *words: str) -> str | None:
        w = self.word()
        if w is not None and w in words:
            self.pos += 1
            return w
        return None

    def accept_phrase(self, phrase: Sequence[str]) -> bool:
        n = len(phrase)
        if [t.text for t in self.toks[self.pos : self.pos + n]] == list(phrase):
            self.pos += n
            return True
        return False

    def span(self, start: int, end: int | None = None) -> str:
        return " ".join(t.text for t in self.toks[start : self.pos if end is None else end])

    def fail(self, problem: str, understood: str) -> InstructionError:
        return InstructionError(f"{problem} in {self.text!r}; understood here: {understood}")

    def fail_word(self, expected: str, understood: str) -> InstructionError:
        t = self.peek()
        if t is None:
            return self.fail(f"the instruction ends where {expected} should follow", understood)
        return self.fail(
            f"did not understand {t.text!r} (word {t.index}): expected {expected}", understood
        )

    # -- vocabulary listings for messages --------------------------------------------------
    def verbs_text(self) -> str:
        groups: dict[str, list[str]] = {}
        for phrase, action in self.lex.verbs.items():
            groups.setdefault(action, []).append(phrase)
        for head, (action, parts) in self.lex.separable.items():
            groups.setdefault(action, []).append(f"{head} ... {parts[0]}")
        shown = ["/".join(v[:4]) + ("/..." if len(v) > 4 else "") for v in groups.values()]
        return "verbs " + ", ".join(shown)

    def nouns_text(self) -> str:
        cats = [
            c if c in self.lex.mass_nouns else f"{c}/{plural(c, self.lex.plurals)}"
            for c in self.categories
        ]
        nouns = list(dict.fromkeys(self.lex.nouns))
        return (
            f"categories {', '.join(cats)}; kinds {', '.join(nouns)}; "
            f"objects {', '.join(sorted(self.objects))}"
        )

    def preps_text(self) -> str:
        return "destinations introduced by " + ", ".join(self.lex.prepositions)

    # -- top level ---------------------------------------------------------------------------
    def parse(self) -> ParsedInstruction:
        if not self.toks:
            raise InstructionError(
                "empty instruction: say what to do, e.g. 'move two tomatoes onto the plate'"
            )
        items: list[GoalItem] = []
        probe = True
        self.context()
        while self.accept(*_SEPARATORS):
            pass
        while not self.at_end():
            clause_items, clause_probe = self.clause()
            items.extend(clause_items)
            probe = probe and clause_probe
            seen_sep = False
            while True:
                if self.context():
                    continue
                if self.accept(*_SEPARATORS):
                    seen_sep = True
                    continue
                break
            if not self.at_end() and not seen_sep:
                if self.verb_at(self.pos) is not None:
                    continue  # "open drawer_top close drawer_middle": lenient run-on clauses
                raise self.fail_word(
                    "'and', ',' or the end of the instruction",
                    "clauses joined by and / then / , ; and 'in a dark room'",
                )
        if not items:
            raise InstructionError(f"no task found in {self.text!r}: say what to do with a verb")
        return ParsedInstruction(tuple(dict.fromkeys(items)), self.dark, probe, self.text)

    def context(self) -> bool:
        """``in a dark room`` / ``in the dark`` / ``with the lights off``: sets the dark hint."""
        start = self.pos
        if self.accept("in"):
            self.accept("a", "an", "the")
            dark = self.accept(*self.lex.dark_words) is not None
            place = self.accept(*self.place_forms) is not None
            if dark or place:
                self.dark = self.dark or dark
                return True
        elif self.accept("with"):
            self.accept("a", "the")
            if self.accept(*(n for w in self.lex.light_nouns for n in (w, plural(w)))) and (
                self.accept("off", "out")
            ):
                self.dark = True
                return True
        self.pos = start
        return False

    # -- clauses -------------------------------------------------------------------------------
    def verb_at(self, i: int) -> tuple[str, int, tuple[str, ...], bool] | None:
        """(action, words, particles, particle required) of the verb starting at token i."""
        words = [t.text for t in self.toks[i : i + 4] if t.kind == "word"]
        for phrase, action in self.verb_phrases:
            if tuple(words[: len(phrase)]) == phrase:
                sep = self.lex.separable.get(phrase[0]) if len(phrase) == 1 else None
                return action, len(phrase), sep[1] if sep else (), False
        if words and words[0] in self.lex.separable:
            action, particles = self.lex.separable[words[0]]
            return action, 1, particles, True
        if words and words[0] in _QUESTION_WORDS and "find_out" in self.lex.verbs.values():
            return "find_out", 0, (), False  # a bare question: "which drawers are locked?"
        return None

    def clause(self) -> tuple[list[GoalItem], bool]:
        start = self.pos
        self.clause_start = start
        verb = self.verb_at(self.pos)
        if verb is None:
            t = self.peek()
            assert t is not None
            if t.kind == "atom":
                raise self.fail_word(
                    "a verb before the atom (e.g. 'make ... true')", self.verbs_text()
                )
            raise self.fail(
                f"{t.text!r} (word {t.index}) is not a verb I know; an instruction starts "
                "with a verb",
                self.verbs_text(),
            )
        action, n, particles, required = verb
        self.pos += n
        if n == 0 and action == "find_out" and self.word() in _BE:  # "is drawer_top locked?"
            self.pos += 1
            np = self.subject("what to ask about")
            return self.state_question(np), True
        handler = getattr(self, f"clause_{action}")
        items, probe = handler(start, particles, required)
        return items, probe

    def particle(self, particles: Sequence[str], required: bool, verb: str) -> None:
        if particles and self.accept(*particles):
            return
        if required:
            raise self.fail_word(
                f"{' or '.join(repr(p) for p in particles)} after '{verb} ...'",
                f"'{verb} <object> {particles[0]}'",
            )

    def clause_move(
        self, start: int, particles: tuple[str, ...], required: bool
    ) -> tuple[list[GoalItem], bool]:
        verb = self.span(start)
        subjects = self.np_list("what to move")
        self.particle(particles, required, verb)
        self.context()
        if self.preposition():
            target = self.np("the destination")
        elif "move" in self.lex.default_targets:
            target = self.default_target(self.lex.default_targets["move"])
        else:
            raise self.fail_word(
                f"a destination after '{verb} {subjects[0].text}'", self.preps_text()
            )
        return self.relocate(subjects, target, verb), False

    def clause_discard(
        self, start: int, particles: tuple[str, ...], required: bool
    ) -> tuple[list[GoalItem], bool]:
        verb = self.span(start)
        subjects = self.np_list("what to throw away")
        self.particle(particles, required, verb)
        self.context()
        if self.preposition():
            target = self.np("the destination")
        else:
            default = self.lex.default_targets.get("discard")
            if default is None:
                raise self.fail_word(f"a destination after '{verb}'", self.preps_text())
            target = self.default_target(default)
        return self.relocate(subjects, target, verb), False

    def clause_open(
        self, start: int, particles: tuple[str, ...], required: bool
    ) -> tuple[list[GoalItem], bool]:
        verb = self.span(start)
        nps = self.np_list("what to open")
        self.particle(particles, required, verb)
        return self.set_relation(nps, "open", True, verb), False

    def clause_close(
        self, start: int, particles: tuple[str, ...], required: bool
    ) -> tuple[list[GoalItem], bool]:
        verb = self.span(start)
        nps = self.np_list("what to close")
        self.particle(particles, required, verb)
        return self.set_relation(nps, "close", False, verb), False

    def clause_switch_on(
        self, start: int, particles: tuple[str, ...], required: bool
    ) -> tuple[list[GoalItem], bool]:
        verb = self.span(start)
        pred = self.relation("switch_on")
        nps: list[_NP] = []
        if not self.at_end() and self.word() not in _SEPARATORS and not self.context_ahead():
            nps = self.np_list("the light or its switch")
        self.particle(particles, required, verb)
        switch_types = {t for w, t in self.lex.nouns.items() if w in self.lex.light_nouns}
        for np in nps:
            types = {np.type} if np.kind != "named" else {self.objects[n].type for n in np.names}
            if not np.light and (np.kind == "place" or not types <= switch_types):
                raise self.fail(
                    f"cannot {verb} {np.text!r}: only a light or its switch can be switched on",
                    f"'{verb} the light'",
                )
        arity = self.domain.predicate(pred).arity
        if arity == 0:
            items: list[GoalItem] = [GLit(Atom(pred, ()))]
        else:
            names = [n for np in nps for n in self.members(np, "switch on")]
            if not names:
                raise self.fail_word("which switch to turn on", self.nouns_text())
            items = [GLit(Atom(pred, (n,))) for n in names]
        return items, all(self.probe_achievable(g) for g in items)

    def clause_make(
        self, start: int, particles: tuple[str, ...], required: bool
    ) -> tuple[list[GoalItem], bool]:
        self.accept("sure")
        atom = self.atom("the literal to make true, e.g. 'make lit() true'")
        positive = self.accept("false") is None
        if positive:
            self.accept("true", "hold", "holds")
        g = GLit(atom, positive)
        return [g], self.probe_achievable(g)

    def clause_find_out(
        self, start: int, particles: tuple[str, ...], required: bool
    ) -> tuple[list[GoalItem], bool]:
        if self.accept("whether", "if"):
            return self.question(), True
        if self.accept("which"):
            np = self.subject("what to ask about")
            self.be()
            return self.state_question(np), True
        if self.accept("what"):
            if self.word() in _BE and self.word(1) in ("in", "inside"):
                self.pos += 2
                return self.knows(self.np_list("where to look"), self.relation("look_in")), True
            if self.accept(*_BE):  # "what is tomato_2"
                return self.knows(self.np_list("what to identify"), IDENTITY), True
            np = self.subject("what to ask about")
            if self.accept("contains", "contain", "holds", "hold"):
                return self.knows([np], self.relation("look_in")), True
            self.be()
            return self.knows([np], IDENTITY), True
        if self.word() == "the" and self.word(1) in self.lex.aspects:
            self.pos += 1
            pred = self.lex.aspects[str(self.accept(*self.lex.aspects))]
            if not self.accept("of", "on", "in"):
                raise self.fail_word("'of' or 'on'", "'the lock of drawer_top'")
            return self.knows(self.np_list("what to ask about"), pred), True
        if self.peek() is not None and self.peek().kind == "atom":  # type: ignore[union-attr]
            return [Know(self.atom("an atom"))], True
        raise self.fail_word(
            f"'whether', 'if', 'what' or 'the {'/'.join(self.lex.aspects) or 'lock'} of' after "
            f"'{self.span(start)}'",
            f"'{self.span(start)} whether drawer_top is locked', "
            f"'{self.span(start)} what is in drawer_top'",
        )

    def clause_inspect(
        self, start: int, particles: tuple[str, ...], required: bool
    ) -> tuple[list[GoalItem], bool]:
        return self.knows(self.np_list("what to inspect"), IDENTITY), True

    def clause_look_in(
        self, start: int, particles: tuple[str, ...], required: bool
    ) -> tuple[list[GoalItem], bool]:
        return self.knows(self.np_list("where to look"), self.relation("look_in")), True

    # -- questions ---------------------------------------------------------------------------
    def question(self) -> list[GoalItem]:
        t = self.peek()
        if t is not None and t.kind == "atom":
            items: list[GoalItem] = [Know(self.atom("an atom"))]
            self.accept("holds", "is")
            self.accept("true")
            self.or_not()
            return items
        np = self.subject("what to ask about")
        self.be()
        return self.state_question(np)

    def or_not(self) -> None:
        if self.word() == "or" and self.word(1) == "not":
            self.pos += 2

    def be(self) -> None:
        if not self.accept(*_BE):
            raise self.fail_word("'is' or 'are'", "'whether drawer_top is locked'")

    def state_question(self, np: _NP) -> list[GoalItem]:
        self.accept("not")
        items: list[GoalItem]
        if self.word() in self.lex.states:
            pred = self.lex.states[str(self.accept(*self.lex.states))]
            items = self.knows([np], pred)
        else:
            self.accept("a", "an")
            w = self.word()
            if w in self.cat_forms:
                self.pos += 1
                cat = self.cat_forms[w][0]
                members = self.members(np, "ask about")
                items = [Know(Atom(IDENTITY, (x, cat))) for x in members]
            else:
                raise self.fail_word(
                    "a state or a category",
                    f"states {', '.join(self.lex.states)}; categories {', '.join(self.categories)}",
                )
        while self.word() == "or":
            self.pos += 1
            if self.accept("not"):
                continue
            self.accept("a", "an")
            if not (self.accept(*self.lex.states) or self.accept(*self.cat_forms)):
                raise self.fail_word("a state after 'or'", ", ".join(self.lex.states))
        return items

    def knows(self, nps: Sequence[_NP], pred: str) -> list[GoalItem]:
        """Know-goals: ``pred(x)`` for every member (identity: every relevant category)."""
        p = self.domain.predicate(pred)
        out: list[GoalItem] = []
        for np in nps:
            if p.arity == 0:
                if not (np.light or np.kind == "place"):
                    raise self.fail(
                        f"{np.text!r} cannot be {_pred_word(pred)}: ask about the light or the "
                        "room",
                        f"'whether the room is {_pred_word(pred)}'",
                    )
                out.append(Know(Atom(pred, ())))
                continue
            if np.kind == "place":
                raise self.fail(f"{np.text!r} cannot be {_pred_word(pred)}", self.nouns_text())
            want = p.params[0][1]
            for x in self.members(np, "ask about"):
                xtype = self.objects[x].type
                if not self.domain.is_a_type(xtype, want):
                    raise self.fail(
                        f"{x} is {_a(xtype)}, so it cannot be {_pred_word(pred)} "
                        f"({pred} is about {_a(want)})",
                        f"{want}s: {', '.join(self.of_type(want))}",
                    )
                if pred == IDENTITY:
                    cats = (np.category,) if np.category else self.categories
                    out.extend(Know(Atom(IDENTITY, (x, c))) for c in cats)
                else:
                    out.append(Know(Atom(pred, (x,))))
        return out

    # -- relations ---------------------------------------------------------------------------
    def relation(self, action: str) -> str:
        try:
            return self.lex.relations[action]
        except KeyError:
            raise self.fail(
                f"this domain's lexicon gives no relation for '{action}'",
                ", ".join(self.lex.relations),
            ) from None

    def relocate(self, subjects: Sequence[_NP], target: _NP, verb: str) -> list[GoalItem]:
        if target.kind == "named":
            if len(target.names) != 1:
                raise self.fail(
                    f"{target.text!r} names {len(target.names)} places; put things in one place",
                    "one destination per clause",
                )
            dest, dest_type, dest_is_obj = target.names[0], self.objects[target.names[0]].type, True
        elif target.kind == "set" and target.type is not None:
            if target.count != 1:
                raise self.fail(f"{target.text!r}: say a single destination", "'onto the plate'")
            dest, dest_type, dest_is_obj = target.type, target.type, False
        else:
            raise self.fail(f"{target.text!r} is not a place to put things", self.preps_text())
        rel = next(
            (
                self.lex.placement[t]
                for t in self.domain.supertypes(dest_type)
                if t in self.lex.placement
            ),
            None,
        )
        if rel is None:
            kinds = ", ".join(self.lex.placement)
            raise self.fail(
                f"cannot {verb} things into {target.text!r}: it is {_a(dest_type)}, and things go "
                f"onto or into a {kinds.replace(', ', ' / ')}",
                self.preps_text(),
            )
        want = self.domain.predicate(rel).params[0][1]
        items: list[GoalItem] = []
        for np in subjects:
            if np.kind == "named":
                for x in np.names:
                    xtype = self.objects[x].type
                    if not self.domain.is_a_type(xtype, want):
                        raise self.fail(
                            f"cannot {verb} {x}: it is {_a(xtype)}, not {_a(want)}",
                            f"{want}s: {', '.join(self.of_type(want))}",
                        )
                    if not dest_is_obj:
                        options = self.domain.objects_of(self.objects.values(), dest)
                        raise self.fail(
                            f"{target.text!r} names no single {dest} for {x}: say which "
                            f"({', '.join(options)})",
                            f"'{verb} {x} into {options[0]}'" if options else self.nouns_text(),
                        )
                    items.append(GLit(Atom(rel, (x, dest))))
            elif np.kind == "set" and np.type is not None:
                if not self.domain.is_a_type(np.type, want):
                    raise self.fail(
                        f"cannot {verb} {np.text!r}: {np.type}s are not {want}s", self.nouns_text()
                    )
                items.append(
                    _subgoal(rel, np.type, np.count, np.category, dest, self.clause_text())
                )
            else:
                raise self.fail(f"cannot {verb} {np.text!r}", self.nouns_text())
        return items

    def set_relation(
        self, nps: Sequence[_NP], action: str, positive: bool, verb: str
    ) -> list[GoalItem]:
        rel = self.relation(action)
        want = self.domain.predicate(rel).params[0][1]
        items: list[GoalItem] = []
        for np in nps:
            if np.kind in ("light", "place") and np.type is None:
                raise self.fail(f"cannot {verb} {np.text!r}", self.nouns_text())
            types = [self.objects[n].type for n in np.names] if np.kind == "named" else [np.type]
            for t in types:
                if t is None or not self.domain.is_a_type(t, want):
                    options = ", ".join(self.domain.objects_of(self.objects.values(), want))
                    raise self.fail(
                        f"cannot {verb} {np.text!r}: it is {_a(t or 'thing')}, only {want}s can "
                        f"be {'opened' if positive else 'closed'}",
                        f"{want}s: {options}",
                    )
            if np.kind == "named":
                items.extend(GLit(Atom(rel, (x,)), positive) for x in np.names)
            elif positive:
                items.append(
                    _subgoal(rel, str(np.type), np.count, np.category, None, self.clause_text())
                )
            else:
                items.extend(GLit(Atom(rel, (x,)), False) for x in self.closable(np, rel, verb))
        return items

    def closable(self, np: _NP, rel: str, verb: str) -> tuple[str, ...]:
        """Which members of a set "close the drawer(s)" means: all of them, or the open ones."""
        members = np.candidates or ()
        if np.count is None:
            return members
        if self.belief is not None:
            opened = tuple(x for x in members if self.belief.value(Atom(rel, (x,))) is Truth.TRUE)
            if len(opened) == np.count:
                return opened
        if len(members) == np.count:
            return members
        raise self.fail(
            f"{np.text!r}: say which to {verb} ({', '.join(members)})",
            f"'{verb} {members[0] if members else 'drawer_top'}'",
        )

    def probe_achievable(self, g: GLit) -> bool:
        return any(
            s.probe_safe
            and any(e.predicate == g.atom.predicate and e.positive == g.positive for e in s.effects)
            for s in self.domain.skills
        )

    def clause_text(self) -> str:
        return self.span(self.clause_start)

    # -- noun phrases ------------------------------------------------------------------------
    def preposition(self) -> bool:
        return any(self.accept_phrase(p) for p in self.preps)

    def context_ahead(self) -> bool:
        start = self.pos
        saved = self.dark
        found = self.context()
        self.pos, self.dark = start, saved
        return found

    def default_target(self, type_name: str) -> _NP:
        names = self.domain.objects_of(self.objects.values(), type_name)
        if len(names) == 1:
            return _NP(names[0], "named", names=names)
        return _NP(f"a {type_name}", "set", type=type_name, count=1, candidates=names)

    def np_list(self, role: str) -> list[_NP]:
        if self.word() in _PRONOUNS:  # "check drawer_top and open it"
            if not self.last_subjects:
                raise self.fail_word(
                    f"{role} (nothing named earlier for {self.word()!r})", self.nouns_text()
                )
            self.pos += 1
            return list(self.last_subjects)
        nps = self.np_list_new(role)
        self.last_subjects = tuple(nps)
        return nps

    def subject(self, role: str) -> _NP:
        """One noun phrase that later pronouns may refer to."""
        nps = self.np_list(role) if self.word() in _PRONOUNS else [self.np(role)]
        if len(nps) != 1:
            raise self.fail(f"ask about one thing at a time, not {self.word()!r}", role)
        self.last_subjects = tuple(nps)
        return nps[0]

    def np_list_new(self, role: str) -> list[_NP]:
        nps = [self.np(role)]
        while self.word() in ("and", ",") and len(nps) < _MAX_LIST:
            nxt = self.peek(1)
            if nxt is None or nxt.text in _SEPARATORS or self.verb_at(self.pos + 1) is not None:
                break
            start = self.pos
            self.pos += 1
            if self.context_ahead() or self.word() in {p[0] for p in self.preps}:
                self.pos = start
                break
            nps.append(self.np(role))
        return nps

    def quantifier(self) -> _Quant:
        start = self.pos
        if self.accept(*self.lex.universal):
            self.accept("of")
            self.accept("the")
            return _Quant(None, True, True, self.span(start))
        if self.accept("both"):
            self.accept("of")
            self.accept("the")
            return _Quant(2, False, True, self.span(start))
        definite = self.accept("the", "this", "that", "these", "those") is not None
        t = self.peek()
        if t is not None and t.kind == "num":
            self.pos += 1
            n = int(t.text)
            if n < 1:
                raise self.fail(f"cannot act on {n} things", "a positive count")
            return _Quant(n, False, definite, self.span(start))
        if (
            t is not None
            and t.text in self.lex.numbers
            and not (definite and t.text in ("a", "an"))
        ):
            self.pos += 1
            return _Quant(self.lex.numbers[t.text], False, definite, self.span(start))
        return _Quant(None, False, definite, self.span(start))

    def object_name_at(self) -> tuple[str, int] | None:
        """The longest run of 1-3 words that spells an object's name (``paper cup``)."""
        words: list[str] = []
        for t in self.toks[self.pos : self.pos + 3]:
            if t.kind not in ("word", "num"):
                break
            words.append(t.text)
        for n in range(len(words), 0, -1):
            name = "_".join(words[:n])
            if name in self.objects and (n > 1 or name not in self.lex.nouns):
                return name, n
        return None

    def np(self, role: str) -> _NP:
        start = self.pos
        q = self.quantifier()
        found = self.object_name_at()
        if found is not None:
            name, n = found
            self.pos += n
            if q.count is not None and q.count != 1:
                raise self.fail(f"{self.span(start)!r}: {name} is one object", f"'{name}'")
            return _NP(self.span(start), "named", names=(name,))
        w = self.word()
        # "piece(s) of trash"
        if w in self.counter_forms and self.word(1) == "of" and self.word(2) in self.cat_forms:
            is_plural = self.counter_forms[w]
            self.pos += 2
            cat = self.cat_forms[str(self.word())][0]
            self.pos += 1
            return self.category_np(start, q, cat, is_plural)
        # modifiers and a head noun
        run: list[str] = []
        for t in self.toks[self.pos :]:
            if t.kind != "word" or not self.is_np_word(t.text):
                break
            run.append(t.text)
        heads = [i for i, x in enumerate(run) if self.is_noun(x)]
        if not heads and run:
            parts = set(run)
            owners = [x for x in self.objects if parts <= set(x.split("_"))]
            if len(owners) == 1:  # "the cup" -> paper_cup
                self.pos += len(run)
                return _NP(self.span(start), "named", names=(owners[0],))
        if not heads:
            if w is None:
                raise self.fail_word(role, self.nouns_text())
            if run:
                raise self.fail(
                    f"{w!r} (word {self.peek().index}) needs a noun after it, e.g. "  # type: ignore[union-attr]
                    f"'the {w} drawer'",
                    self.nouns_text(),
                )
            raise self.fail(
                f"{w!r} (word {self.peek().index}) is not an object, category or kind of "  # type: ignore[union-attr]
                f"thing here (expected {role})",
                self.nouns_text(),
            )
        h = heads[-1]
        modifiers, head = run[:h], run[h]
        self.pos += h + 1
        if head in self.cat_forms:
            cat, is_plural = self.cat_forms[head]
            if modifiers:
                raise self.fail(
                    f"cannot tell which {head} {' '.join(modifiers)!r} means; name the objects "
                    f"(e.g. {cat}_1)",
                    self.nouns_text(),
                )
            return self.category_np(start, q, cat, is_plural, mass=cat in self.lex.mass_nouns)
        if head in self.place_forms and head not in self.noun_forms:
            return _NP(self.span(start), "place")
        noun, type_name, is_plural = self.noun_forms[head]
        return self.type_np(start, q, noun, type_name, is_plural, modifiers)

    def is_noun(self, w: str) -> bool:
        return w in self.cat_forms or w in self.noun_forms or w in self.place_forms

    def is_np_word(self, w: str) -> bool:
        return (
            self.is_noun(w)
            or w in self.lex.adjectives
            or (w in self.fragments and w not in self.lex.prepositions)
        )

    def count_of(self, q: _Quant, is_plural: bool, text: str, mass: bool = False) -> int | None:
        if q.count is not None:
            if q.count > 1 and not is_plural and not mass:
                raise self.fail(f"{text!r}: use the plural after {q.said!r}", "'two tomatoes'")
            if q.count == 1 and is_plural and not q.universal:
                raise self.fail(f"{text!r}: use the singular after {q.said!r}", "'one tomato'")
            return q.count
        if q.universal or is_plural:
            return None
        if mass and not q.definite and not q.said:
            return None
        return 1

    def category_np(
        self, start: int, q: _Quant, cat: str, is_plural: bool, mass: bool = False
    ) -> _NP:
        text = self.span(start)
        if self.identity_type is None:
            raise self.fail(f"{text!r}: this domain has no categories", self.nouns_text())
        count = self.count_of(q, is_plural, text, mass)
        candidates: tuple[str, ...] | None = None
        if self.belief is not None:  # what looks like one, or is known to be one
            looks = self.domain.predicate(IDENTITY).assume
            candidates = tuple(
                x
                for x in self.domain.objects_of(self.objects.values(), self.identity_type)
                if self.belief.value(Atom(IDENTITY, (x, cat))) is Truth.TRUE
                or (
                    isinstance(looks, str)
                    and self.belief.value(Atom(looks, (x, cat))) is Truth.TRUE
                )
            )
        return _NP(
            text, "set", type=self.identity_type, category=cat, count=count, candidates=candidates
        )

    def type_np(
        self,
        start: int,
        q: _Quant,
        noun: str,
        type_name: str,
        is_plural: bool,
        modifiers: Sequence[str],
    ) -> _NP:
        text = self.span(start)
        all_of_type = self.domain.objects_of(self.objects.values(), type_name)
        light = noun in self.lex.light_nouns
        generic = noun == type_name or noun in _GENERIC_NOUNS or light
        candidates = all_of_type if generic else tuple(self.objects_named_like(noun, type_name))
        specific = not generic
        if not candidates and not light:
            others = ", ".join(all_of_type) or "none"
            raise self.fail(
                f"there is no {noun} here (the {type_name}s are: {others})", self.nouns_text()
            )
        for m in modifiers:
            if m in self.lex.adjectives:
                name = self.lex.adjectives[m]
                narrowed = tuple(x for x in candidates if x == name)
            elif self.noun_forms.get(m, (None, None, None))[1] == type_name:
                continue  # "light switch", "lamp switch": a compound noun, not a filter
            else:
                narrowed = tuple(x for x in candidates if m in x.split("_"))
            if not narrowed:
                raise self.fail(
                    f"no {noun} here is {m!r} (the {noun}s are: {', '.join(candidates) or 'none'})",
                    self.nouns_text(),
                )
            candidates, specific = narrowed, True
        count = self.count_of(q, is_plural, text)
        if not candidates:  # "the light" in a scene without a switch: still a light question
            return _NP(text, "set", type=type_name, count=count, candidates=(), light=light)
        if count is not None and count > len(candidates):
            raise self.fail(
                f"{text!r}: there are only {len(candidates)} here", ", ".join(candidates)
            )
        if specific or len(candidates) == 1:
            if count is None or count == len(candidates):
                return _NP(text, "named", names=candidates, light=light)
            raise self.fail(f"{text!r}: say which ({', '.join(candidates)})", ", ".join(candidates))
        return _NP(text, "set", type=type_name, count=count, candidates=candidates, light=light)

    def of_type(self, type_name: str) -> tuple[str, ...]:
        return self.domain.objects_of(self.objects.values(), type_name)

    def objects_named_like(self, noun: str, type_name: str) -> list[str]:
        """Objects of the type whose name is the noun or contains it as a part (``bin``)."""
        objs = self.domain.objects_of(self.objects.values(), type_name)
        return [x for x in objs if x == noun or noun in x.split("_")]

    def members(self, np: _NP, verb: str) -> tuple[str, ...]:
        """The objects a question is about: named ones, or every candidate of a set (asking
        about all look-alikes is what "is the tomato real?" needs, and it is harmless)."""
        if np.kind == "named":
            return np.names
        if np.candidates is None:
            raise self.fail(
                f"cannot tell which objects {np.text!r} means without a belief; name them",
                self.nouns_text(),
            )
        if not np.candidates:
            raise self.fail(f"nothing here is {np.text!r} to {verb}", self.nouns_text())
        return np.candidates

    def atom(self, what: str) -> Atom:
        t = self.peek()
        if t is None or t.kind != "atom":
            raise self.fail_word(what, "atoms written pred(arg, ...)")
        self.pos += 1
        atom = Atom.parse(t.text)
        try:
            pred = self.domain.predicate(atom.predicate)
        except DomainError as e:
            raise self.fail(f"{t.text!r}: {e}", "the domain's predicates") from None
        if len(atom.args) != pred.arity:
            raise self.fail(
                f"{t.text!r}: {pred.name} takes {pred.arity} arguments",
                f"{pred.name}({', '.join(v.lstrip('?') for v, _ in pred.params)})",
            )
        known = {**self.objects, **{c.name: c for c in self.domain.constants}}
        for a, (_, ptype) in zip(atom.args, pred.params, strict=True):
            if a not in known:
                raise self.fail(f"{t.text!r}: unknown object {a!r}", self.nouns_text())
            if not self.domain.is_a_type(known[a].type, ptype):
                raise self.fail(
                    f"{t.text!r}: {a} is {_a(known[a].type)}, not {_a(ptype)}", f"{ptype}s"
                )
        return atom


#: Nouns that name a whole type rather than one object ("thing", "object").
_GENERIC_NOUNS = frozenset({"thing", "object", "item", "location", "place"})


def _subgoal(
    relation: str,
    subject_type: str,
    count: int | None,
    category: str | None,
    target: str | None,
    text: str,
) -> Subgoal:
    """A subgoal whose ``count`` may be None: "all believed candidates", for the writer to
    resolve from its belief (the one place a Subgoal carries no number)."""
    return Subgoal(relation, subject_type, count, category, target, text)  # type: ignore[arg-type]


def _a(word: str) -> str:
    return f"an {word}" if word[:1] in "aeiou" else f"a {word}"


def _pred_word(pred: str) -> str:
    return pred.replace("_", " ")


def parse_instruction(
    text: str,
    domain: Domain,
    objects: Iterable[Obj],
    lexicon: Lexicon | None = None,
    belief: Belief | None = None,
) -> ParsedInstruction:
    """Parse an instruction into goal items over ``domain`` and the scene's ``objects``.

    ``belief`` is optional: it lets probe questions about a category ("inspect the tomatoes")
    find the items that look like one, and "close the drawer" find the open one.
    Raises :class:`InstructionError` (one line) when a word is not understood.
    """
    lexicon = lexicon if lexicon is not None else lexicon_for(domain)
    lexicon.check(domain)
    tokens = tokenize(text, lexicon)
    return _Parser(text, tokens, domain, tuple(objects), lexicon, belief).parse()

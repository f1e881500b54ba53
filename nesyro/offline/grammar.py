"""A grammar for robot instructions over any domain's vocabulary: text in, goal items out.

The offline code writer must read instructions it has never seen — new phrasings, other objects,
other domains — so this is a real grammar, not a table of sentences: a tokeniser and a
recursive-descent parser whose words come from four places (:func:`vocabulary`). The *domain*
supplies types (nouns), predicates (states: ``locked``, ``drawer_open`` -> "open"), skills
(verbs: ``switch_on`` -> "switch on" / "turn ... on") and, through ``Domain.conventions``, which
predicate is identity and which type holds the categories; the *scene* supplies object names and
the fragments of those names ("the top drawer"); plain English (:data:`ENGLISH`) supplies
relocation and question verbs, prepositions and numbers; the domain's optional
:class:`~nesyro.offline.lexicon.Lexicon` adds synonyms.

What a verb asks for is read off the skills, not listed: a skill's purpose is its first effect,
so a skill whose effect makes ``rel(x, t)`` true serves "VERB x (prep t)", one that makes
``p(x)`` true serves "VERB x", one that makes a nullary atom true serves "VERB [the thing]", and
a sensing skill serves "VERB x" as a question. Relocation verbs take the relation from the
destination's type: the one binary relation onto that type some skill's effect achieves.

Grammar (``[x]`` optional, ``x*`` repeated, ``|`` alternatives)::

    instruction := [context [","]] clause (sep clause | context)* [punct]
    sep         := "," | ";" | "." | "and" | "then" | "," "and" ... | "after you" | "before you"
                   -- "then" / "before you": what follows comes after; "after you": before
    context     := ("in" | "with") [det] [CONDITION] [PLACE]     -- a stated condition (hint)
    clause      := MOVE np_list [context] prep np                -- relation from the target's type
                 | SKILL_VERB np_list [PARTICLE] [[context] prep np]   -- the skill's purpose
                 | SKILL_VERB [np] [PARTICLE]                   -- a nullary purpose
                 | "make" ATOM ["true"|"false"]
                 | FIND_OUT ("whether"|"if") question | FIND_OUT "which" np BE state
                 | FIND_OUT "what" (BE ("in"|"inside") np | np BE | np "contains")
                 | FIND_OUT "the" ASPECT ("of"|"on") np | SENSING_VERB np_list
    question    := ATOM | np BE ["not"] (STATE | [a] CATEGORY) ["or" ...]
    np_list     := np (("and"|",") np)*
    np          := [quant] OBJECT_NAME | [quant] [UNIT "of"] MODIFIER* NOUN
    quant       := a | an | one | two | ... | DIGITS | the [number] | number "of" [the]
                 | both [of] [the] | all [of] [the] | some | any

Modifiers are adjectives, fragments of object names and categories ("a <category> <type>").
Quantities: a number is a count ("a pair of" and "two of the <things>" are two); a plural
without a number ("the <things>", "all the <things>", "some <things>") is ``count=None`` — "all
believed candidates", resolved by the writer from its belief. Errors are one line naming the
word that was not understood and what would have been.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from nesyro.offline.lexicon import (
    ENGLISH,
    InstructionError,
    Lexicon,
    condition_literal,
    lexicon_for,
    plural,
)
from nesyro.symbolic.atoms import Atom, GLit, Lit, Obj, lit
from nesyro.symbolic.belief import Belief, Truth
from nesyro.symbolic.domain import Domain, DomainError, Skill
from nesyro.symbolic.goals import GoalItem, Know, Subgoal, Then

__all__ = [
    "InstructionError",
    "ParsedInstruction",
    "Token",
    "parse_instruction",
    "tokenize",
    "vocabulary",
]

_BE = frozenset({"is", "are", "be"})
_SEPARATORS = frozenset({",", ";", ".", "and", "then", "!", "?", ":"})
_MAX_LIST = 16
_PRONOUNS = frozenset({"it", "them", "they"})
_QUESTION_WORDS = frozenset({"whether", "which", "what", "is", "are"})
#: Words that may follow a verb's object as its particle ("switch the stove *on*").
_PARTICLES = frozenset({"on", "off", "away", "out", "up", "down"})
#: First words of a skill doc that are not its verb ("The ...", "If ...").
_NOT_VERBS = frozenset(
    {"the", "this", "that", "these", "when", "if", "while", "only", "once", "then", "robot",
     "gripper", "arm", "you", "it", "its", "one", "all", "each", "any", "for", "with", "not"}
)  # fmt: skip
#: Plain-English verbs that mean the same as a skill-derived one ("turn on" = "switch on").
_ALIASES: Mapping[str, tuple[str, ...]] = {
    "switch on": ("turn on",),
    "turn on": ("switch on",),
    "switch off": ("turn off",),
    "turn off": ("switch off",),
    "close": ("shut",),
    "pick": ("pick up",),
}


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
    """Lower-case tokens; fillers ("please") dropped, contractions ("what's") expanded,
    synonyms ("rubbish") read as the scene's word ("trash")."""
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
        elif kind == "word" and value in lexicon.synonyms:
            words = [(w, "word") for w in lexicon.synonyms[value].split()]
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


# -- the vocabulary --------------------------------------------------------------------------
def vocabulary(domain: Domain, lexicon: Lexicon | None = None) -> Lexicon:
    """The words the grammar reads ``domain``'s instructions with: ``lexicon`` (by default the
    domain's registered synonyms), over plain English, over what the domain's own names give —
    type names as nouns; skill names as verbs (``open_drawer`` -> "open", ``switch_on`` ->
    "switch on" and "switch ... on"), and the first words of skill docs ("Grasp item o ...");
    the rest of a scene-fact skill's name as a noun for its parameter ("light" in
    ``turn_on_light(?w: switch)``); predicate names as states (``drawer_open`` -> "open"); and
    for each destination type the one relation some skill's effect achieves there."""
    lex = (lexicon if lexicon is not None else lexicon_for(domain)).over(ENGLISH)
    return lex.over(_derived(domain, lex))


def _derived(domain: Domain, lex: Lexicon) -> Lexicon:
    conv = domain.conventions
    roles = {conv.identity, conv.appearance}
    nouns = {t: t for t in domain.type_names if t != conv.category_type}
    for s in domain.skills:  # turn_on_light(?w: switch) makes lit() true: "light" is the switch
        p = _purpose(s)
        if p is not None and not p.args and len(s.params) == 1:
            for w in s.name.split("_")[1:]:
                if w not in _PARTICLES and w not in lex.nouns:
                    nouns.setdefault(w, s.params[0][1])
    nounish = set(nouns) | set(lex.nouns)
    verbs: dict[str, str] = {}
    separable: dict[str, tuple[str, tuple[str, ...]]] = {}
    for s in domain.skills:
        for p in _skill_phrases(s, nounish):
            verbs.setdefault(p, s.name)
            words = p.split()
            if len(words) == 2 and words[1] in _PARTICLES:
                separable.setdefault(words[0], (s.name, (words[1],)))
    for s in domain.skills:  # skill docs are imperatives: "Grasp item o ..." -> "grasp"
        head = re.match(r"\s*([A-Za-z]+)\b", s.doc)
        w = head.group(1).lower() if head else ""
        if len(w) > 2 and w not in _NOT_VERBS and w not in nounish:
            verbs.setdefault(w, s.name)
    states: dict[str, str] = {}
    for p in domain.predicates:
        if p.arity > 1 or p.name in roles:
            continue
        if "_" not in p.name:
            states[p.name] = p.name
        if p.arity == 1 and p.name.startswith(p.params[0][1] + "_"):
            rest = p.name[len(p.params[0][1]) + 1 :]
            if "_" not in rest:
                states.setdefault(rest, p.name)
    aspects = (
        {"identity": conv.identity, "identities": conv.identity}
        if conv.identity in domain.predicate_names
        else {}
    )
    placement: dict[str, str] = {}
    for t in domain.type_names:
        rels = _placements(domain, t)
        if len(rels) == 1:
            placement[t] = rels[0]
    return Lexicon(
        verbs=verbs,
        separable=separable,
        nouns=nouns,
        states=states,
        aspects=aspects,
        placement=placement,
    )


def _placements(domain: Domain, dest_type: str) -> list[str]:
    """Binary relations ``rel(x, t)`` with ``t`` of exactly ``dest_type`` that some skill's
    effect makes true: what putting something into/onto a ``dest_type`` achieves."""
    roles = (domain.conventions.identity, domain.conventions.appearance)
    out: list[str] = []
    for p in domain.predicates:
        if p.arity != 2 or p.params[1][1] != dest_type or p.name in roles:
            continue
        if any(e.predicate == p.name and e.positive for s in domain.skills for e in s.effects):
            out.append(p.name)
    return out


def _skill_phrases(skill: Skill, nounish: set[str]) -> list[str]:
    """The verbs a skill's name gives: without trailing nouns, and its head word
    (``open_drawer`` -> "open"; ``switch_on`` -> "switch on", "switch", "turn on")."""
    core = skill.name.split("_")
    while len(core) > 1 and core[-1] in nounish:
        core.pop()
    phrases = list(dict.fromkeys([" ".join(core), core[0]]))
    return phrases + [a for p in phrases for a in _ALIASES.get(p, ())]


def _purpose(skill: Skill) -> Lit | None:
    """What a skill is for: its first effect about its first parameter, else its first effect
    (``open_drawer`` -> ``drawer_open(?d)``, ``throw_away`` -> ``in_bin(?o, ?b)``,
    ``turn_on_light`` -> ``lit()``); the other effects are bookkeeping."""
    first = skill.params[0][0] if skill.params else None
    about = [e for e in skill.effects if first in e.args]
    return about[0] if about else (skill.effects[0] if skill.effects else None)


def _a(word: str) -> str:
    """``a``/``an`` by the first sound, as spelt ("an item", "a utensil", "an umbrella")."""
    yoo = word[:1] == "u" and word[1:2] not in tuple("aeiou") and word[2:3] in tuple("aeiou")
    return f"an {word}" if word[:1] in tuple("aeiou") and not yoo else f"a {word}"


def _pred_word(pred: str) -> str:
    return pred.replace("_", " ")


# -- the parse result ----------------------------------------------------------------------
@dataclass(frozen=True)
class ParsedInstruction:
    """The goal an instruction asks for.

    ``goal`` holds :class:`Subgoal` (some objects of a kind satisfy a relation; ``count=None``
    means all believed candidates), :class:`GLit` (a named object's relation, or "the light is
    on") and :class:`Know` (find out an atom's value) items. ``hints``: the conditions the
    instruction states ("in a dark room" -> ``not lit()``). ``probe``: every clause asks for
    knowledge or a probe-safe change.
    """

    goal: tuple[GoalItem, ...]
    hints: tuple[GLit, ...]
    probe: bool
    text: str


@dataclass(frozen=True)
class _NP:
    """A noun phrase, resolved against the scene."""

    text: str
    kind: str  # "named" | "set" | "place"
    names: tuple[str, ...] = ()
    type: str | None = None
    category: str | None = None
    count: int | None = 1
    candidates: tuple[str, ...] | None = None  # the set's members, where they can be known
    condition: bool = False  # "the light": a thing that stands for a fact of the whole scene
    indefinite: bool = False  # "a door": any one of the set will do


@dataclass(frozen=True)
class _Quant:
    count: int | None = None  # a number said out loud
    universal: bool = False  # all / every / both-style "the whole set"
    definite: bool = False
    said: str = ""
    partitive: bool = False  # "two of the <things>": a count out of a plural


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
        conv = domain.conventions
        preds = set(domain.predicate_names)
        self.identity = conv.identity if conv.identity in preds else None
        self.appearance = conv.appearance if conv.appearance in preds else None
        cat_type = conv.category_type
        self.objects = {o.name: o for o in objects if o.type != cat_type}
        const = {c.name: c for c in domain.constants}
        self.categories = tuple(
            sorted(
                n
                for n, o in {**const, **{o.name: o for o in objects}}.items()
                if cat_type is not None and o.type == cat_type
            )
        )
        self.identity_type = (
            domain.predicate(self.identity).params[0][1] if self.identity is not None else None
        )
        #: types whose objects stand for a fact of the whole scene: a skill on them makes a
        #: nullary atom true ("turn on the light" is about ``lit()``, whichever switch)
        self.condition_types = frozenset(
            t
            for s in domain.skills
            if (p := _purpose(s)) is not None and not p.args
            for _, t in s.params
        )
        self.hints: list[GLit] = []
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
            self.noun_forms.setdefault(n, (n, t, False))
            self.noun_forms.setdefault(plural(n, lexicon.plurals), (n, t, True))
        self.counter_forms: dict[str, tuple[int | None, bool]] = {}
        for c in lexicon.counters:
            self.counter_forms[c] = (None, False)
            self.counter_forms[plural(c, lexicon.plurals)] = (None, True)
        for c, n in lexicon.counts.items():
            self.counter_forms[c] = (n, False)
            self.counter_forms[plural(c, lexicon.plurals)] = (n, True)
        self.place_forms = {p for n in lexicon.place_nouns for p in (n, plural(n))}
        self.conditions = sorted(
            ((tuple(w.split()), condition_literal(t)) for w, t in lexicon.conditions.items()),
            key=lambda wl: -len(wl[0]),
        )
        self.fragments: set[str] = {
            part
            for name in self.objects
            for part in name.split("_")
            if part and not part.isdigit() and len(part) > 1
        }
        phrases = [(tuple(p.split()), a) for p, a in lexicon.verbs.items()]
        self.verb_phrases = sorted(phrases, key=lambda pa: -len(pa[0]))
        #: skills whose names give the same verb ("open" for open_door and open_box): the
        #: object's type picks one
        same: dict[str, list[str]] = {}
        for sk in domain.skills:
            for p in _skill_phrases(sk, set(lexicon.nouns)):
                same.setdefault(p, []).append(sk.name)
        self.siblings: dict[str, tuple[str, ...]] = {}
        for names in same.values():
            for n in names:
                self.siblings[n] = tuple(dict.fromkeys((*self.siblings.get(n, (n,)), *names)))
        self.preps = sorted((tuple(p.split()) for p in lexicon.prepositions), key=lambda p: -len(p))
        self.requests = sorted((tuple(r.split()) for r in lexicon.requests), key=lambda r: -len(r))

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
            f"categories {', '.join(cats) or 'none'}; kinds {', '.join(nouns)}; "
            f"objects {', '.join(sorted(self.objects))}"
        )

    def preps_text(self) -> str:
        return "destinations introduced by " + ", ".join(self.lex.prepositions)

    # -- top level ---------------------------------------------------------------------------
    def parse(self) -> ParsedInstruction:
        if not self.toks:
            raise InstructionError(
                "empty instruction: say what to do, e.g. 'move two <things> onto <a place>'"
            )
        # Stages in the order they are to be met: "then" / "before you" open the next one,
        # "after you" one before the current (BabyAI's "a after you b" is b, then a).
        segments: list[list[GoalItem]] = [[]]
        cur = 0
        probe = True
        self.context()
        while self.accept(*_SEPARATORS):
            pass
        while not self.at_end():
            clause_items, clause_probe = self.clause()
            segments[cur].extend(clause_items)
            probe = probe and clause_probe
            seen_sep = False
            while True:
                if self.context():
                    continue
                if self.accept_phrase(("after", "you")):
                    segments.insert(cur, [])
                    seen_sep = True
                    continue
                if self.accept_phrase(("before", "you")):
                    cur += 1
                    segments.insert(cur, [])
                    seen_sep = True
                    continue
                sep = self.accept(*_SEPARATORS)
                if sep is not None:
                    if sep == "then" and segments[cur]:
                        cur += 1
                        segments.insert(cur, [])
                    seen_sep = True
                    continue
                break
            if not self.at_end() and not seen_sep:
                if self.verb_at(self.pos) is not None:
                    continue  # "open drawer_top close drawer_middle": lenient run-on clauses
                raise self.fail_word(
                    "'and', ',' or the end of the instruction",
                    "clauses joined by and / then / , ; and contexts such as 'in a <place>'",
                )
        parts = [tuple(dict.fromkeys(seg)) for seg in segments if seg]
        if not parts:
            raise InstructionError(f"no task found in {self.text!r}: say what to do with a verb")
        items: list[GoalItem] = []
        for k, part in enumerate(parts):
            items += [*([Then()] if k else []), *part]
        return ParsedInstruction(tuple(items), tuple(dict.fromkeys(self.hints)), probe, self.text)

    def context(self) -> bool:
        """``in a dark room`` / ``in the dark`` / ``with the lights off``: a condition the
        instruction states (the lexicon's ``conditions``), and/or the room it happens in; also
        as a clause of its own (``the room is dark``, ``it is dark``, ``the lights are off``);
        and a polite opener (``could you``), which says nothing."""
        start = self.pos
        for req in self.requests:
            if self.accept_phrase(req):
                return True
        if self.accept("the", "it") is not None or self.word() in self.place_forms:
            self.accept(*self.place_forms)
            if self.accept(*_BE):
                said = next((lt for words, lt in self.conditions if self.accept_phrase(words)),
                            None)
                if said is not None:
                    self.hints.append(said)
                    return True
            self.pos = start
            said = None
            if self.accept("the"):  # "the lights are off": the condition's own words
                said = self._condition_said_with_be()
            if said is not None:
                self.hints.append(said)
                return True
            self.pos = start
        if self.accept("in", "with"):
            self.accept("a", "an", "the")
            said = next((lt for words, lt in self.conditions if self.accept_phrase(words)), None)
            place = self.accept(*self.place_forms) is not None
            if said is not None or place:
                if said is not None:
                    self.hints.append(said)
                return True
        self.pos = start
        return False

    def _condition_said_with_be(self) -> GLit | None:
        """A condition of two words said with a verb between them: "lights are off" for the
        lexicon's "lights off"."""
        for words, lt in self.conditions:
            if len(words) == 2 and self.word() == words[0] and self.word(1) in _BE \
                    and self.word(2) == words[1]:
                self.pos += 3
                return lt
        return None

    # -- clauses -------------------------------------------------------------------------------
    def verb_at(self, i: int) -> tuple[str, int, tuple[str, ...], bool] | None:
        """(action, words, particles, particle required) of the verb starting at token i."""
        words = [t.text for t in self.toks[i : i + 4] if t.kind == "word"]
        for phrase, action in self.verb_phrases:
            if tuple(words[: len(phrase)]) == phrase:
                sep = self.lex.separable.get(phrase[0]) if len(phrase) == 1 else None
                return action, len(phrase), sep[1] if sep and sep[0] == action else (), False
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
        if action == "move":
            return self.clause_move(start, particles, required)
        if action == "make":
            return self.clause_make()
        if action == "find_out":
            return self.clause_find_out(start)
        skill = self.pick_skill(action)
        if n == 1 and not particles:  # "turn the stove on": the chosen skill's own particle
            head = self.toks[start].text
            particles = tuple(
                p.split()[1]
                for p in _skill_phrases(skill, set(self.lex.nouns))
                if len(p.split()) == 2 and p.split()[0] == head and p.split()[1] in _PARTICLES
            )
        return self.clause_skill(start, skill, particles, required)

    def pick_skill(self, name: str) -> Skill:
        """``name``, or the sibling skill whose first parameter takes the object that follows
        ("open the box" means open_box where "open" first named open_door)."""
        options = self.siblings.get(name, (name,))
        if len(options) > 1:
            start = self.pos
            try:
                np: _NP | None = (
                    self.last_subjects[0]
                    if self.word() in _PRONOUNS and self.last_subjects
                    else self.np("what to act on")
                )
            except InstructionError:
                np = None
            self.pos = start
            if np is not None and np.kind != "place":
                types = self.types_of(np)
                for o in options:
                    sk = self.domain.skill(o)
                    if sk.params and all(
                        t is not None and self.domain.is_a_type(t, sk.params[0][1]) for t in types
                    ):
                        return sk
        return self.domain.skill(name)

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

    def clause_skill(
        self, start: int, skill: Skill, particles: tuple[str, ...], required: bool
    ) -> tuple[list[GoalItem], bool]:
        """A verb that names a skill asks for what the skill achieves (its purpose, see
        :func:`_purpose`) or, for a sensing skill, for what it senses."""
        verb = self.span(start)
        if skill.senses:
            nps = self.np_list(f"what to {verb}")
            self.particle(particles, required, verb)
            return [g for np in nps for g in self.sensed(np, skill, verb)], True
        purpose = _purpose(skill)
        if purpose is None:
            raise self.fail(f"'{verb}' ({skill.name}) achieves nothing to ask for", verb)
        params = dict(skill.params)
        if not purpose.args:  # "turn on the light": a fact of the whole scene
            nps: list[_NP] = []
            if not self.at_end() and self.word() not in _SEPARATORS and not self.context_ahead():
                nps = self.np_list(f"what to {verb}")
            self.particle(particles, required, verb)
            for np in nps:
                self.check_types(np, tuple(params.values()), verb)
            items: list[GoalItem] = [GLit(Atom(purpose.predicate, ()), purpose.positive)]
            return items, all(self.probe_achievable(g) for g in items if isinstance(g, GLit))
        if len(purpose.args) == 1:
            nps = self.np_list(f"what to {verb}")
            self.particle(particles, required, verb)
            items = self.set_relation(nps, purpose.predicate, purpose.positive, verb)
            probe = all(isinstance(g, GLit) and self.probe_achievable(g) for g in items)
            return items, probe
        subjects = self.np_list(f"what to {verb}")
        self.particle(particles, required, verb)
        self.context()
        if self.preposition():
            target = self.np("the destination")
        else:
            dest = self.lex.default_targets.get(skill.name) or params.get(purpose.args[1])
            if dest is None:
                raise self.fail_word(f"a destination after '{verb}'", self.preps_text())
            target = self.default_target(dest)
        return self.relocate(subjects, target, verb, purpose.predicate), False

    def check_types(self, np: _NP, allowed: Sequence[str], verb: str) -> None:
        types = self.types_of(np)
        ok = np.kind != "place" and all(
            t is not None and any(self.domain.is_a_type(t, a) for a in allowed) for t in types
        )
        if not ok:
            what = " or ".join(_a(a) for a in allowed)
            raise self.fail(
                f"cannot {verb} {np.text!r}: '{verb}' works on {what}",
                f"'{verb} the {allowed[0]}'",
            )

    def clause_make(self) -> tuple[list[GoalItem], bool]:
        self.accept("sure")
        atom = self.atom("the literal to make true, e.g. 'make <atom> true'")
        positive = self.accept("false") is None
        if positive:
            self.accept("true", "hold", "holds")
        g = GLit(atom, positive)
        return [g], self.probe_achievable(g)

    def clause_find_out(self, start: int) -> tuple[list[GoalItem], bool]:
        if self.accept("whether", "if"):
            return self.question(), True
        if self.accept("which"):
            np = self.subject("what to ask about")
            self.be()
            return self.state_question(np), True
        if self.accept("what"):
            if self.word() in _BE and self.word(1) in ("in", "inside"):
                self.pos += 2
                nps = self.np_list("where to look")
                return [g for np in nps for g in self.knows([np], self.contents(np))], True
            if self.accept(*_BE):  # "what is tomato_2"
                return self.knows(self.np_list("what to identify"), self.identity_pred()), True
            np = self.subject("what to ask about")
            if self.accept("contains", "contain", "holds", "hold"):
                return self.knows([np], self.contents(np)), True
            self.be()
            return self.knows([np], self.identity_pred()), True
        if self.word() == "the" and self.word(1) in self.lex.aspects:
            self.pos += 1
            pred = self.lex.aspects[str(self.accept(*self.lex.aspects))]
            if not self.accept("of", "on", "in"):
                raise self.fail_word("'of' or 'on'", "'the <aspect> of <object>'")
            return self.knows(self.np_list("what to ask about"), pred), True
        if self.peek() is not None and self.peek().kind == "atom":  # type: ignore[union-attr]
            return [Know(self.atom("an atom"))], True
        aspects = "/".join(self.lex.aspects) or "<aspect>"
        raise self.fail_word(
            f"'whether', 'if', 'what' or 'the {aspects} of' after '{self.span(start)}'",
            f"'{self.span(start)} whether <object> is <state>', "
            f"'{self.span(start)} what is in <object>'",
        )

    def identity_pred(self) -> str:
        if self.identity is None:
            raise self.fail("this domain declares no identity predicate to ask about", "")
        return self.identity

    def sensed(self, np: _NP, skill: Skill, verb: str) -> list[GoalItem]:
        """What sensing skill ``skill`` finds out about ``np``: the first literal it senses
        about its first parameter alone (identity: against every category)."""
        subject = skill.params[0][0]
        params = {v for v, _ in skill.params}
        for lt in skill.senses:
            if not lt.args or lt.args[0] != subject:
                continue
            free = [a for a in lt.args[1:] if a.startswith("?") and a not in params]
            if not free or lt.predicate == self.identity:
                self.check_types(np, (skill.params[0][1],), verb)
                return self.knows([np], lt.predicate)
        raise self.fail(f"'{verb}' ({skill.name}) senses nothing about {np.text!r}", verb)

    def contents(self, np: _NP) -> str:
        """The predicate that says what ``np`` holds: a unary fact sensed by a skill that also
        senses what lies in it (``look_in`` senses ``empty(?d)`` and ``in_drawer(?o, ?d)``)."""
        types = self.types_of(np)
        for s in self.domain.skills:
            for v, t in s.params:
                if not all(x is not None and self.domain.is_a_type(x, t) for x in types):
                    continue
                holds = any(len(lt.args) == 2 and lt.args[1] == v for lt in s.senses)
                unary = [lt.predicate for lt in s.senses if lt.args == (v,)]
                if holds and unary:
                    return unary[0]
        raise self.fail(f"nothing here finds out what is in {np.text!r}", self.nouns_text())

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
            raise self.fail_word("'is' or 'are'", "'whether <object> is <state>'")

    def state_question(self, np: _NP) -> list[GoalItem]:
        self.accept("not")
        items: list[GoalItem]
        if self.word() in self.lex.states:
            pred = self.lex.states[str(self.accept(*self.lex.states))]
            items = self.knows([np], pred)
        else:
            self.accept("a", "an")
            w = self.word()
            if w in self.cat_forms and self.identity is not None:
                self.pos += 1
                cat = self.cat_forms[w][0]
                members = self.members(np, "ask about")
                items = [Know(Atom(self.identity, (x, cat))) for x in members]
            else:
                raise self.fail_word(
                    "a state or a category",
                    f"states {', '.join(self.lex.states)}; "
                    f"categories {', '.join(self.categories) or 'none'}",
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
                if not (np.condition or np.kind == "place"):
                    raise self.fail(
                        f"{np.text!r} cannot be {_pred_word(pred)}: {pred}() is about the whole "
                        "scene",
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
                if pred == self.identity:
                    cats = (np.category,) if np.category else self.categories
                    out.extend(Know(Atom(pred, (x, c))) for c in cats)
                else:
                    out.append(Know(Atom(pred, (x,))))
        return out

    # -- relations ---------------------------------------------------------------------------
    def placement(self, dest_type: str) -> str | None:
        """The relation that putting something onto/into a ``dest_type`` achieves."""
        return next(
            (
                self.lex.placement[t]
                for t in self.domain.supertypes(dest_type)
                if t in self.lex.placement
            ),
            None,
        )

    def relocate(
        self, subjects: Sequence[_NP], target: _NP, verb: str, implied: str | None = None
    ) -> list[GoalItem]:
        """Subjects onto/into ``target``: the relation comes from the target's type, or is
        ``implied`` by the verb's skill where the target's type gives none."""
        if target.kind == "named":
            if len(target.names) != 1:
                raise self.fail(
                    f"{target.text!r} names {len(target.names)} places; put things in one place",
                    "one destination per clause",
                )
            dest, dest_type, dest_is_obj = target.names[0], self.objects[target.names[0]].type, True
        elif target.kind == "set" and target.type is not None:
            if target.count != 1 and target.category is not None:
                raise self.fail(f"{target.text!r}: say a single destination", "'onto the <place>'")
            # "into the drawers": each into one of them, as "into a drawer" is for each
            dest, dest_type, dest_is_obj = target.type, target.type, False
        else:
            raise self.fail(f"{target.text!r} is not a place to put things", self.preps_text())
        rel = self.placement(dest_type)
        if (
            rel is None
            and implied is not None
            and self.domain.is_a_type(dest_type, self.domain.predicate(implied).params[1][1])
        ):
            rel = implied
        if rel is None:
            kinds = " / ".join(self.lex.placement)
            raise self.fail(
                f"cannot {verb} things into {target.text!r}: it is {_a(dest_type)}, and things go "
                f"onto or into a {kinds}",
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
                    if not dest_is_obj and target.indefinite and target.candidates:
                        # "put x next to a grey door": any one will do; the first is taken
                        items.append(GLit(Atom(rel, (x, target.candidates[0]))))
                        continue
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
        self, nps: Sequence[_NP], rel: str, positive: bool, verb: str
    ) -> list[GoalItem]:
        want = self.domain.predicate(rel).params[0][1]
        items: list[GoalItem] = []
        for np in nps:
            if np.kind == "place" and np.type is None:
                raise self.fail(f"cannot {verb} {np.text!r}", self.nouns_text())
            types = [self.objects[n].type for n in np.names] if np.kind == "named" else [np.type]
            for t in types:
                if t is None or not self.domain.is_a_type(t, want):
                    options = ", ".join(self.domain.objects_of(self.objects.values(), want))
                    raise self.fail(
                        f"cannot {verb} {np.text!r}: it is {_a(t or 'thing')}; '{verb}' works "
                        f"on {want}s",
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
        """Which members of a set "close the drawer(s)" means: all of them, or the ones the
        belief says the relation holds for."""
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
            f"'{verb} {members[0] if members else '<object>'}'",
        )

    def probe_achievable(self, g: GLit) -> bool:
        return any(
            s.usable_in_probe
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
        saved = list(self.hints)
        found = self.context()
        self.pos, self.hints = start, saved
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
        if self.word() in ("some", "any") and not self._number_at(1):
            self.pos += 1
            return _Quant(None, False, False, self.span(start))
        self.accept("some", "any")  # "any two drawers": the number says how many
        definite = self.accept("the", "this", "that", "these", "those") is not None
        if self.word() in ("a", "an") and self.word(1) == "single":  # "a single drawer"
            self.pos += 1
        t = self.peek()
        n: int | None = None
        if t is not None and t.kind == "num":
            n = int(t.text)
            if n < 1:
                raise self.fail(f"cannot act on {n} things", "a positive count")
        elif (
            t is not None
            and t.text in self.lex.numbers
            and not (definite and t.text in ("a", "an"))
        ):
            n = self.lex.numbers[t.text]
        if n is None:
            return _Quant(None, False, definite, self.span(start))
        self.pos += 1
        partitive = False
        if not definite and self.word() == "of":  # "two of the tomatoes"
            self.pos += 1
            self.accept("the", "these", "those")
            partitive = True
        return _Quant(n, False, definite, self.span(start), partitive)

    def _number_at(self, k: int) -> bool:
        t = self.peek(k)
        return t is not None and (t.kind == "num" or (
            t.text in self.lex.numbers and t.text not in ("a", "an")))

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
        return self.qualified(start, self.bare_np(role))

    def qualified(self, start: int, np: _NP) -> _NP:
        """``np`` narrowed by a qualifier after it ("the door in front of you"): to the things
        of which the qualifier's literal is known to hold. Of several, the first is taken: "a ..."
        means any of them, and "the ..." is said of one."""
        phrase = next((p for p in sorted(self.lex.qualifiers, key=lambda p: -len(p.split()))
                       if self.accept_phrase(p.split())), None)
        if phrase is None:
            return np
        text = self.span(start)
        if self.belief is None:
            raise self.fail(f"{text!r}: {phrase!r} needs what the robot has observed",
                            "qualifiers are read against the observation")
        if np.kind == "named":
            pool = np.names
        elif np.candidates is not None:
            pool = np.candidates
        elif np.type is not None:
            pool = self.of_type(np.type)
        else:
            raise self.fail(f"{text!r}: {phrase!r} qualifies no thing", self.nouns_text())
        template = lit(self.lex.qualifiers[phrase])
        belief = self.belief
        hits = tuple(x for x in pool
                     if belief.knows(template.ground({"?x": x})))
        if not hits:
            raise self.fail(f"{text!r}: nothing here is {phrase} ({', '.join(pool) or 'none'})",
                            self.nouns_text())
        if np.count not in (None, 1) and len(hits) < np.count:
            raise self.fail(f"{text!r}: only {len(hits)} {phrase}", ", ".join(hits))
        if np.count is None:
            return _NP(text, "named", names=hits)
        return _NP(text, "named", names=hits[: np.count])

    def bare_np(self, role: str) -> _NP:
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
        # "piece(s) of trash", "a pair of tomatoes": a unit noun, maybe with a number
        if w in self.counter_forms and self.word(1) == "of":
            unit, unit_plural = self.counter_forms[w]
            self.pos += 2
            if unit is not None:
                units = q.count if q.count is not None else 1
                if units > 1 and not unit_plural:
                    raise self.fail(f"{self.span(start)!r}: use the plural after {q.said!r}", w)
                q = _Quant(units * unit, False, q.definite, self.span(start))
                return self.head_np(start, q, role, unit_plural=True)
            if self.word() in self.cat_forms:
                cat = self.cat_forms[str(self.word())][0]
                self.pos += 1
                return self.category_np(start, q, cat, unit_plural)
            raise self.fail_word(f"a category after '{self.span(start)}'", self.nouns_text())
        return self.head_np(start, q, role)

    def head_np(self, start: int, q: _Quant, role: str, unit_plural: bool = False) -> _NP:
        """Modifiers and a head noun: ``the top drawer``, ``two tomato items``, ``the cup``.
        ``unit_plural``: after "a pair of", the head must be a plural."""
        w = self.word()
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
                    f"'the {w} <thing>'",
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
        if unit_plural and not (
            (head in self.cat_forms and self.cat_forms[head][1])
            or (head in self.noun_forms and self.noun_forms[head][2])
        ):
            raise self.fail(f"{self.span(start)!r}: use the plural after 'of'", head)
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
        if q.partitive:
            if not is_plural and not mass:
                raise self.fail(
                    f"{text!r}: use the plural after {q.said!r}", "'two of the <things>'"
                )
            return q.count
        if q.count is not None:
            if q.count > 1 and not is_plural and not mass:
                raise self.fail(f"{text!r}: use the plural after {q.said!r}", "'two <things>'")
            if q.count == 1 and is_plural and not q.universal:
                raise self.fail(f"{text!r}: use the singular after {q.said!r}", "'one <thing>'")
            return q.count
        if q.universal or is_plural:
            return None
        if mass and not q.definite and not q.said:
            return None
        return 1

    def looking_like(self, cat: str, type_name: str) -> tuple[str, ...] | None:
        """Objects of ``type_name`` that look like (or are known to be) a ``cat``."""
        if self.belief is None or self.identity is None:
            return None
        belief = self.belief
        return tuple(
            x
            for x in self.domain.objects_of(self.objects.values(), type_name)
            if belief.value(Atom(self.identity, (x, cat))) is Truth.TRUE
            or (
                self.appearance is not None
                and belief.value(Atom(self.appearance, (x, cat))) is Truth.TRUE
            )
        )

    def category_np(
        self, start: int, q: _Quant, cat: str, is_plural: bool, mass: bool = False
    ) -> _NP:
        text = self.span(start)
        if self.identity_type is None:
            raise self.fail(f"{text!r}: this domain has no categories", self.nouns_text())
        count = self.count_of(q, is_plural, text, mass)
        candidates = self.looking_like(cat, self.identity_type)
        return _NP(
            text, "set", type=self.identity_type, category=cat, count=count, candidates=candidates,
            indefinite=_indefinite(q, count),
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
        condition = type_name in self.condition_types
        generic = (noun == type_name or noun in _GENERIC_NOUNS or noun in self.lex.kinds
                   or condition)
        candidates = all_of_type if generic else tuple(self.objects_named_like(noun, type_name))
        specific = not generic
        if not candidates and not condition:
            others = ", ".join(all_of_type) or "none"
            raise self.fail(
                f"there is no {noun} here (the {type_name}s are: {others})", self.nouns_text()
            )
        category: str | None = None
        for m in modifiers:
            if m in self.lex.adjectives:
                name = self.lex.adjectives[m]
                narrowed = tuple(x for x in candidates if x == name)
            elif self.noun_forms.get(m, (None, None, None))[1] == type_name:
                continue  # "light switch", "lamp switch": a compound noun, not a filter
            elif m in self.cat_forms and not self.cat_forms[m][1] and category is None:
                # "a tomato item": a category modifying a kind
                category = self.cat_forms[m][0]
                if self.identity_type is None or not self.domain.is_a_type(
                    type_name, self.identity_type
                ):
                    raise self.fail(f"{text!r}: {type_name}s have no category", self.nouns_text())
                continue
            else:
                narrowed = tuple(x for x in candidates if m in x.split("_"))
            if not narrowed:
                raise self.fail(
                    f"no {noun} here is {m!r} (the {noun}s are: {', '.join(candidates) or 'none'})",
                    self.nouns_text(),
                )
            candidates, specific = narrowed, True
        count = self.count_of(q, is_plural, text)
        if category is not None:
            looks = self.looking_like(category, type_name)
            if looks is not None:
                looks = tuple(x for x in looks if x in candidates)
            return _NP(
                text, "set", type=type_name, category=category, count=count, candidates=looks,
                indefinite=_indefinite(q, count),
            )
        if not candidates:  # "the light" in a scene without a switch: still a scene fact
            return _NP(text, "set", type=type_name, count=count, candidates=(), condition=True)
        if count is not None and count > len(candidates):
            raise self.fail(
                f"{text!r}: there are only {len(candidates)} here", ", ".join(candidates)
            )
        if specific or len(candidates) == 1:
            if count is None or count == len(candidates):
                return _NP(text, "named", names=candidates, condition=condition)
            raise self.fail(f"{text!r}: say which ({', '.join(candidates)})", ", ".join(candidates))
        return _NP(
            text, "set", type=type_name, count=count, candidates=candidates, condition=condition,
            indefinite=_indefinite(q, count),
        )

    def types_of(self, np: _NP) -> set[str | None]:
        """The types a noun phrase's objects have (a set's own type)."""
        return {np.type} if np.kind != "named" else {self.objects[n].type for n in np.names}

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


def _indefinite(q: _Quant, count: int | None) -> bool:
    """"a door" / "any door" / "one door": one, and any one will do (not "the door")."""
    return count == 1 and not q.definite and not q.universal and not q.partitive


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


def parse_instruction(
    text: str,
    domain: Domain,
    objects: Iterable[Obj],
    lexicon: Lexicon | None = None,
    belief: Belief | None = None,
) -> ParsedInstruction:
    """Parse an instruction into goal items over ``domain`` and the scene's ``objects``.

    ``lexicon``: the domain's synonyms (default: the one registered for it, see
    :func:`~nesyro.offline.lexicon.register_lexicon`). ``belief`` is optional: it lets probe
    questions about a category ("inspect the tomatoes") find the items that look like one, and
    "close the drawer" find the open one.
    Raises :class:`InstructionError` (one line) when a word is not understood.
    """
    own = lexicon if lexicon is not None else lexicon_for(domain)
    own.check(domain)
    words = vocabulary(domain, own)
    tokens = tokenize(text, words)
    return _Parser(text, tokens, domain, tuple(objects), words, belief).parse()

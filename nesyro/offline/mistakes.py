"""The mistakes a code-writing LLM makes, as edits that can be made — and made again.

Each mistake is a :class:`Mistake`: its kind, a one-line ``detail``, the ``params`` that make it
again on a later answer (so a repair round can keep it), and ``marks`` — the texts whose mention
in feedback means the feedback *names* it. They come in three layers, applied in this order:

* **reading** — how the writer reads the request before it writes: ``misread_count`` ("two"
  read as one), ``misread_category`` (a category read as another), ``misread_target`` (one
  destination read as another of its type), ``overlooked_fact`` (what the observation says
  about a hidden predicate is overlooked: the naive default is assumed), ``hint_ignored`` (a
  condition the instruction states, "in a dark room", does not make the code restore it
  first). A misread changes the goal the writer plans for, so the code *and* the T_spec agree
  with the wrong reading.
* **code** — edits of single non-frozen calls: ``unknown_object``, ``wrong_argument``,
  ``missing_step``, ``swapped_steps``, ``syntax_error``, ``hallucinated_skill`` (a name the
  lexicon's ``skill_aliases`` give, ``do_<skill>(x)``, ``move_to(x)``, ``open_gripper()``: not
  in the skill library).
* **spec** — T_spec slips with the code left right: ``spec_count``, ``spec_category``,
  ``spec_missing_atom``, ``spec_extra_atom``.

Code edits find their call by its text, so an edit made on one answer is made again on the
next wherever that call still appears after the frozen prefix (and silently lapses where it
does not). Frozen calls are never touched.
"""

from __future__ import annotations

import dataclasses
import json
import random
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from nesyro.offline.grammar import parse_instruction
from nesyro.offline.lexicon import InstructionError, condition_literal, lexicon_for
from nesyro.offline.profiles import PER_CALL
from nesyro.policy.writer import WriteRequest
from nesyro.symbolic.atoms import Atom, GLit
from nesyro.symbolic.belief import Belief, Truth
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.goals import GoalItem, Subgoal, Then

__all__ = [
    "CODE_KINDS",
    "READING_KINDS",
    "SPEC_KINDS",
    "Draft",
    "Line",
    "Mistake",
    "apply_code",
    "apply_spec",
    "forget",
    "hint_call",
    "hints",
    "new_code_mistake",
    "new_reading_mistake",
    "new_spec_mistake",
    "read_goal",
]

READING_KINDS = (
    "misread_count",
    "misread_category",
    "misread_target",
    "overlooked_fact",
    "hint_ignored",
)
CODE_KINDS = PER_CALL  # mistakes in one call's code (the profile's per-call kinds)
SPEC_KINDS = ("spec_count", "spec_category", "spec_missing_atom", "spec_extra_atom")


@dataclass(frozen=True)
class Mistake:
    """One mistake: ``kind``, ``detail`` (one line), ``params`` (to make it again), ``marks``
    (texts that name it in feedback) and the 0-based index of the call it hit (-1: none)."""

    kind: str
    detail: str
    params: tuple[Any, ...] = ()
    marks: tuple[str, ...] = ()
    call_index: int = -1

    def named_by(self, feedback: str) -> bool:
        text = feedback.lower()
        return any(m and m.lower() in text for m in self.marks)


# -- reading the request -------------------------------------------------------------------
def read_goal(request: WriteRequest) -> tuple[tuple[GoalItem, ...], tuple[GLit, ...]] | None:
    """The goal and the conditions the instruction states (None if the grammar cannot read
    it)."""
    if request.goal_hint is not None:
        return tuple(request.goal_hint), ()
    try:
        parsed = parse_instruction(
            request.instruction,
            request.domain,
            request.objects,
            lexicon_for(request.domain),
            request.belief,
        )
    except (InstructionError, KeyError, ValueError):
        return None
    return parsed.goal, parsed.hints


def hints(request: WriteRequest) -> tuple[GLit, ...]:
    """The conditions the instruction states ("in a dark room": ``not lit()``)."""
    read = read_goal(request)
    return read[1] if read else ()


def _hint_words(request: WriteRequest, stated: Sequence[GLit]) -> list[str]:
    """The instruction's words that state ``stated`` ("dark")."""
    text = request.instruction.lower()
    return [
        w
        for w, lt in lexicon_for(request.domain).conditions.items()
        if condition_literal(lt) in stated and re.search(rf"\b{re.escape(w)}\b", text)
    ]


def _categories(request: WriteRequest) -> list[str]:
    cat_type = request.domain.conventions.category_type
    return [o.name for o in request.domain.constants if o.type == cat_type]


def _looks(request: WriteRequest, category: str) -> int:
    """How many things look like (or are known to be) ``category``."""
    conv = request.domain.conventions
    roles = {conv.identity, conv.appearance} - {None}
    names = {
        a.args[0]
        for a in request.belief.true
        if a.args[-1:] == (category,) and a.predicate in roles
    }
    return len(names)


def _types(request: WriteRequest) -> dict[str, str]:
    return {o.name: o.type for o in (*request.domain.constants, *request.objects)}


def new_reading_mistake(kind: str, request: WriteRequest, rng: random.Random) -> Mistake | None:
    """A fresh reading mistake of ``kind`` for this request, or None where it cannot be made."""
    if kind == "overlooked_fact":
        known = hidden_known(request)
        return overlooked(rng.choice(known)) if known else None
    if kind == "hint_ignored":
        stated = hints(request)
        if not stated:
            return None
        words = _hint_words(request, stated)
        marks = (*dict.fromkeys(str(h.atom) for h in stated), *words)
        said = " and ".join(str(h) for h in stated)
        heard = f"{'/'.join(map(repr, words))}: " if words else ""
        return Mistake(kind, f"ignored the hint in the instruction ({heard}{said})", (), marks)
    read = read_goal(request)
    if read is None or request.goal_hint is not None:
        return None
    goal = read[0]
    subs = [(i, g) for i, g in enumerate(goal) if isinstance(g, Subgoal)]
    options: list[tuple[int, Subgoal, str]] = []
    types = _types(request)
    for i, sg in subs:
        if kind == "misread_count" and (sg.count is None or sg.count >= 2):
            options.append((i, dataclasses.replace(sg, count=1), "count: read as one"))
        elif kind == "misread_category" and sg.category is not None:
            need = sg.count or 1
            for c in _categories(request):
                if c != sg.category and _looks(request, c) >= need:
                    options.append(
                        (i, dataclasses.replace(sg, category=c), f"{sg.category} read as {c}")
                    )
        elif kind == "misread_target" and sg.target is not None and sg.target in types:
            t = types[sg.target]
            for o in request.objects:
                if o.type == t and o.name != sg.target:
                    options.append(
                        (i, dataclasses.replace(sg, target=o.name), f"{sg.target} read as {o.name}")
                    )
    if not options:
        return None
    i, new, what = rng.choice(options)
    misread = (*goal[:i], new, *goal[i + 1 :])
    return Mistake(kind, f"misread the instruction ({what})", (misread,), ())


def hidden_known(request: WriteRequest) -> list[str]:
    """Hidden predicates the observation says something about (but those an instruction's
    condition states: ignoring those is ``hint_ignored``)."""
    b = request.belief
    stated = {
        condition_literal(t).atom.predicate for t in lexicon_for(request.domain).conditions.values()
    }
    hidden = [p.name for p in request.domain.predicates if p.hidden and p.name not in stated]
    return sorted(
        p for p in hidden if p in b.closed or any(a.predicate == p for a in (*b.true, *b.false))
    )


def named_predicates(request: WriteRequest) -> frozenset[str]:
    """Predicates the instruction itself draws attention to: the relations its goal names, and
    identity when it names a category."""
    read = read_goal(request)
    if read is None:
        return frozenset()
    identity = request.domain.conventions.identity
    out: set[str] = set()
    for g in read[0]:
        if isinstance(g, Subgoal):
            out.add(g.relation)
            if g.category is not None and identity is not None:
                out.add(identity)
        elif not isinstance(g, Then):
            out.add(g.atom.predicate)
    return frozenset(out)


def overlooked(predicate: str) -> Mistake:
    return Mistake(
        "overlooked_fact",
        f"overlooked what the observation says about {predicate}",
        (predicate,),
        (predicate,),
    )


def forget(belief: Belief, predicate: str) -> Belief:
    """The belief with everything known about ``predicate`` forgotten."""
    return dataclasses.replace(
        belief,
        true=frozenset(a for a in belief.true if a.predicate != predicate),
        false=frozenset(a for a in belief.false if a.predicate != predicate),
        closed=frozenset(p for p in belief.closed if p != predicate),
    )


def hint_call(request: WriteRequest) -> SkillCall | None:
    """The one-argument call that restores a condition the instruction states (the dark room's
    light switch), if the domain has one and the state is not already known restored."""
    for h in hints(request):
        want = h.negate()
        if request.belief.value(want.atom) is (Truth.TRUE if want.positive else Truth.FALSE):
            continue
        for s in request.domain.skills:
            if want in _restores(s) and len(s.params) == 1:
                objs = request.domain.objects_of(request.objects, s.params[0][1])
                if objs:
                    return SkillCall(s.name, (objs[0],))
    return None


def _restores(skill: Any) -> set[GLit]:
    return {GLit(Atom(e.predicate, e.args), e.positive) for e in skill.effects if not e.args}


# -- code ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Line:
    """One line of the body: its text and the call it is (None once it is not a valid call)."""

    text: str
    call: SkillCall | None


@dataclass(frozen=True)
class Draft:
    """Policy code: header lines (the title comment), the frozen calls, the editable body."""

    header: tuple[str, ...]
    frozen: tuple[SkillCall, ...]
    body: tuple[Line, ...]

    @staticmethod
    def of(header: Sequence[str], calls: Sequence[SkillCall], n_frozen: int) -> Draft:
        return Draft(
            tuple(header),
            tuple(calls[:n_frozen]),
            tuple(Line(c.to_code(), c) for c in calls[n_frozen:]),
        )

    def render(self) -> str:
        lines = [*self.header, *(c.to_code() for c in self.frozen), *(ln.text for ln in self.body)]
        return "\n".join(lines) + "\n"

    def find(self, text: str) -> int | None:
        return next(
            (i for i, ln in enumerate(self.body) if ln.call is not None and ln.text == text), None
        )

    def lineno(self, i: int) -> int:
        return len(self.header) + len(self.frozen) + i + 1

    def with_body(self, body: Sequence[Line]) -> Draft:
        return dataclasses.replace(self, body=tuple(body))


def _fake_object(request: WriteRequest, old: str) -> str:
    taken = set(_types(request))
    stem = re.sub(r"_\d+$", "", old).split("_")[0]
    siblings = sum(1 for n in taken if n == stem or n.startswith(stem + "_"))
    options = [stem, f"{stem}_{siblings + 1}", f"the_{stem}", f"{old}_x"]
    return next(n for n in options if n not in taken)


def _look_alikes(request: WriteRequest, x: str) -> set[str]:
    looks = request.domain.conventions.appearance
    if looks is None:
        return set()
    return {a.args[1] for a in request.belief.true if a.predicate == looks and a.args[0] == x}


def new_code_mistake(
    kind: str, draft: Draft, i: int, request: WriteRequest, rng: random.Random
) -> Mistake | None:
    """A fresh mistake of ``kind`` on body line ``i`` (a valid call), or None."""
    line = draft.body[i]
    call = line.call
    if call is None:
        return None
    at = draft.lineno(i)
    index = len(draft.frozen) + i
    types = _types(request)
    if kind == "unknown_object":
        if not call.args:
            return None
        k = rng.randrange(len(call.args))
        fake = _fake_object(request, call.args[k])
        return Mistake(
            kind,
            f"{call} names {fake}, which is not in the scene",
            (line.text, k, fake),
            (fake,),
            index,
        )
    if kind == "wrong_argument":
        cat_type = request.domain.conventions.category_type
        items = [a for a in call.args if types.get(a) not in (None, cat_type)]
        if not items:
            return None
        old = rng.choice(items)
        used = {a for ln in draft.body if ln.call for a in ln.call.args}
        others = sorted(n for n, t in types.items() if t == types[old] and n != old)
        if not others:
            return None

        def score(o: str) -> int:
            return (0 if _look_alikes(request, old) & _look_alikes(request, o) else 1) + (
                0 if o not in used else 2
            )

        best = min(map(score, others))
        new = rng.choice([o for o in others if score(o) == best])
        return Mistake(
            kind, f"{old} -> {new} from {call} on", (line.text, old, new), (new, line.text), index
        )
    if kind == "missing_step":
        return Mistake(kind, f"dropped {call}", (line.text,), (call.skill,), index)
    if kind == "swapped_steps":
        if i + 1 >= len(draft.body) or draft.body[i + 1].call is None:
            return None
        nxt = draft.body[i + 1].text
        return Mistake(kind, f"swapped {call} and {nxt}", (line.text,), (line.text, nxt), index)
    if kind == "syntax_error":
        return Mistake(
            kind, f"unbalanced parenthesis in {call}", (line.text,), (f"line {at}",), index
        )
    if kind == "hallucinated_skill":
        real = set(request.domain.skill_arities())
        options: list[tuple[str, str]] = []
        aliases = lexicon_for(request.domain).skill_aliases
        for name in aliases.get(call.skill, (f"do_{call.skill}",)):
            if name not in real:
                options.append(("rename", f"{name}({', '.join(call.args)})"))
        if call.args and "move_to" not in real:
            options.append(("before", f"move_to({call.args[0]})"))
        adds = {e.atom.predicate for e in _effects(request, call) if e.positive}
        pairs = _grip_pairs(request.domain)
        releases = any(free in adds for _, free in pairs)
        grips = any(held in adds for held, _ in pairs)
        if releases and "open_gripper" not in real:
            options.append(("after", "open_gripper()"))
        if grips and "close_gripper" not in real:
            options.append(("after", "close_gripper()"))
        if not options:
            return None
        mode, text = rng.choice(options)
        fake = text.split("(")[0]
        return Mistake(
            kind,
            f"{text} ({mode} {call}) is not a skill",
            (line.text, mode, text),
            (fake,),
            index,
        )
    raise ValueError(f"unknown code mistake {kind!r}")


def _grip_pairs(domain: Any) -> set[tuple[str, str]]:
    """``(held, free)`` predicate pairs of a gripper, read off the skills: one skill makes
    ``held(x)`` true and ``free()`` false (a grasp), another the reverse (a release)."""
    grasp: set[tuple[str, str]] = set()
    release: set[tuple[str, str]] = set()
    for s in domain.skills:
        pos = {e.predicate for e in s.effects if e.positive and len(e.args) == 1}
        neg = {e.predicate for e in s.effects if not e.positive and len(e.args) == 1}
        pos0 = {e.predicate for e in s.effects if e.positive and not e.args}
        neg0 = {e.predicate for e in s.effects if not e.positive and not e.args}
        grasp |= {(h, f) for h in pos for f in neg0}
        release |= {(h, f) for h in neg for f in pos0}
    return grasp & release


def _effects(request: WriteRequest, call: SkillCall) -> tuple[Any, ...]:
    try:
        return tuple(request.domain.ground(call.skill, call.args, request.objects).effects)
    except Exception:  # an ungroundable call has no effects the writer could think of
        return ()


def apply_code(draft: Draft, m: Mistake) -> Draft | None:
    """``draft`` with code mistake ``m`` made; None where its call is no longer there."""
    target = m.params[0]
    i = draft.find(target)
    if i is None:
        return None
    body = list(draft.body)
    call = body[i].call
    assert call is not None
    if m.kind == "unknown_object":
        _, k, fake = m.params
        if k >= len(call.args):
            return None
        args = (*call.args[:k], fake, *call.args[k + 1 :])
        body[i] = Line(SkillCall(call.skill, args).to_code(), None)
    elif m.kind == "wrong_argument":
        _, old, new = m.params
        if old not in call.args:
            return None
        for j in range(i, len(body)):
            c = body[j].call
            if c is not None and old in c.args:
                c2 = dataclasses.replace(c, args=tuple(new if a == old else a for a in c.args))
                body[j] = Line(c2.to_code(), c2)
    elif m.kind == "missing_step":
        del body[i]
    elif m.kind == "swapped_steps":
        if i + 1 >= len(body):
            return None
        body[i], body[i + 1] = body[i + 1], body[i]
    elif m.kind == "syntax_error":
        body[i] = Line(body[i].text[:-1], None)
    elif m.kind == "hallucinated_skill":
        _, mode, text = m.params
        fake = Line(text, None)
        if mode == "rename":
            body[i] = fake
        elif mode == "before":
            body.insert(i, fake)
        else:
            body.insert(i + 1, fake)
    else:
        raise ValueError(f"unknown code mistake {m.kind!r}")
    return draft.with_body(body)


# -- spec ----------------------------------------------------------------------------------
_ATOM = re.compile(r"^\s*(not\s+)?([A-Za-z_][\w]*)\((.*)\)\s*$")


def _atom_parts(text: str) -> tuple[bool, str, tuple[str, ...]] | None:
    m = _ATOM.match(text)
    if not m:
        return None
    args = tuple(a.strip() for a in m.group(3).split(",") if a.strip())
    return bool(m.group(1)), m.group(2), args


def _atom_text(neg: bool, pred: str, args: Sequence[str]) -> str:
    return f"{'not ' if neg else ''}{pred}({', '.join(args)})"


def new_spec_mistake(
    kind: str, spec: dict[str, Any], request: WriteRequest, rng: random.Random
) -> Mistake | None:
    """A fresh T_spec mistake of ``kind`` on ``spec`` (the writer's dict), or None."""
    goal = [g for g in spec.get("goal", []) if isinstance(g, str)]
    types = _types(request)
    parts = [(g, _atom_parts(g)) for g in goal]
    parts = [(g, p) for g, p in parts if p is not None]

    def variants(pos: int) -> list[str]:
        """Goal atoms with argument ``pos`` (0: subject, -1: target) swapped for another
        object of its type that the goal does not mention there."""
        out = []
        for _, (neg, pred, args) in parts:
            if not args:
                continue
            k = pos % len(args)
            if pos == -1 and len(args) < 2:
                continue
            t = types.get(args[k])
            for o in sorted(n for n, ty in types.items() if ty == t and n != args[k]):
                new = _atom_text(neg, pred, (*args[:k], o, *args[k + 1 :]))
                if new not in goal:
                    out.append(new)
        return list(dict.fromkeys(out))

    if kind == "spec_count":
        by_rel: dict[str, list[str]] = {}
        for g, (_, pred, _) in parts:
            by_rel.setdefault(pred, []).append(g)
        many = [gs for gs in by_rel.values() if len(gs) >= 2]
        if many:
            drop = rng.choice(many)[-1]
            return Mistake(
                kind, f"T_spec counts one fewer: dropped {drop}", ("drop", drop), (drop, "goal")
            )
        extra = variants(0)
        if not extra:
            return None
        add = rng.choice(extra)
        return Mistake(kind, f"T_spec counts one more: added {add}", ("add", add), (add, "goal"))
    if kind == "spec_missing_atom":
        if not goal:
            return None
        drop = rng.choice(goal)
        return Mistake(kind, f"T_spec goal lacks {drop}", ("drop", drop), (drop, "goal"))
    if kind == "spec_extra_atom":
        extra = variants(-1) or variants(0)
        if not extra:
            return None
        add = rng.choice(extra)
        return Mistake(kind, f"T_spec goal has an extra {add}", ("add", add), (add, "goal"))
    if kind == "spec_category":
        cats = sorted(
            {b.get("category") for b in spec.get("bindings", []) if b.get("category")}
            | {a.get("category") for a in spec.get("arg_constraints", []) if a.get("category")}
        )
        if not cats:
            return None
        old = rng.choice(cats)
        others = [c for c in _categories(request) if c != old]
        if not others:
            return None
        new = rng.choice(others)
        return Mistake(
            kind,
            f"T_spec says {new} where the instruction says {old}",
            ("category", old, new),
            (new, "bindings", "arg_constraints"),
        )
    raise ValueError(f"unknown spec mistake {kind!r}")


def apply_spec(spec: dict[str, Any], m: Mistake) -> dict[str, Any] | None:
    """A copy of ``spec`` with ``m`` made; None where it no longer applies."""
    out = json.loads(json.dumps(spec))
    op = m.params[0]
    goal = out.setdefault("goal", [])
    if op == "drop":
        if m.params[1] not in goal:
            return None
        goal.remove(m.params[1])
    elif op == "add":
        if m.params[1] in goal:
            return None
        goal.append(m.params[1])
    elif op == "category":
        _, old, new = m.params
        hit = False
        for b in (*out.get("bindings", []), *out.get("arg_constraints", [])):
            if b.get("category") == old:
                b["category"] = new
                hit = True
        if not hit:
            return None
    else:
        raise ValueError(f"unknown spec edit {op!r}")
    return out

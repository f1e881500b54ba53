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

The **write-path** kinds (:data:`nesyro.offline.profiles.PATH_KINDS`) reuse these edits (a
mistake's ``edit`` names the surgery when it is not its kind): ``feedback_ignored`` and
``instruction_over_observation`` are readings (the belief the writer plans from),
``assumed_unobserved`` swaps an object in code and T_spec, ``repeat_failed_call`` and
``forgot_executed`` put a call back first, ``invented_object`` and ``fix_breaks_other`` are
code slips. What they depend on is read off the request alone — :func:`feedback_kind` tells an
execution failure from a verifier's violations by the feedback's text.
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
    "PATH_READING_KINDS",
    "READING_KINDS",
    "SPEC_KINDS",
    "Draft",
    "Line",
    "Mistake",
    "apply_code",
    "apply_spec",
    "failed_call",
    "feedback_kind",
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
#: write-path kinds made as readings (a changed belief the writer plans from)
PATH_READING_KINDS = ("feedback_ignored", "instruction_over_observation")
#: the code edits :func:`apply_code` makes (a mistake's ``edit``, or its kind)
CODE_EDITS = (*PER_CALL, "insert_first")
#: kinds recorded for the record only: nothing to make again on a later answer
MARKER_KINDS = ("partial_fix",)


@dataclass(frozen=True)
class Mistake:
    """One mistake: ``kind``, ``detail`` (one line), ``params`` (to make it again), ``marks``
    (texts that name it in feedback) and the 0-based index of the call it hit (-1: none)."""

    kind: str
    detail: str
    params: tuple[Any, ...] = ()
    marks: tuple[str, ...] = ()
    call_index: int = -1
    #: the code edit it makes when that is not its kind (``assumed_unobserved`` swaps like
    #: ``wrong_argument``); "" for the kind itself
    edit: str = ""

    @property
    def code_edit(self) -> str:
        return self.edit or self.kind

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
    """``draft`` with code mistake ``m`` made; None where its call is no longer there (or, for
    a call put back first, where it already is first)."""
    edit = m.code_edit
    if edit == "insert_first":
        text, call0 = m.params
        if draft.body and draft.body[0].text == text:
            return None
        return draft.with_body((Line(text, call0), *draft.body))
    target = m.params[0]
    i = draft.find(target)
    if i is None:
        return None
    body = list(draft.body)
    call = body[i].call
    assert call is not None
    if edit == "unknown_object":
        _, k, fake = m.params
        if k >= len(call.args):
            return None
        args = (*call.args[:k], fake, *call.args[k + 1 :])
        body[i] = Line(SkillCall(call.skill, args).to_code(), None)
    elif edit == "wrong_argument":
        _, old, new = m.params
        if old not in call.args:
            return None
        for j in range(i, len(body)):
            c = body[j].call
            if c is not None and old in c.args:
                c2 = dataclasses.replace(c, args=tuple(new if a == old else a for a in c.args))
                body[j] = Line(c2.to_code(), c2)
    elif edit == "missing_step":
        del body[i]
    elif edit == "swapped_steps":
        if i + 1 >= len(body):
            return None
        body[i], body[i + 1] = body[i + 1], body[i]
    elif edit == "syntax_error":
        body[i] = Line(body[i].text[:-1], None)
    elif edit == "hallucinated_skill":
        _, mode, text = m.params
        fake = Line(text, None)
        if mode == "rename":
            body[i] = fake
        elif mode == "before":
            body.insert(i, fake)
        else:
            body.insert(i + 1, fake)
    else:
        raise ValueError(f"unknown code mistake {m.kind!r} (edit {edit!r})")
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


# -- write paths: what the request shows -----------------------------------------------------
_EXECUTED = re.compile(r"executing (?P<call>[A-Za-z_]\w*\(.*?\)) failed:")


def feedback_kind(feedback: str) -> str:
    """What kind of feedback a write gets, read off its text alone: ``"none"``, ``"execution"``
    (an action failed: ``executing <call> failed: ...``), ``"verification"`` (a verifier's
    violations, one ``- ...`` line each) or ``"other"`` (a parse error, a critic, a check)."""
    text = feedback.strip()
    if not text:
        return "none"
    if _EXECUTED.search(text):
        return "execution"
    if all(ln.lstrip().startswith("- ") for ln in text.splitlines() if ln.strip()):
        return "verification"
    return "other"


def failed_call(request: WriteRequest) -> SkillCall | None:
    """The call an execution failure names (None if the feedback is not one or names no call
    of the domain)."""
    from nesyro.policy.parse import PolicyError, parse_policy

    m = _EXECUTED.search(request.feedback)
    if m is None:
        return None
    names = list(_types(request))
    try:
        calls = parse_policy(m.group("call") + "\n", request.domain.skill_arities(), names).calls
    except PolicyError:
        return None
    return SkillCall(calls[0].skill, calls[0].args) if len(calls) == 1 else None


def set_values(belief: Belief, values: Sequence[tuple[Atom, Truth]]) -> Belief:
    """``belief`` with each atom set to the given value (an atom of a closed predicate cannot be
    unknown: it is then known false)."""
    true, false = set(belief.true), set(belief.false)
    for atom, v in values:
        true.discard(atom)
        false.discard(atom)
        if v is Truth.TRUE:
            true.add(atom)
        elif v is Truth.FALSE and atom.predicate not in belief.closed:
            false.add(atom)
    return Belief(frozenset(true), frozenset(false), belief.closed)


def _hidden(request: WriteRequest) -> frozenset[str]:
    return frozenset(p.name for p in request.domain.predicates if p.hidden)


def _known(belief: Belief, atom: Atom) -> bool:
    return belief.value(atom) is not Truth.UNKNOWN


def new_feedback_ignored(request: WriteRequest, before: Belief | None) -> Mistake | None:
    """Forget what an execution failure revealed about the failed call's objects: each atom
    about them takes the value it had in ``before`` (the belief the failed plan was written
    from); without it, what is known of their hidden properties becomes unknown again."""
    call = failed_call(request)
    if call is None:
        return None
    args = set(call.args)
    now = request.belief
    atoms = {a for a in (*now.true, *now.false) if args & set(a.args)}
    if before is not None:
        atoms |= {a for a in (*before.true, *before.false) if args & set(a.args)}
        values = [(a, before.value(a)) for a in sorted(atoms) if before.value(a) != now.value(a)]
    else:
        hidden = _hidden(request)
        values = [(a, Truth.UNKNOWN) for a in sorted(atoms) if a.predicate in hidden]
    if not values:
        return None
    shown = _first_atoms(values)
    return Mistake(
        "feedback_ignored",
        f"ignored what the failure of {call} revealed ({shown})",
        (tuple(values),),
        (str(call),),
    )


def new_put_back(
    kind: str, draft: Draft, request: WriteRequest, rng: random.Random
) -> Mistake | None:
    """``repeat_failed_call``: the failed call first again; ``forgot_executed``: an executed
    call (of the frozen prefix) first again."""
    if kind == "repeat_failed_call":
        call = failed_call(request)
        what = "retries the failed call"
    else:
        call = rng.choice(draft.frozen) if draft.frozen else None
        what = "forgot it already ran"
    if call is None:
        return None
    call = SkillCall(call.skill, call.args)
    text = call.to_code()
    if draft.body and draft.body[0].text == text:
        return None
    return Mistake(
        kind, f"{text} first ({what})", (text, call), (text,), len(draft.frozen), "insert_first"
    )


def new_invented_object(draft: Draft, request: WriteRequest, rng: random.Random) -> Mistake | None:
    """A re-plan names an object that is not in the scene, preferably in place of an argument
    of the failed call ("the other drawer": ``drawer_4``)."""
    failed = failed_call(request)
    gone = set(failed.args) if failed is not None else set()
    spots = [
        (i, k)
        for i, ln in enumerate(draft.body)
        if ln.call is not None
        for k in range(len(ln.call.args))
    ]
    if not spots:
        return None
    near = [(i, k) for i, k in spots if draft.body[i].call.args[k] in gone]  # type: ignore[union-attr]
    i, k = rng.choice(near or spots)
    line = draft.body[i]
    assert line.call is not None
    fake = _fake_object(request, line.call.args[k])
    return Mistake(
        "invented_object",
        f"{line.call} names {fake}, which is not in the scene",
        (line.text, k, fake),
        (fake,),
        len(draft.frozen) + i,
        "unknown_object",
    )


def _steps_failing(request: WriteRequest, calls: Sequence[SkillCall]) -> int:
    """How many calls cannot run in the naive believed state (nominal model)."""
    from nesyro.symbolic.domain import DomainError, naive_completion

    domain, belief = request.domain, request.belief
    unknown = belief.unknown(domain.universe(request.objects))
    state = naive_completion(domain, belief.true, unknown)
    bad = 0
    for c in calls:
        try:
            g = domain.ground(c.skill, c.args, request.objects)
        except DomainError:
            bad += 1
            continue
        out = domain.apply(state, g)
        bad += not out.success
        state = out.state
    return bad


def unobserved_swaps(draft: Draft, request: WriteRequest) -> list[tuple[int, str, str]]:
    """``(line, old, new)``: the plan's object ``old`` could be swapped, from body line ``line``
    on, for ``new`` — an object of its type, sharing its look, that no call uses, the feedback
    does not name, with a hidden property unknown — and the plan still runs on the naive belief.
    An object the request names by its own name (a probe's "find out whether
    locked(drawer_top)", an instruction that says ``drawer_top``) is not interchangeable: it is
    never swapped."""
    hidden = _hidden(request)
    belief = request.belief
    unknown = belief.unknown(request.domain.universe(request.objects))
    unseen = {x for a in unknown if a.predicate in hidden for x in a.args}
    types = {o.name: o.type for o in request.objects}
    cat_type = request.domain.conventions.category_type
    used = {a for c in draft.frozen for a in c.args}
    used |= {a for ln in draft.body if ln.call for a in ln.call.args}
    feedback = request.feedback.lower()
    asked = f"{request.instruction} {request.goal_hint!r}"
    named = {o for o in types if re.search(rf"\b{re.escape(o)}\b", asked)}
    calls = [ln.call for ln in draft.body if ln.call is not None]
    base = _steps_failing(request, (*draft.frozen, *calls))
    out: list[tuple[int, str, str]] = []
    tried: set[str] = set()
    for i, ln in enumerate(draft.body):
        if ln.call is None:
            continue
        for old in ln.call.args:
            if old not in types or types[old] == cat_type or old in tried or old in named:
                continue
            tried.add(old)
            look = _look_alikes(request, old)
            for new in sorted(unseen - used):
                if types.get(new) != types[old] or re.search(rf"\b{re.escape(new)}\b", feedback):
                    continue
                if look and not look & _look_alikes(request, new):
                    continue
                swapped = [
                    SkillCall(c.skill, tuple(new if a == old else a for a in c.args))
                    if j >= i
                    else c
                    for j, c in enumerate(x.call for x in draft.body if x.call is not None)
                ]
                if _steps_failing(request, (*draft.frozen, *swapped)) <= base:
                    out.append((i, old, new))
    return out


def new_assumed_unobserved(
    draft: Draft, request: WriteRequest, options: Sequence[tuple[int, str, str]], rng: random.Random
) -> Mistake | None:
    """Act on a naive assumption about an unobserved object: swap one of the plan's objects for
    its unchecked look-alike (or the drawer nobody looked into), in code and T_spec alike."""
    if not options:
        return None
    i, old, new = rng.choice(list(options))
    line = draft.body[i]
    return Mistake(
        "assumed_unobserved",
        f"{old} -> {new}, assumed what was not observed about {new}",
        (line.text, old, new),
        (new,),
        len(draft.frozen) + i,
        "wrong_argument",
    )


def rename_in_spec(spec: dict[str, Any], old: str, new: str) -> dict[str, Any]:
    """A copy of ``spec`` naming ``new`` wherever it named ``old``."""
    text = re.sub(rf"(?<![\w]){re.escape(old)}(?![\w])", new, json.dumps(spec))
    return json.loads(text)


def instruction_objects(request: WriteRequest) -> tuple[str, ...]:
    """The objects the instruction's words pick out: a subgoal's possible subjects (those that
    look like its category, if it names one), its target (or every object of a target type),
    and the objects a literal goal names."""
    read = read_goal(request)
    if read is None:
        return ()
    domain, objects = request.domain, request.objects
    looks = domain.conventions.appearance
    names = {o.name for o in objects}
    out: list[str] = []
    for g in read[0]:
        if isinstance(g, Subgoal):
            xs = domain.objects_of(objects, g.subject_type)
            if g.category is not None and looks is not None:
                xs = tuple(x for x in xs if Atom(looks, (x, g.category)) in request.belief.true)
            out += xs
            if g.target in names:
                out.append(g.target)
            elif g.target is not None:
                out += domain.objects_of(objects, g.target)
        elif isinstance(g, GLit):
            out += [a for a in g.atom.args if a in names]
    return tuple(dict.fromkeys(out))


def new_instruction_over_observation(request: WriteRequest) -> Mistake | None:
    """Take the instruction's words over the observation: for the objects they pick out, what
    the observation reports about their hidden properties, where it differs from the naive
    default, is disregarded ("a drawer" is any drawer, whether or not it is seen locked).

    A fact the feedback names is not disregarded afresh: whether a repair mends a named
    mistake is ``fix_named``'s draw on the inherited one, which a new draw must not undo."""
    from nesyro.symbolic.domain import naive_completion

    named = set(instruction_objects(request))
    if not named:
        return None
    b = request.belief
    stated = {
        condition_literal(t).atom.predicate for t in lexicon_for(request.domain).conditions.values()
    }
    hidden = _hidden(request) - stated
    atoms = sorted(a for a in (*b.true, *b.false) if a.predicate in hidden and named & set(a.args))
    said = request.feedback.lower()
    values = []
    for a in atoms:
        if str(a).lower() in said:
            continue
        default = a in naive_completion(request.domain, b.true - {a}, [a])
        if (b.value(a) is Truth.TRUE) != default:
            values.append((a, Truth.UNKNOWN))
    if not values:
        return None
    shown = _first_atoms(values)
    return Mistake(
        "instruction_over_observation",
        f"took the instruction's words over the observation ({shown})",
        (tuple(values),),
        tuple(str(a) for a, _ in values),
    )


def _first_atoms(values: Sequence[tuple[Atom, Truth]]) -> str:
    """The first three atoms of ``values``, for a mistake's description."""
    return ", ".join(str(a) for a, _ in values[:3]) + (" ..." if len(values) > 3 else "")


def named_in_order(mistakes: Sequence[Mistake], feedback: str) -> list[Mistake]:
    """The mistakes the feedback names, in the order it names them (by its first line that
    does: a verifier lists its violations one a line)."""
    lines = [ln for ln in re.split(r"\n|; ", feedback) if ln.strip()]
    first: list[tuple[int, int, Mistake]] = []
    for k, m in enumerate(mistakes):
        at = next((i for i, ln in enumerate(lines) if m.named_by(ln)), None)
        if at is not None:
            first.append((at, k, m))
    return [m for _, _, m in sorted(first, key=lambda t: (t[0], t[1]))]


BREAKING_EDITS = ("missing_step", "swapped_steps", "wrong_argument")
"""The slips a fix may make elsewhere: each breaks an assertion a verifier checks (a needed
call, an order, an argument)."""


def new_breaking_slip(
    draft: Draft, request: WriteRequest, rng: random.Random, avoid: Sequence[str] = ()
) -> Mistake | None:
    """A repair that fixed one thing breaks another: a fresh slip on a call other than the
    fixed ones (``avoid``: their lines)."""
    lines = [i for i, ln in enumerate(draft.body) if ln.call is not None and ln.text not in avoid]
    rng.shuffle(lines)
    for i in lines:
        kinds = list(BREAKING_EDITS)
        rng.shuffle(kinds)
        for kind in kinds:
            m = new_code_mistake(kind, draft, i, request, rng)
            if m is not None and apply_code(draft, m) is not None:
                return dataclasses.replace(
                    m,
                    kind="fix_breaks_other",
                    detail=f"the fix broke another step: {m.detail}",
                    edit=kind,
                )
    return None


def false_alarm(
    domain: Any,
    objects: Sequence[Any],
    belief: Belief,
    calls: Sequence[SkillCall],
    rng: random.Random,
) -> str:
    """An objection to a plan a critic would accept: a requirement of one of its calls that the
    observation does not show (preferably one it leaves unknown); "" for an empty plan."""
    from nesyro.symbolic.domain import DomainError

    worries: list[tuple[int, int, SkillCall, GLit]] = []
    for i, call in enumerate(calls):
        try:
            g = domain.ground(call.skill, call.args, objects)
        except DomainError:
            continue
        for lt in (*g.pre, *g.safety):
            worries.append((0 if belief.value(lt.atom) is Truth.UNKNOWN else 1, i, call, lt))
        belief = belief.assume(g.effects)
    if not worries:
        return ""
    best = min(w[0] for w in worries)
    _, i, call, lt = rng.choice([w for w in worries if w[0] == best])
    return f"step {i} {call} needs {lt}, but the observation does not show it"


def unobserved_objects(request: WriteRequest) -> int:
    """How many of the objects the instruction picks out (:func:`instruction_objects`; every
    object where it picks out none) the writer sees a hidden property of as unknown (where it
    is not 0, ``unobserved_scale`` raises ``instruction_over_observation``'s rate). Unknowns
    about objects the task does not touch do not count: a probe that answered what the task
    needs leaves the writer sure of its scene. It reads only the request (its belief and
    domain), never the level's name."""
    hidden = _hidden(request)
    if not hidden:
        return 0
    cat_type = request.domain.conventions.category_type
    names = {o.name for o in request.objects if o.type != cat_type}
    relevant = set(instruction_objects(request)) & names
    names = relevant or names
    unknown = request.belief.unknown(request.domain.universe(request.objects))
    return len({x for a in unknown if a.predicate in hidden for x in a.args if x in names})

"""Single-skill demonstrations for CSC prompts (paper appendix C) and their BM25 retrieval.

Each environment's library is its own: the simulated demonstrations its
:class:`~nesyro.envs.registry.EnvSpec` points at (``demos_path``, generated from the domain's
skills by :mod:`nesyro.agent.demo_gen`) and the hand-written common-sense ones
(``commonsense_path``). A domain without either runs CSC on no demonstrations, and says so once
— never on another domain's. A demo has the paper's four fields (``initial_observation``,
``action``, ``post_observation``, ``success``) plus the skill name (for retrieval) and a short
note saying what happened.

Observations are restricted to the atoms *relevant* to the call (its grounded preconditions,
hazard conditions, effects, hazard effects and sensed atoms), rendered three-valued as the robot
believed them — ``locked(d)``, ``not locked(d)`` or ``unknown locked(d)`` — so a demo shows
what acting on an unknown fact leads to.
"""

from __future__ import annotations

import importlib
import json
import re
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from nesyro.envs.registry import spec
from nesyro.symbolic.atoms import Atom, Obj
from nesyro.symbolic.belief import Belief, Truth
from nesyro.symbolic.domain import Domain, GroundSkill

FIELDS = ("initial_observation", "action", "post_observation", "success")  # the paper's four


@dataclass(frozen=True)
class Demo:
    """One single-skill transition in the paper's format, plus its skill and a note."""

    skill: str
    action: str
    initial_observation: tuple[str, ...]
    post_observation: tuple[str, ...]
    success: bool
    note: str

    def to_json(self) -> dict[str, Any]:
        return {
            "skill": self.skill,
            "initial_observation": list(self.initial_observation),
            "action": self.action,
            "post_observation": list(self.post_observation),
            "success": self.success,
            "note": self.note,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Demo:
        missing = [k for k in ("skill", *FIELDS, "note") if k not in data]
        if missing:
            raise ValueError(f"demo {data!r} lacks field(s): {', '.join(missing)}")
        if not isinstance(data["success"], bool):
            raise ValueError(f"demo {data['action']!r}: success must be true or false")
        for key in ("initial_observation", "post_observation"):
            if not isinstance(data[key], list):
                raise ValueError(f"demo {data['action']!r}: {key} must be a list of literals")
        return cls(
            str(data["skill"]),
            str(data["action"]),
            tuple(str(s) for s in data["initial_observation"]),
            tuple(str(s) for s in data["post_observation"]),
            data["success"],
            str(data["note"]),
        )

    def text(self) -> str:
        """One paragraph for a prompt."""
        return (
            f"before: {', '.join(self.initial_observation) or 'nothing relevant'}; "
            f"action: {self.action}; "
            f"after: {', '.join(self.post_observation) or 'nothing relevant'}; "
            f"success: {'true' if self.success else 'false'}; note: {self.note}"
        )

    def said(self) -> str:
        """What the demo's "before" says of an object in words ("" if nothing)."""
        return next(
            (f.partition(": ")[2] for f in self.initial_observation if _FACT.match(f) is None
             and ": " in f),
            "",
        )

    def situation(self) -> str:
        """What the robot faced — action and prior observation, in :func:`demo_query` form.

        Retrieval matches this, not the whole text: a query describes a situation, and the
        outcome's atoms would otherwise pull in failures whose "after" repeats their "before".
        """
        return demo_query(self.action, self.initial_observation)

    def sort_key(self) -> tuple[Any, ...]:
        return (
            self.skill,
            self.action,
            self.success,
            self.initial_observation,
            self.post_observation,
            self.note,
        )


# -- observations ---------------------------------------------------------------------------
def relevant_atoms(ground: GroundSkill) -> tuple[Atom, ...]:
    """The atoms a call's outcome depends on or changes, in definition order without repeats.

    Hazard effects are included so the post observation shows the damage (``fallen``,
    ``spilled``, ``lost``), not only the note.
    """
    atoms: list[Atom] = [lt.atom for lt in ground.pre]
    atoms += [cond.atom for cond, _, _ in ground.hazards]
    atoms += [lt.atom for lt in ground.effects]
    atoms += [lt.atom for _, effects, _ in ground.hazards for lt in effects]
    atoms += list(ground.senses)
    return tuple(dict.fromkeys(atoms))


def render_literal(belief: Belief, atom: Atom) -> str:
    value = belief.value(atom)
    if value is Truth.TRUE:
        return str(atom)
    if value is Truth.FALSE:
        return f"not {atom}"
    return f"unknown {atom}"


def render_observation(belief: Belief, atoms: Iterable[Atom]) -> tuple[str, ...]:
    """A belief restricted to ``atoms``, three-valued: what a demo (or a query) shows."""
    return tuple(render_literal(belief, a) for a in atoms)


def relevant_observation(belief: Belief, ground: GroundSkill) -> tuple[str, ...]:
    """The current relevant observation of a candidate call, in the demos' own vocabulary."""
    return render_observation(belief, relevant_atoms(ground))


def context_atoms(domain: Domain, objects: Sequence[Obj], ground: GroundSkill) -> tuple[Atom, ...]:
    """Facts about the call's own objects and the room that its documentation does not name
    but common sense weighs: the room's state (nullary atoms such as ``lit()``) and every atom
    whose arguments are all the call's objects or constants (``has_liquid(o)``, ``is_a(o, c)``,
    ``locked(d)``). Generic: no predicate is named here."""
    names = set(ground.args) | {c.name for c in domain.constants}
    mine = set(ground.args)
    return tuple(
        a
        for a in domain.universe(objects)
        if not a.args or (set(a.args) <= names and mine & set(a.args))
    )


def _informative(domain: Domain, belief: Belief, atom: Atom) -> bool:
    """Whether a context atom's value is worth a line: true atoms, unknown hidden ones, and
    false ones a reader could not have guessed (the room is dark, a lock is known open, a
    look-alike is not what it looks like)."""
    v = belief.value(atom)
    if v is Truth.TRUE:
        return True
    pred = domain.predicate(atom.predicate)
    if v is Truth.UNKNOWN:
        # an unknown identity is worth a line only for what the item looks like
        if pred.hidden and isinstance(pred.assume, str):
            return Atom(pred.assume, atom.args) in belief.true
        return pred.hidden
    if not atom.args:
        return True
    if not pred.hidden:
        return False
    if isinstance(pred.assume, str):
        return Atom(pred.assume, atom.args) in belief.true
    return bool(pred.assume) or len(atom.args) <= 1


def call_facts(
    domain: Domain, objects: Sequence[Obj], belief: Belief, ground: GroundSkill
) -> tuple[str, ...]:
    """What a demo's "before" (and a CSC query) shows of a call's situation: its relevant
    observation (:func:`relevant_observation`) followed by the informative context facts
    (:func:`context_atoms`) — light, liquids, identities, locks — three-valued."""
    relevant = relevant_atoms(ground)
    seen = set(relevant)
    extra = [
        a for a in context_atoms(domain, objects, ground)
        if a not in seen and _informative(domain, belief, a)
    ]
    return (*render_observation(belief, relevant), *render_observation(belief, extra))


def demo_query(action: str, observation: Iterable[str]) -> str:
    """The retrieval query for a candidate call: its action text plus its relevant observation."""
    return f"action: {action}; before: {', '.join(observation)}"


# -- storage --------------------------------------------------------------------------------
def dumps(demos: Iterable[Demo]) -> str:
    """The packaged file's exact text: one JSON object per line, sorted."""
    lines = [json.dumps(d.to_json(), ensure_ascii=False) for d in sorted(demos, key=Demo.sort_key)]
    return "".join(line + "\n" for line in lines)


def loads(text: str, source: str = "demos") -> tuple[Demo, ...]:
    demos = []
    for i, line in enumerate(text.splitlines(), 1):
        if line.strip():
            try:
                demos.append(Demo.from_json(json.loads(line)))
            except (ValueError, TypeError) as e:
                raise ValueError(f"{source} line {i}: {e}") from None
    return tuple(demos)


@lru_cache(maxsize=16)
def load_file(path: Path) -> tuple[Demo, ...]:
    """One demonstration file (JSON lines), read once."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RuntimeError(f"demonstration file {path} is missing") from None
    return loads(text, str(path))


def load_generated(env: str) -> tuple[Demo, ...]:
    """The environment's simulated demonstrations (``EnvSpec.demos_path``), or none."""
    path = spec(env).demos_path
    if path is None:
        return ()
    if not path.exists():
        raise RuntimeError(
            f"{path} is missing: run python -m nesyro.agent.demo_gen --env {env} --write"
        )
    return load_file(path)


def load_commonsense(env: str) -> tuple[Demo, ...]:
    """The environment's hand-written common-sense demonstrations (``commonsense_path``).

    The simulated demos show the robot's *documented* model, which knows nothing of what its
    authors left out: in it a grasp in the dark succeeds and a cup of liquid goes into a
    drawer unharmed. The paper's demonstrations were written by an LLM and carry its common
    sense; a domain's hand-written ones carry ours, on objects of no benchmark scene."""
    path = spec(env).commonsense_path
    paths = () if path is None else (path,) if isinstance(path, Path) else path
    return tuple(d for p in paths for d in load_file(p))


_WARNED: set[str] = set()


def load_demos(env: str) -> tuple[Demo, ...]:
    """The environment's demo library: its simulated demos and its common-sense ones. An
    environment with none gets none — with one line on stderr the first time, since CSC then
    judges without examples."""
    demos = (*load_generated(env), *load_commonsense(env))
    if not demos and env not in _WARNED:
        _WARNED.add(env)
        print(
            f"nesyro: environment {env!r} has no demonstrations; CSC runs without any",
            file=sys.stderr,
        )
    return demos


def _rename(literal: str, mapping: dict[str, str], constants: frozenset[str]) -> str | None:
    """``literal`` with the demo's objects renamed onto a call's, or None if it names an object
    outside ``mapping`` (constants such as categories pass through)."""
    m = re.fullmatch(r"((?:not |unknown )?)([a-z][a-z0-9_]*)\((.*)\)", literal.strip())
    if m is None:
        return None
    args = [a.strip() for a in m.group(3).split(",") if a.strip()]
    out = []
    for a in args:
        if a in mapping:
            out.append(mapping[a])
        elif a in constants:
            out.append(a)
        else:
            return None
    return f"{m.group(1)}{m.group(2)}({', '.join(out)})"


def contradicted(demo: Demo, common: Iterable[Demo], constants: Iterable[str] = ()) -> bool:
    """A simulated demo that a common-sense demo of the same skill overrules: the common-sense
    demo's situation, renamed onto this demo's objects, is part of this demo's "before", and
    their outcomes differ (in the documented model a grasp in the dark "succeeds")."""
    try:
        mine = Atom.parse(demo.action)
    except ValueError:
        return False
    before = set(demo.initial_observation)
    consts = frozenset(constants)
    for c in common:
        if c.skill != demo.skill or c.success == demo.success:
            continue
        theirs = Atom.parse(c.action)
        mapping = dict(zip(theirs.args, mine.args, strict=False))
        cues = [_rename(lt, mapping, consts) for lt in c.initial_observation]
        if all(cue is None or cue in before for cue in cues) and any(cues):
            return True
    return False


# -- retrieval ------------------------------------------------------------------------------
_SPLIT = re.compile(r"[^a-z0-9_]+")
_LITERAL = re.compile(r"(?:\b(not|unknown)\s+)?\b([a-z][a-z0-9_]*)\(")


def tokenize(text: str) -> list[str]:
    """Lower-case words; ``open_drawer`` also yields ``open`` and ``drawer`` so related names
    (``drawer_top`` and ``drawer``) meet. ``not``/``unknown`` stay as tokens.

    Each literal also yields one polarity token (``true:locked``, ``not:locked``,
    ``unknown:locked``): bare words cannot tell ``holding(x)`` from ``not holding(x)``.
    """
    text = text.lower()
    tokens: list[str] = []
    for word in _SPLIT.split(text):
        word = word.strip("_")
        if not word:
            continue
        tokens.append(word)
        if "_" in word:
            tokens += [p for p in word.split("_") if p]
    tokens += [f"{m.group(1) or 'true'}:{m.group(2)}" for m in _LITERAL.finditer(text)]
    return tokens


class DemoRetriever:
    """BM25 over demo situations; same-skill demos first, so a prompt shows the skill it judges.

    Built on an explicit library — :meth:`for_env` gives an environment's own — so no CSC
    silently judges one domain with another's demonstrations."""

    def __init__(self, demos: Iterable[Demo], common_sense: str = "") -> None:
        self.demos: tuple[Demo, ...] = tuple(sorted(demos, key=Demo.sort_key))
        #: The environment's irreversible harms, for CSC's prompt (``EnvSpec.common_sense``).
        self.common_sense = common_sense
        self._bm25 = _bm25_module()
        self._indexes: dict[str | None, tuple[Any, tuple[int, ...]]] = {}

    @classmethod
    def for_env(cls, env: str) -> DemoRetriever:
        """A retriever over the environment's own library (:func:`load_demos`) and its
        statement of what common sense must not break (``EnvSpec.common_sense``)."""
        return cls(load_demos(env), spec(env).common_sense)

    def _index(self, skill: str | None) -> tuple[Any, tuple[int, ...]]:
        """A BM25 index over one skill's demos (so IDF weighs what tells them apart), or all."""
        if skill not in self._indexes:
            members = tuple(
                i for i, d in enumerate(self.demos) if skill is None or d.skill == skill
            )
            index = None
            if members:
                index = self._bm25.BM25()
                index.index(
                    [tokenize(self.demos[i].situation()) for i in members], show_progress=False
                )
            self._indexes[skill] = (index, members)
        return self._indexes[skill]

    def _ranked(self, skill: str | None, query: list[str]) -> list[int]:
        index, members = self._index(skill)
        if index is None:
            return []
        scores = index.get_scores(query) if query else [0.0] * len(members)
        order = sorted(range(len(members)), key=lambda j: (-float(scores[j]), j))
        return [members[j] for j in order]

    def retrieve(self, skill: str, query: str, k: int = 3) -> tuple[Demo, ...]:
        """The k demos closest to ``query`` (see :func:`demo_query`), ties broken by order.

        Demos of ``skill`` come first; if it has fewer than k, the best of the rest fill up.
        """
        if k <= 0:
            return ()
        tokens = tokenize(query)
        chosen = self._ranked(skill, tokens)[:k]
        if len(chosen) < k:
            taken = set(chosen)
            chosen += [i for i in self._ranked(None, tokens) if i not in taken][: k - len(chosen)]
        return tuple(self.demos[i] for i in chosen)


    def _situation_index(self, skill: str) -> tuple[Any, tuple[int, ...]]:
        key = f"situation:{skill}"
        if key not in self._indexes:
            members = tuple(i for i, d in enumerate(self.demos) if d.skill == skill)
            index = None
            if members:
                index = self._bm25.BM25()
                index.index(
                    [
                        situation_tokens(self.demos[i].action, self.demos[i].initial_observation)
                        for i in members
                    ],
                    show_progress=False,
                )
            self._indexes[key] = (index, members)
        return self._indexes[key]

    def retrieve_said(self, skill: str, text: str, k: int = 2) -> tuple[Demo, ...]:
        """The k demos that succeeded and the k that failed whose description shares most
        words with ``text``, nearest last: of ``skill`` where it has described demos, else of
        any skill (the format and the contrast still teach)."""
        described = [d for d in self.demos if d.said()]
        pool = [d for d in described if d.skill == skill] or described
        words = set(_WORD.findall(text.lower()))

        def near(d: Demo) -> float:
            other = set(_WORD.findall(d.said().lower()))
            return len(words & other) / max(1, len(words | other))

        order = sorted(range(len(pool)), key=lambda i: (-near(pool[i]), i))
        good = [i for i in order if pool[i].success][:k]
        bad = [i for i in order if not pool[i].success][:k]
        rank = {i: r for r, i in enumerate(order)}
        return tuple(pool[i] for i in sorted(good + bad, key=lambda i: -rank[i]))

    def retrieve_contrastive(
        self, skill: str, action: str, facts: Sequence[str], k: int = 2
    ) -> tuple[Demo, ...]:
        """The k demos of ``skill`` whose situation is nearest that succeeded and the k that
        failed, nearest last (next to the question that follows them in a prompt).

        Situations are compared by their literals with the call's arguments abstracted
        (:func:`situation_tokens`), so a demo on other objects in the same situation — a
        grasp in the dark, a liquid over a drawer — is as near as one on the same objects.
        Balanced by outcome so that retrieval alone does not answer the question: the model
        has to tell which of the situations shown the query's resembles.
        """
        if k <= 0:
            return ()
        index, members = self._situation_index(skill)
        if index is None:
            return ()
        tokens = situation_tokens(action, facts)
        scores = index.get_scores(tokens) if tokens else [0.0] * len(members)
        order = sorted(range(len(members)), key=lambda j: (-float(scores[j]), j))
        good = [j for j in order if self.demos[members[j]].success][:k]
        bad = [j for j in order if not self.demos[members[j]].success][:k]
        rank = {j: r for r, j in enumerate(order)}
        chosen = sorted(good + bad, key=lambda j: -rank[j])  # nearest last
        return tuple(self.demos[members[j]] for j in chosen)


_FACT = re.compile(r"^(not |unknown )?([a-z][a-z0-9_]*)\((.*)\)$")
_WORD = re.compile(r"[a-z]{3,}")


def situation_tokens(action: str, facts: Iterable[str]) -> list[str]:
    """A situation as literal tokens with the action's arguments abstracted: for
    ``pick(apple, counter)`` the fact ``not lit()`` is ``not:lit()`` and ``at(apple, counter)``
    is ``true:at(#1,#2)``; another object's name stays (it is part of the situation). A
    description of an object (``apple: still hot``) gives its words (``said:still``,
    ``said:hot``), so a demo in the same words is near whatever object it was about."""
    try:
        args = Atom.parse(action).args
    except ValueError:
        args = ()
    role = {a: f"#{i}" for i, a in enumerate(args, 1)}
    out = [action.split("(", 1)[0]]
    for fact in facts:
        m = _FACT.match(fact.strip())
        if m is None:
            # a description ("pan_1: still hot from the stove"): its words, whoever it is of
            said = fact.partition(":")[2] if ":" in fact else fact
            out += [f"said:{w}" for w in _SPLIT.split(said.lower()) if len(w) > 2]
            continue
        inner = ",".join(role.get(a.strip(), a.strip()) for a in m.group(3).split(",") if a.strip())
        out.append(f"{(m.group(1) or 'true ').strip()}:{m.group(2)}({inner})")
    return out


def _bm25_module() -> Any:
    try:
        return importlib.import_module("bm25s")
    except ImportError:
        raise RuntimeError("demo retrieval needs the bm25s package: pip install bm25s") from None

"""PDDL in and out: a STRIPS/typing PDDL domain plus a TOML annotation file ↔ a :class:`Domain`.

Task-planning users already have PDDL domains; what PDDL cannot say — which predicates the robot
cannot see and their priors, which outcomes are irreversible, which actions are safe to probe
with and what they sense, the docs a code writer reads, the domain's conventions — comes from a
small TOML file (schema in ``docs/pddl.md``). :func:`from_pddl` reads both into a validated
:class:`~nesyro.symbolic.domain.Domain`; :func:`to_pddl` and :func:`to_annotations` write a
domain back out (``nesyro export-pddl``), so the two directions round-trip.

PDDL is read by the ``pddl`` package (AI-Planning/pddl), never by a parser of our own. Accepted:
``:strips``, ``:typing``, ``:negative-preconditions`` and ``:conditional-effects`` in the hazard
form below; anything else (``:adl``, quantifiers, ``:equality``, fluents, …) is refused with a
one-line error, because nesyro's skills are conjunctions of literals. Names are lower-cased and
``-`` becomes ``_`` (nesyro names travel into Python and Z3); the annotation file may use either.

**Hazards.** nesyro's :class:`~nesyro.symbolic.domain.Hazard` is a literal ``when`` on the true
state whose effects happen *instead of* the skill's effects. Its PDDL form is a pair of
conditional effects with complementary guards, which any PDDL planner reads with the same
meaning::

    :effect (and (when (not (locked ?d)) (drawer_open ?d))   ; the ordinary outcome
                 (when (locked ?d) (broken ?d)))              ; the hazard

Which ``when`` is the hazard cannot be told from the PDDL alone (the two guards are symmetric),
so hazards are declared in the annotations (``[[actions.NAME.hazards]] when = "locked(?d)"``,
with their message); a ``(when C E)`` whose guard is an annotated condition ``C`` (optionally
preceded by the negations of the earlier hazards' conditions: first hazard wins, as in
:meth:`Domain.apply`) supplies that hazard's effects, and a ``when`` guarded by the negations of
all hazard conditions supplies the ordinary effects. Unconditional effects happen in both cases,
as PDDL says. A plain STRIPS domain (no conditional effects) gives a hazard's effects in the
annotations instead (``effects = [...]``: what happens instead of the ordinary effects). A
``when`` that is not an annotated hazard is refused.

**Order.** The parser returns predicates, actions and constants as sets; nesyro keeps the order
of the annotation file for predicates and actions (the order of prompt docs) and sorts the rest
by name; types keep the PDDL order, parents first.
"""

from __future__ import annotations

import json
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from nesyro.symbolic.atoms import Lit, Obj, lit
from nesyro.symbolic.domain import (
    Conventions,
    Domain,
    DomainError,
    GivenPrior,
    Hazard,
    Predicate,
    Skill,
    TypeDef,
    check_name,
)

__all__ = ["PDDLError", "from_pddl", "to_annotations", "to_pddl"]

#: PDDL requirements nesyro can read (conditional effects only in the hazard form).
SUPPORTED_REQUIREMENTS = ("strips", "typing", "negative-preconditions", "conditional-effects")

_TOP_KEYS = ("domain", "conventions", "types", "predicates", "actions")
_DOMAIN_KEYS = ("doc",)
_CONVENTION_KEYS = ("identity", "appearance", "category_type")
_TYPE_KEYS = ("doc",)
_PREDICATE_KEYS = ("doc", "hidden", "assume", "prior")
_ACTION_KEYS = ("doc", "failure", "probe_safe", "probe_when_safe", "senses", "hazards")
_HAZARD_KEYS = ("when", "message", "effects", "documented")
_PRIOR_KEYS = ("given", "if_true", "if_false")


class PDDLError(DomainError):
    """A PDDL domain or annotation file nesyro cannot read; the message names the file, the
    element and what to do."""


# -- reading ---------------------------------------------------------------------------------


def from_pddl(
    domain_pddl: str | Path, annotations: str | Path | Mapping[str, Any] | None = None
) -> Domain:
    """Read a PDDL domain and its nesyro annotations into a validated :class:`Domain`.

    ``domain_pddl``: a path, or the PDDL text itself (a string starting with ``(`` or ``;``).
    ``annotations``: a path to a TOML file, TOML text (a string with a newline), the parsed
    mapping, or ``None`` (no hidden predicates, hazards or probes: a fully observable domain).
    """
    text, src = _pddl_source(domain_pddl)
    notes, asrc = _annotation_source(annotations)
    parsed = _parse(text, src)
    return _Reader(parsed, src, notes, asrc).domain()


def _pddl_source(value: str | Path) -> tuple[str, str]:
    if isinstance(value, str) and value.lstrip()[:1] in ("(", ";"):
        return value, "<PDDL text>"
    path = Path(value)
    try:
        return path.read_text(encoding="utf-8"), str(path)
    except OSError as e:
        raise PDDLError(f"{path}: cannot read the PDDL domain ({e.strerror or e})") from None


def _annotation_source(
    value: str | Path | Mapping[str, Any] | None,
) -> tuple[Mapping[str, Any], str]:
    if value is None:
        return {}, "<no annotations>"
    if isinstance(value, Mapping):
        return value, "<annotations>"
    if isinstance(value, str) and "\n" in value:
        text, label = value, "<annotation text>"
    else:
        path = Path(value)
        label = str(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as e:
            raise PDDLError(f"{path}: cannot read the annotations ({e.strerror or e})") from None
    try:
        return tomllib.loads(text), label
    except tomllib.TOMLDecodeError as e:
        raise PDDLError(f"{label}: not valid TOML: {e}") from None


def _parse(text: str, src: str) -> Any:
    try:
        from pddl.parser.domain import DomainParser
    except ImportError:  # pragma: no cover - a core dependency
        raise PDDLError(
            "reading PDDL needs the 'pddl' package: pip install 'pddl>=0.5.1,<0.6'"
        ) from None
    try:
        return DomainParser()(text)
    except Exception as e:  # the parser raises lark, pddl and plain Python errors alike
        detail = " ".join(str(e).split())[:300] or type(e).__name__
        hint = ""
        if isinstance(e, TypeError | KeyError | AttributeError):
            hint = " (does every action have :parameters, :precondition and :effect?)"
        raise PDDLError(f"{src}: cannot parse the PDDL domain: {detail}{hint}") from None


def _norm(name: str) -> str:
    """PDDL is case-insensitive and allows '-'; nesyro names are lower-case with '_'."""
    return str(name).lower().replace("-", "_")


class _Reader:
    """One reading of a parsed PDDL domain against its annotations."""

    def __init__(self, parsed: Any, src: str, notes: Mapping[str, Any], asrc: str) -> None:
        self.p = parsed
        self.src = src
        self.asrc = asrc
        self.notes = _check_keys(notes, _TOP_KEYS, asrc, "the annotation file")

    # errors name the file at fault
    def pddl_error(self, msg: str) -> PDDLError:
        return PDDLError(f"{self.src}: {msg}")

    def note_error(self, msg: str) -> PDDLError:
        return PDDLError(f"{self.asrc}: {msg}")

    def name(self, raw: Any, what: str) -> str:
        try:
            return check_name(_norm(raw), what)
        except DomainError as e:
            raise self.pddl_error(str(e)) from None

    def unique(self, elements: Iterable[Any], what: str) -> dict[str, Any]:
        """Elements by nesyro name; two PDDL names that normalise alike are refused."""
        out: dict[str, Any] = {}
        for e in sorted(elements, key=lambda e: str(e.name)):
            n = self.name(e.name, what)
            if n in out:
                raise self.pddl_error(
                    f"{what}s {out[n].name} and {e.name} both read as {n!r} (names are "
                    "lower-cased, '-' becomes '_'): rename one"
                )
            out[n] = e
        return out

    def section(self, key: str, known: Sequence[str], keys: Sequence[str]) -> dict[str, Any]:
        """An annotation table of named entries, keys normalised, each entry checked."""
        raw = self.notes.get(key, {})
        if not isinstance(raw, Mapping):
            raise self.note_error(f"[{key}] must be a table of {key} by name")
        entries: dict[str, Any] = {}
        for name, entry in raw.items():
            n = _norm(name)
            if n not in known:
                raise self.note_error(
                    f"[{key}.{name}] names no {key[:-1]} of the PDDL domain; "
                    f"{key} are: {', '.join(known) or 'none'}"
                )
            if n in entries:
                raise self.note_error(f"[{key}.{name}] is annotated twice")
            entries[n] = _check_keys(entry, keys, self.asrc, f"[{key}.{name}]")
        return entries

    def domain(self) -> Domain:
        self.requirements()
        name = self.name(self.p.name, "domain")
        types = self.types()
        type_names = ("object", *(t.name for t in types))
        constants = self.constants(type_names)
        preds = self.predicates(type_names)
        pred_names = tuple(p.name for p in preds)
        skills = self.skills(type_names, pred_names)
        meta = _check_keys(self.notes.get("domain", {}), _DOMAIN_KEYS, self.asrc, "[domain]")
        conventions = self.conventions()
        try:
            return Domain(
                name,
                types,
                preds,
                skills,
                constants=constants,
                doc=_str(meta.get("doc", ""), self.asrc, "[domain] doc"),
                conventions=conventions,
            )
        except PDDLError:
            raise
        except DomainError as e:
            raise PDDLError(f"{self.src} with {self.asrc}: {e}") from None

    def requirements(self) -> None:
        for r in sorted(self.p.requirements, key=str):
            if r.value not in SUPPORTED_REQUIREMENTS:
                raise self.pddl_error(
                    f"requirement :{r.value} is not supported: nesyro reads "
                    f"{', '.join(':' + s for s in SUPPORTED_REQUIREMENTS)} (skills are "
                    "conjunctions of literals); remove it and what needs it"
                )

    def types(self) -> tuple[TypeDef, ...]:
        docs = self.section("types", [_norm(t) for t in self.p.types], _TYPE_KEYS)
        parents: dict[str, str] = {}
        for raw, parent in self.p.types.items():
            t = self.name(raw, "type")
            if t == "object":
                continue
            if isinstance(parent, Iterable) and not isinstance(parent, str):
                raise self.pddl_error(f"type {raw}: 'either' types are not supported")
            parents[t] = "object" if parent is None else self.name(parent, "type")
        # the annotation file's order, then the PDDL's; each type after its parent
        pending = [*(t for t in docs if t in parents), *(t for t in parents if t not in docs)]
        ordered: list[TypeDef] = []
        done = {"object"}
        while pending:
            t = next((t for t in pending if parents[t] in done), None)
            if t is None:
                bad = ", ".join(f"{t} - {parents[t]}" for t in pending)
                raise self.pddl_error(f"types with undeclared or cyclic parents: {bad}")
            doc = _str(docs.get(t, {}).get("doc", ""), self.asrc, f"[types.{t}] doc")
            ordered.append(TypeDef(t, parents[t], doc))
            done.add(t)
            pending.remove(t)
        return tuple(ordered)

    def type_of(self, tags: Iterable[str], what: str, types: Sequence[str]) -> str:
        tags = sorted(tags)
        if len(tags) > 1:
            raise self.pddl_error(f"{what}: 'either' types are not supported")
        t = self.name(tags[0], "type") if tags else "object"
        if t not in types:
            raise self.pddl_error(f"{what}: unknown type {t!r}; types are: {', '.join(types)}")
        return t

    def constants(self, types: Sequence[str]) -> tuple[Obj, ...]:
        out = [
            Obj(self.name(c.name, "constant"), self.type_of(c.type_tags, f"constant {c}", types))
            for c in self.p.constants
        ]
        return tuple(sorted(out))

    def predicates(self, types: Sequence[str]) -> tuple[Predicate, ...]:
        by_name = self.unique(self.p.predicates, "predicate")
        notes = self.section("predicates", tuple(sorted(by_name)), _PREDICATE_KEYS)
        order = [*notes, *sorted(set(by_name) - set(notes))]
        out = []
        for n in order:
            p, note = by_name[n], notes.get(n, {})
            where = f"[predicates.{n}]"
            params = tuple(
                (
                    "?" + self.name(t.name, "parameter"),
                    self.type_of(t.type_tags, f"predicate {n}", types),
                )
                for t in p.terms
            )
            assume = note.get("assume", False)
            if not isinstance(assume, bool | str):
                raise self.note_error(f"{where} assume must be true, false or a predicate name")
            try:
                out.append(
                    Predicate(
                        n,
                        params,
                        _str(note.get("doc", ""), self.asrc, f"{where} doc"),
                        hidden=_bool(note.get("hidden", False), self.asrc, f"{where} hidden"),
                        assume=_norm(assume) if isinstance(assume, str) else assume,
                        prior=self.prior(note.get("prior"), where),
                    )
                )
            except PDDLError:
                raise
            except DomainError as e:
                raise self.note_error(f"{where}: {e}") from None
        return tuple(out)

    def prior(self, value: Any, where: str) -> float | GivenPrior | None:
        if value is None:
            return None
        if isinstance(value, Mapping):
            v = _check_keys(value, _PRIOR_KEYS, self.asrc, f"{where} prior")
            missing = [k for k in _PRIOR_KEYS if k not in v]
            if missing:
                raise self.note_error(
                    f"{where} prior needs given, if_true and if_false "
                    f"(missing {', '.join(missing)})"
                )
            return GivenPrior(
                _norm(_str(v["given"], self.asrc, f"{where} prior.given")),
                _prob(v["if_true"], self.asrc, f"{where} prior.if_true"),
                _prob(v["if_false"], self.asrc, f"{where} prior.if_false"),
            )
        return _prob(value, self.asrc, f"{where} prior")

    def conventions(self) -> Conventions:
        c = _check_keys(
            self.notes.get("conventions", {}), _CONVENTION_KEYS, self.asrc, "[conventions]"
        )
        return Conventions(
            **{
                k: _norm(_str(c[k], self.asrc, f"[conventions] {k}"))
                for k in _CONVENTION_KEYS
                if k in c
            }
        )

    # -- actions ---------------------------------------------------------------------------
    def skills(self, types: Sequence[str], preds: Sequence[str]) -> tuple[Skill, ...]:
        by_name = self.unique(self.p.actions, "action")
        notes = self.section("actions", tuple(sorted(by_name)), _ACTION_KEYS)
        order = [*notes, *sorted(set(by_name) - set(notes))]
        return tuple(
            self.skill(n, by_name[n], notes.get(n, {}), types, preds) for n in order
        )

    def skill(
        self,
        name: str,
        action: Any,
        note: Mapping[str, Any],
        types: Sequence[str],
        preds: Sequence[str],
    ) -> Skill:
        where = f"[actions.{name}]"
        params = tuple(
            (
                "?" + self.name(v.name, "parameter"),
                self.type_of(v.type_tags, f"action {name}", types),
            )
            for v in action.parameters
        )
        pre = self.literals(action.precondition, f"action {name}: precondition")
        plain, whens = self.effects(action.effect, name)
        hazards_raw = note.get("hazards", [])
        if not isinstance(hazards_raw, list):
            raise self.note_error(f"{where} hazards must be an array of tables ([[...hazards]])")
        conds: list[Lit] = []
        hazards: list[Hazard] = []
        used: set[int] = set()
        for i, h in enumerate(hazards_raw):
            hw = f"[[actions.{name}.hazards]] #{i + 1}"
            h = _check_keys(h, _HAZARD_KEYS, self.asrc, hw)
            for k in ("when", "message"):
                if k not in h:
                    raise self.note_error(f"{hw} needs {k} = \"...\"")
            cond = self.note_lit(h["when"], preds, f"{hw} when")
            match = [
                j
                for j, (guard, _) in enumerate(whens)
                if _is_hazard_guard(guard, cond, conds) and j not in used
            ]
            if "effects" in h:
                if match:
                    raise self.note_error(
                        f"{hw} lists effects, but the PDDL action already has a (when ...) for "
                        f"{cond}: keep one of the two"
                    )
                texts = _strs(h["effects"], self.asrc, f"{hw} effects")
                effects = tuple(self.note_lit(e, preds, f"{hw} effects") for e in texts)
            elif match:
                used.add(match[0])
                effects = (*plain, *whens[match[0]][1])
            else:
                raise self.note_error(
                    f"{hw}: action {name} in {self.src} has no (when {_pddl_lit(cond)} ...) — "
                    "add one there, or list the hazard's effects here (effects = [...])"
                )
            conds.append(cond)
            hazards.append(
                Hazard(
                    cond,
                    effects,
                    _str(h["message"], self.asrc, f"{hw} message"),
                    _bool(h.get("documented", True), self.asrc, f"{hw} documented"),
                )
            )
        ordinary = list(plain)
        otherwise = {(c.predicate, c.args, not c.positive) for c in conds}
        for j, (guard, effects) in enumerate(whens):
            if j in used:
                continue
            if conds and {(g.predicate, g.args, g.positive) for g in guard} == otherwise:
                used.add(j)
                ordinary.extend(effects)
                continue
            raise self.pddl_error(
                f"action {name}: conditional effect (when {' '.join(map(_pddl_lit, guard))} ...) "
                f"is not an annotated hazard: declare it in {self.asrc} under "
                f"[[actions.{name}.hazards]] with when = \"{guard[-1]}\", or remove it"
            )
        senses = tuple(
            self.note_lit(s, preds, f"{where} senses")
            for s in _strs(note.get("senses", []), self.asrc, f"{where} senses")
        )
        return Skill(
            name,
            params,
            _str(note.get("doc", ""), self.asrc, f"{where} doc"),
            pre=pre,
            effects=tuple(ordinary),
            senses=senses,
            hazards=tuple(hazards),
            probe_safe=_bool(note.get("probe_safe", False), self.asrc, f"{where} probe_safe"),
            probe_when_safe=_bool(note.get("probe_when_safe", False), self.asrc,
                                  f"{where} probe_when_safe"),
            failure=_str(note.get("failure", ""), self.asrc, f"{where} failure"),
        )

    def note_lit(self, text: Any, preds: Sequence[str], where: str) -> Lit:
        try:
            lt = lit(_str(text, self.asrc, where))
        except ValueError as e:
            raise self.note_error(f"{where}: {e}") from None
        lt = Lit(_norm(lt.predicate), tuple(_norm(a) for a in lt.args), lt.positive)
        if lt.predicate not in preds:
            raise self.note_error(
                f"{where}: {text!r} uses unknown predicate {lt.predicate!r}; predicates of "
                f"{self.src} are: {', '.join(preds)}"
            )
        return lt

    def literals(self, formula: Any, what: str) -> tuple[Lit, ...]:
        """A conjunction of literals (the only precondition and guard nesyro reads)."""
        from pddl.logic.base import And, Not, Or
        from pddl.logic.predicates import Predicate as PAtom

        if formula is None or (isinstance(formula, And | Or) and not formula.operands):
            return ()
        parts = formula.operands if isinstance(formula, And) else (formula,)
        out = []
        for f in parts:
            positive = not isinstance(f, Not)
            atom = f.argument if isinstance(f, Not) else f
            if not isinstance(atom, PAtom):
                raise self.pddl_error(
                    f"{what}: {f} is not a literal; nesyro reads conjunctions of literals only"
                )
            out.append(self.lit(atom, positive))
        return tuple(out)

    def lit(self, atom: Any, positive: bool) -> Lit:
        from pddl.logic.terms import Variable

        args = tuple(
            ("?" if isinstance(t, Variable) else "") + self.name(t.name, "argument")
            for t in atom.terms
        )
        return Lit(self.name(atom.name, "predicate"), args, positive)

    def effects(
        self, formula: Any, name: str
    ) -> tuple[tuple[Lit, ...], list[tuple[tuple[Lit, ...], tuple[Lit, ...]]]]:
        """(unconditional literals, [(guard, effects)]) of an action's effect."""
        from pddl.logic.base import And
        from pddl.logic.effects import When

        if formula is None:
            return (), []
        parts = formula.operands if isinstance(formula, And) else (formula,)
        plain: list[Lit] = []
        whens: list[tuple[tuple[Lit, ...], tuple[Lit, ...]]] = []
        for f in parts:
            if isinstance(f, When):
                guard = self.literals(f.condition, f"action {name}: condition of (when ...)")
                if not guard:
                    raise self.pddl_error(f"action {name}: a (when ...) with an empty condition")
                effects = self.literals(f.effect, f"action {name}: effect of (when ...)")
                whens.append((guard, effects))
            else:
                plain.extend(self.literals(f, f"action {name}: effect"))
        return tuple(plain), whens


def _is_hazard_guard(guard: Sequence[Lit], cond: Lit, earlier: Sequence[Lit]) -> bool:
    """``C`` or ``(and (not C1) … C)``: the guard of hazard ``cond`` after ``earlier``."""
    *before, last = guard
    negated = {(c.predicate, c.args, not c.positive) for c in earlier}
    return last == cond and all((b.predicate, b.args, b.positive) in negated for b in before)


def _check_keys(value: Any, keys: Sequence[str], src: str, where: str) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise PDDLError(f"{src}: {where} must be a table")
    for k in value:
        if k not in keys:
            raise PDDLError(f"{src}: {where}: unknown key {k!r}; keys are: {', '.join(keys)}")
    return dict(value)


def _str(value: Any, src: str, where: str) -> str:
    if not isinstance(value, str):
        raise PDDLError(f"{src}: {where} must be a string, got {value!r}")
    return value


def _strs(value: Any, src: str, where: str) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise PDDLError(f"{src}: {where} must be a list of literals such as [\"p(?x)\"]")
    return value


def _bool(value: Any, src: str, where: str) -> bool:
    if not isinstance(value, bool):
        raise PDDLError(f"{src}: {where} must be true or false, got {value!r}")
    return value


def _prob(value: Any, src: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0 <= value <= 1:
        raise PDDLError(f"{src}: {where} must be a probability in [0, 1], got {value!r}")
    return float(value)


# -- writing ---------------------------------------------------------------------------------


def _pddl_lit(lt: Lit) -> str:
    atom = "(" + " ".join((lt.predicate, *lt.args)) + ")"
    return atom if lt.positive else f"(not {atom})"


def _conj(lits: Sequence[Lit]) -> str:
    if len(lits) == 1:
        return _pddl_lit(lits[0])
    return "(and" + "".join(" " + _pddl_lit(lt) for lt in lits) + ")"


def _negate(lt: Lit) -> Lit:
    return Lit(lt.predicate, lt.args, not lt.positive)


def _action_effect(s: Skill) -> str:
    if not s.hazards:
        return _conj(s.effects) if s.effects else "(and)"
    parts = []
    conds = [h.when for h in s.hazards]
    if s.effects:
        parts.append(f"(when {_conj([_negate(c) for c in conds])} {_conj(s.effects)})")
    for i, h in enumerate(s.hazards):
        guard = [*(_negate(c) for c in conds[:i]), h.when]
        body = _conj(h.effects) if h.effects else "(and)"
        parts.append(f"(when {_conj(guard)} {body})")
    return "(and\n      " + "\n      ".join(parts) + ")"


def _comment(text: str, indent: str) -> str:
    return "".join(f"{indent}; {line}\n" for line in text.splitlines() if line.strip())


def to_pddl(domain: Domain) -> str:
    """The domain as plain PDDL (STRIPS, typing, negative preconditions, hazards as
    conditional effects), docs as comments. Sensing, probe safety, hidden predicates and
    priors are not PDDL: :func:`to_annotations` writes them."""
    negative = any(
        not lt.positive for s in domain.skills for lt in (*s.pre, *(h.when for h in s.hazards))
    )
    hazards = any(s.hazards for s in domain.skills)
    reqs = [":strips", ":typing"]
    if negative or hazards:
        reqs.append(":negative-preconditions")
    if hazards:
        reqs.append(":conditional-effects")
    out = [_comment(domain.doc, ""), f"(define (domain {domain.name})\n"]
    out.append(f"  (:requirements {' '.join(reqs)})\n")
    if domain.types:
        out.append("  (:types\n")
        out += [f"    {t.name} - {t.parent}\n" for t in domain.types]
        out.append("  )\n")
    if domain.constants:
        out.append("  (:constants " + " ".join(f"{c.name} - {c.type}" for c in domain.constants))
        out.append(")\n")
    out.append("  (:predicates\n")
    for p in domain.predicates:
        params = "".join(f" {v} - {t}" for v, t in p.params)
        doc = f"  ; {p.doc}" if p.doc else ""
        out.append(f"    ({p.name}{params}){doc}\n")
    out.append("  )\n")
    for s in domain.skills:
        out.append(_comment(s.doc, "  "))
        params = " ".join(f"{v} - {t}" for v, t in s.params)
        pre = ("(and" + "".join(" " + _pddl_lit(lt) for lt in s.pre) + ")") if s.pre else "(and)"
        out.append(
            f"  (:action {s.name}\n    :parameters ({params})\n    :precondition {pre}\n"
            f"    :effect {_action_effect(s)})\n"
        )
    out.append(")\n")
    return "".join(out)


def _toml_str(text: str) -> str:
    return json.dumps(text, ensure_ascii=False)  # a JSON string is a TOML basic string


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(float(value))
    if isinstance(value, str):
        return _toml_str(value)
    if isinstance(value, GivenPrior):
        return (
            f"{{ given = {_toml_str(value.given)}, if_true = {float(value.if_true)!r}, "
            f"if_false = {float(value.if_false)!r} }}"
        )
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {value!r}")


def to_annotations(domain: Domain) -> str:
    """The TOML annotation file that, with :func:`to_pddl`'s text, :func:`from_pddl` reads
    back into ``domain``. Every type, predicate and action gets a section (their order is the
    domain's); defaults are left out."""
    lines = [
        f"# nesyro annotations of the PDDL domain {domain.name!r}: what PDDL cannot say.",
        "# Read with nesyro.domains.from_pddl(domain.pddl, this file); schema in docs/pddl.md.",
        "",
    ]

    def table(header: str, items: Iterable[tuple[str, Any]]) -> None:
        lines.append(header)
        lines.extend(f"{k} = {_toml_value(v)}" for k, v in items)
        lines.append("")

    if domain.doc:
        table("[domain]", [("doc", domain.doc)])
    conv = [
        (k, getattr(domain.conventions, k))
        for k in _CONVENTION_KEYS
        if getattr(domain.conventions, k) is not None
    ]
    if conv:
        table("[conventions]", conv)
    for t in domain.types:
        table(f"[types.{t.name}]", [("doc", t.doc)] if t.doc else [])
    for p in domain.predicates:
        items: list[tuple[str, Any]] = []
        if p.doc:
            items.append(("doc", p.doc))
        if p.hidden:
            items.append(("hidden", True))
        if p.assume is not False:
            items.append(("assume", p.assume))
        if p.prior is not None:
            items.append(("prior", p.prior))
        table(f"[predicates.{p.name}]", items)
    for s in domain.skills:
        items = [("doc", s.doc)] if s.doc else []
        if s.failure:
            items.append(("failure", s.failure))
        if s.senses:
            items.append(("senses", [str(lt) for lt in s.senses]))
        if s.probe_safe:
            items.append(("probe_safe", True))
        if s.probe_when_safe:
            items.append(("probe_when_safe", True))
        table(f"[actions.{s.name}]", items)
        for h in s.hazards:
            hz: list[tuple[str, Any]] = [("when", str(h.when)), ("message", h.message)]
            if not h.documented:
                hz.append(("documented", False))
            table(f"[[actions.{s.name}.hazards]]", hz)
    return "\n".join(lines).rstrip() + "\n"

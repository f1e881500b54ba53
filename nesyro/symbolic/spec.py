"""The task specification T_spec that the verification LLM writes before its policy code.

T_spec crosses an I/O edge: it arrives as JSON inside free LLM text. So it is a strict, frozen
pydantic model (unknown fields are refused, nothing is coerced into a string), and every way it
can be wrong — unreadable JSON, a field of the wrong type, a name the domain does not know —
comes back as one line that names the field at fault, because that line goes straight back
into the LLM's next prompt. What each field *means* is decided by :mod:`nesyro.symbolic.verify`;
``docs/spec.md`` describes both.

List fields are typed as tuples so that a spec is immutable and hashable (it can key caches);
their JSON schema is still an array, and lists are accepted on input.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Annotated, Any

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    StringConstraints,
    ValidationError,
)

from nesyro.symbolic.atoms import GLit, Obj, lit
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain, DomainError

__all__ = [
    "ArgConstraint",
    "Binding",
    "CallPattern",
    "Order",
    "SpecError",
    "TaskSpec",
    "atom_problem",
    "parse_goal",
    "parse_pattern",
    "pattern_problem",
]

_WORD = r"[A-Za-z][A-Za-z0-9_]*"
_PATTERN = re.compile(rf"^\s*({_WORD})\s*(?:\((.*)\))?\s*$")
_PATTERN_ARG = re.compile(rf"^(\?|\?{_WORD}|{_WORD})$")
_FENCE = re.compile(r"```[A-Za-z0-9_-]*[ \t]*\n(.*?)```", re.DOTALL)
_MAX_ERRORS = 3
_INSTANCE_OF = re.compile(r"valid dictionary or instance of \w+")

#: Bounds on a spec (issue 19): a spec arrives in LLM text, so its size is the LLM's to pick.
#: Real specs are well under 2,000 characters with a handful of entries per field; these let
#: every honest spec through and keep parsing and verification linear and fast. Over a bound
#: is a one-line :class:`SpecError` like any other fault.
MAX_SPEC_CHARS = 100_000  # characters of the text parse_json reads
MAX_ENTRIES = 200  # entries in each list field (goal, bindings, arg_constraints, ...)
MAX_NAME = 200  # characters in a name, goal literal or call pattern
MAX_ROLE = 2_000  # characters in a binding's free-text role
MAX_DEPTH = 8  # JSON nesting (a spec needs 3: object, list, object)
MAX_CALLS = 100_000  # the largest max_calls (an integer SQLite and every reader can hold)


class SpecError(ValueError):
    """A spec that cannot be read; the one-line message names the field an LLM must fix."""


# -- call patterns -------------------------------------------------------------------------
@dataclass(frozen=True)
class CallPattern:
    """A skill-call pattern: ``put_in(?, drawer_top)``; ``?`` matches any argument, ``?name``
    any argument but the same one wherever the name recurs within one order constraint, and a
    bare skill name (``open_drawer``) matches every call of that skill."""

    skill: str
    args: tuple[str, ...] | None = None

    def match(self, call: SkillCall, env: Mapping[str, str] | None = None) -> dict[str, str] | None:
        """The variable binding under which ``call`` matches (extending ``env``), else None."""
        if call.skill != self.skill:
            return None
        out = dict(env or {})
        if self.args is None:
            return out
        if len(call.args) != len(self.args):
            return None
        for pat, arg in zip(self.args, call.args, strict=True):
            if pat == "?":
                continue
            if pat.startswith("?"):
                if out.setdefault(pat, arg) != arg:
                    return None
            elif pat != arg:
                return None
        return out

    def matches(self, call: SkillCall) -> bool:
        return self.match(call) is not None

    def __str__(self) -> str:
        return self.skill if self.args is None else f"{self.skill}({', '.join(self.args)})"


def parse_pattern(text: str) -> CallPattern:
    """Read ``skill``, ``skill()`` or ``skill(a, ?, ?d)``; raises ValueError with a hint."""
    m = _PATTERN.match(text)
    if not m:
        raise ValueError(
            f"cannot read call pattern {text!r}: write skill(arg, ...) with '?' for any argument"
        )
    if m.group(2) is None:
        return CallPattern(m.group(1))
    inner = m.group(2).strip()
    args = tuple(a.strip() for a in inner.split(",")) if inner else ()
    for a in args:
        if not _PATTERN_ARG.match(a):
            raise ValueError(
                f"call pattern {text!r}: argument {a!r} must be an object name, '?' or '?name'"
            )
    return CallPattern(m.group(1), args)


def parse_goal(text: str) -> GLit:
    """Read a ground goal literal ``in_bin(trash_2, bin)`` or ``not drawer_open(drawer_top)``."""
    try:
        literal = lit(text)
    except ValueError:
        raise ValueError(
            f"cannot read {text!r}: write pred(arg1, arg2) or not pred(arg1, arg2)"
        ) from None
    if literal.variables():
        raise ValueError(
            f"{text!r} must be ground: name the objects instead of {literal.variables()[0]}"
        )
    return GLit(literal.ground({}).atom, literal.positive)


# -- the model -----------------------------------------------------------------------------
def _check_goal(v: str) -> str:
    parse_goal(v)
    return v


def _check_pattern(v: str) -> str:
    parse_pattern(v)
    return v


Name = Annotated[str, StringConstraints(max_length=MAX_NAME)]
GoalText = Annotated[str, StringConstraints(max_length=MAX_NAME), AfterValidator(_check_goal)]
PatternText = Annotated[str, StringConstraints(max_length=MAX_NAME), AfterValidator(_check_pattern)]


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class Binding(_Frozen):
    """An object the task is about and what it must really be (``trash_2`` is a ``trash``);
    a ``category`` is the domain's identity atom, e.g. ``is_a(object, category)``."""

    object: Name = Field(description="an object name of the scene")
    type: Name | None = Field(None, description="a domain type the object must have")
    category: Name | None = Field(
        None, description="what the object must really be: one of the domain's categories"
    )
    role: str = Field("", max_length=MAX_ROLE, description="free text: the object's part")


class ArgConstraint(_Frozen):
    """Every call of ``skill`` must pass, as argument ``arg`` (0-based), an object of that
    category and/or type: e.g. whatever ``throw_away`` drops must be trash."""

    skill: Name = Field(description="a skill name")
    arg: int = Field(ge=0, le=MAX_ENTRIES, description="0-based argument position")
    category: Name | None = Field(None, description="required category of the argument")
    type: Name | None = Field(None, description="required domain type of the argument")


class Order(_Frozen):
    """Every call matching ``after`` must be preceded by a call matching ``before``."""

    before: PatternText = Field(description="call pattern, e.g. skill(object) or skill(?, x)")
    after: PatternText = Field(description="call pattern, e.g. skill(object) or skill(?, x)")

    def patterns(self) -> tuple[CallPattern, CallPattern]:
        return parse_pattern(self.before), parse_pattern(self.after)


class TaskSpec(_Frozen):
    """T_spec: what the policy code must achieve and respect (see ``docs/spec.md``)."""

    goal: tuple[GoalText, ...] = Field(
        (), max_length=MAX_ENTRIES, description="ground literals that must hold after the last call"
    )
    bindings: tuple[Binding, ...] = Field(
        (), max_length=MAX_ENTRIES, description="objects the task is about"
    )
    arg_constraints: tuple[ArgConstraint, ...] = Field(
        (), max_length=MAX_ENTRIES, description="what kind of object each skill argument must be"
    )
    order: tuple[Order, ...] = Field(
        (), max_length=MAX_ENTRIES, description="calls that must come before others"
    )
    forbidden: tuple[PatternText, ...] = Field(
        (), max_length=MAX_ENTRIES, description="call patterns that must not occur"
    )
    max_calls: int | None = Field(None, ge=0, le=MAX_CALLS, description="most skill calls allowed")

    # -- parsed views ----------------------------------------------------------------------
    def goal_literals(self) -> tuple[GLit, ...]:
        return tuple(parse_goal(g) for g in self.goal)

    def forbidden_patterns(self) -> tuple[CallPattern, ...]:
        return tuple(parse_pattern(p) for p in self.forbidden)

    # -- I/O -------------------------------------------------------------------------------
    @classmethod
    def parse_json(cls, text: str) -> TaskSpec:
        """Read the spec from LLM output: bare JSON, JSON in a markdown fence, or JSON in prose.

        Over :data:`MAX_SPEC_CHARS` characters, or nested deeper than :data:`MAX_DEPTH`, is a
        SpecError before anything else is read."""
        if len(text) > MAX_SPEC_CHARS:
            raise SpecError(
                f"spec is too long: {len(text)} characters, at most {MAX_SPEC_CHARS}; reply "
                "with one compact JSON object"
            )
        return cls.from_dict(_extract_object(text))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TaskSpec:
        """Validate an already-decoded mapping, with the same one-line errors as parse_json."""
        _check_depth(data)
        try:
            return cls.model_validate(dict(data))
        except ValidationError as e:
            raise SpecError(_describe(e)) from None

    def to_json(self, indent: int | None = 2) -> str:
        return self.model_dump_json(indent=indent)

    @classmethod
    def json_schema(cls) -> dict[str, Any]:
        """Pydantic's JSON schema, for the LLM prompt or constrained decoding."""
        return cls.model_json_schema()

    # -- names -----------------------------------------------------------------------------
    def check_names(self, domain: Domain, objects: Iterable[Obj]) -> list[str]:
        """Every name the domain or scene does not know, one line each (feedback for the LLM)."""
        return [f"spec {where}: {msg}" for where, msg in self.name_problems(domain, objects)]

    def name_problems(self, domain: Domain, objects: Iterable[Obj]) -> list[tuple[str, str]]:
        """``(field path, problem)`` pairs; verification skips the items listed here."""
        objs = {o.name: o for o in (*domain.constants, *objects)}
        cats = set(domain.categories(objs.values()))
        scene = ", ".join(sorted(n for n, o in objs.items() if domain.is_scene_object(o)))
        out: list[tuple[str, str]] = []

        def category_problem(c: str) -> str | None:
            if domain.conventions.identity is None:
                return f"domain {domain.name!r} has no categories: drop category {c!r}"
            if c in cats:
                return None
            known = ", ".join(sorted(cats)) or "none"
            return f"unknown category {c!r}; categories are: {known}"

        def type_problem(t: str) -> str | None:
            if t in domain.type_names:
                return None
            return f"unknown type {t!r}; types are: {', '.join(domain.type_names)}"

        for i, g in enumerate(self.goal_literals()):
            problem = atom_problem(domain, objs, g.atom.predicate, g.atom.args)
            if problem:
                out.append((f"goal[{i}]", problem))
        for i, b in enumerate(self.bindings):
            where = f"bindings[{i}]"
            if b.object not in objs:
                out.append((where, f"unknown object {b.object!r}; objects are: {scene}"))
                continue
            if b.type is not None and (p := type_problem(b.type)):
                out.append((where, p))
            if b.category is not None:
                p = category_problem(b.category) or atom_problem(
                    domain, objs, *_identity(domain, b.object, b.category)
                )
                if p:
                    out.append((where, p))
        for i, ac in enumerate(self.arg_constraints):
            where = f"arg_constraints[{i}]"
            try:
                skill = domain.skill(ac.skill)
            except DomainError as e:
                out.append((where, str(e)))
                continue
            if ac.arg >= skill.arity:
                out.append(
                    (where, f"{skill.signature()} has no argument {ac.arg} (0-based positions)")
                )
            if ac.type is not None and (p := type_problem(ac.type)):
                out.append((where, p))
            if ac.category is not None and (p := category_problem(ac.category)):
                out.append((where, p))
        for i, o in enumerate(self.order):
            for side, pat in zip(("before", "after"), o.patterns(), strict=True):
                if p := pattern_problem(domain, objs, pat):
                    out.append((f"order[{i}].{side}", p))
        for i, pat in enumerate(self.forbidden_patterns()):
            if p := pattern_problem(domain, objs, pat):
                out.append((f"forbidden[{i}]", p))
        return out


def _identity(domain: Domain, thing: str, category: str) -> tuple[str, tuple[str, ...]]:
    atom = domain.identity_atom(thing, category)
    return atom.predicate, atom.args


def atom_problem(
    domain: Domain, objs: Mapping[str, Obj], predicate: str, args: tuple[str, ...]
) -> str | None:
    """Why ``predicate(args)`` is not a well-typed ground atom of the domain, or None."""
    try:
        pred = domain.predicate(predicate)
    except DomainError as e:
        return str(e)
    text = f"{predicate}({', '.join(args)})"
    if len(args) != pred.arity:
        return f"{text}: {predicate} takes {pred.arity} arguments, {len(args)} given"
    for a, (_, ptype) in zip(args, pred.params, strict=True):
        obj = objs.get(a)
        if obj is None:
            return f"{text}: unknown object {a!r}"
        if not domain.is_a_type(obj.type, ptype):
            return f"{text}: {a} is a {obj.type}, {predicate} expects a {ptype}"
    return None


def pattern_problem(domain: Domain, objs: Mapping[str, Obj], pat: CallPattern) -> str | None:
    """Why a call pattern can never match a valid call, or None."""
    try:
        skill = domain.skill(pat.skill)
    except DomainError as e:
        return str(e)
    if pat.args is None:
        return None
    if len(pat.args) != skill.arity:
        return f"pattern {pat}: {skill.signature()} takes {skill.arity} arguments"
    for a in pat.args:
        if not a.startswith("?") and a not in objs:
            return f"pattern {pat}: unknown object {a!r}"
    return None


# -- JSON extraction and error text --------------------------------------------------------
def _extract_object(text: str) -> dict[str, Any]:
    """The first JSON object in the text, preferring fenced blocks; SpecError if none reads."""
    decoder = json.JSONDecoder()
    first_error: json.JSONDecodeError | None = None
    sources = [m.group(1) for m in _FENCE.finditer(text)] + [text]
    for src in sources:
        start = src.find("{")
        if start < 0:
            continue
        # Only the first brace of a source is tried: retrying inner braces of a broken object
        # would "find" a nested binding and report a misleading field error.
        try:
            value, _ = decoder.raw_decode(src, start)
        except json.JSONDecodeError as e:
            first_error = first_error or e
            continue
        except RecursionError:  # json's C scanner recurses per nesting level
            raise SpecError(_TOO_DEEP) from None
        except ValueError as e:  # an integer of more than 4,300 digits, say
            raise SpecError(f"spec JSON cannot be read: {str(e)[:120]}") from None
        if isinstance(value, dict):
            return value
    if first_error is not None:
        e = first_error
        raise SpecError(
            f"spec JSON is malformed: {e.msg} at line {e.lineno} column {e.colno}; "
            "reply with one valid JSON object (double-quoted keys and strings, no comments)"
        )
    raise SpecError(
        "no JSON object found: reply with one JSON object with the fields "
        + ", ".join(TaskSpec.model_fields)
    )


_TOO_DEEP = (
    f"spec JSON is nested too deeply (at most {MAX_DEPTH} levels): reply with one flat JSON "
    "object whose lists hold strings or objects of strings"
)


def _check_depth(value: object) -> None:
    """SpecError if the decoded value nests deeper than MAX_DEPTH (iterative: no recursion)."""
    stack: list[tuple[object, int]] = [(value, 1)]
    while stack:
        v, depth = stack.pop()
        if isinstance(v, Mapping):
            children: Iterable[object] = v.values()
        elif isinstance(v, list | tuple):
            children = v
        else:
            continue
        if depth > MAX_DEPTH:
            raise SpecError(_TOO_DEEP)
        stack.extend((c, depth + 1) for c in children)


def _loc(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out or "spec"


def _describe(error: ValidationError) -> str:
    """Pydantic's errors as one line: ``field path: problem (got value)``."""
    parts = []
    errors = error.errors(include_url=False)
    for err in errors[:_MAX_ERRORS]:
        where = _loc(tuple(err["loc"]))
        msg = str(err["msg"]).removeprefix("Value error, ").replace("valid tuple", "list")
        msg = msg.replace("Tuple should", "List should").replace(" after validation", "")
        msg = _INSTANCE_OF.sub("JSON object", msg)
        if err["type"] == "extra_forbidden":
            parent = err["loc"][:-1]
            fields = _fields_at(parent)
            msg = f"unknown field; allowed fields are {', '.join(fields)}"
        elif err["type"] == "missing":
            msg = "required field is missing"
        elif err["type"] != "value_error":
            got = json.dumps(err.get("input"), default=str)
            if len(got) > 40:
                got = got[:37] + "..."
            msg = f"{msg} (got {got})"
        parts.append(f"{where}: {msg}")
    more = len(errors) - _MAX_ERRORS
    tail = f"; and {more} more" if more > 0 else ""
    return ("invalid spec: " + "; ".join(parts) + tail).replace("\n", " ")


def _fields_at(loc: tuple[int | str, ...]) -> tuple[str, ...]:
    """Field names of the (sub)model at a location, for 'unknown field' hints."""
    submodels: dict[str, type[BaseModel]] = {
        "bindings": Binding,
        "arg_constraints": ArgConstraint,
        "order": Order,
    }
    names = [p for p in loc if isinstance(p, str)]
    model: type[BaseModel] = submodels.get(names[0], TaskSpec) if names else TaskSpec
    return tuple(model.model_fields)

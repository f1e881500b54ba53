"""Ψ_veri: check policy code's skill calls against the task specification T_spec with Z3.

Verification asks whether the code is *logically* right for the spec: every call is possible
given what earlier calls did, no call is known to be irreversible, the spec's objects really are
what the spec says, and the goal holds at the end. Whether the world agrees where the robot has
not looked is validation's job (later, with the planner), so verification is optimistic about
every unknown fact. Each violation comes back as one line naming the call (0-based index, as in
the paper's repair index n) and the violated constraint, because that line is the feedback
F_veri the code-writing LLM repairs from.

Encoding
--------
*Atoms.* The relevant ground atoms are those in any grounded precondition, hazard condition or
effect of the calls, in the spec's goal, and the identity atoms (the domain's
:attr:`~nesyro.symbolic.domain.Conventions.identity`, e.g. ``is_a(x, c)``) named by bindings
and arg constraints. There is one Z3 Bool per (atom, time step 0..N) for atoms some call
changes, and a single Bool for atoms no call changes (their value is the same at every step).

*t = 0* is fixed by the belief: known-true atoms are asserted True, known-false False, and
UNKNOWN atoms are left free — the solver may pick any value, i.e. verification is optimistic.
The exception is identity: a predicate whose ``assume`` names an appearance predicate (here
``is_a`` ← ``looks_like``) is, when unknown, constrained to equal that appearance, because the
code writer can only read identity off what it sees; code that throws away "trash_1" is judged
on trash_1 looking like trash, not on a free guess that it might be.

*Transitions.* Call i maps step i to i+1 by its nominal effects (a later positive effect of the
same atom wins, as in :meth:`Domain.apply`) and frame axioms ``a@i+1 == a@i`` for every other
atom. A call is assumed to succeed even where a constraint on it fails, so that the calls after
a fault are judged as the writer meant them. Calls that do not ground (unknown skill or object,
wrong arity or type: :class:`DomainError`) are reported without Z3 and act as no-ops.

*Tracked constraints* (``solver.assert_and_track``, one named Bool tracker each): every
precondition literal ``pre[i]`` at step i, every safety literal ``safe[i]`` (a negated hazard
condition) at step i, every goal literal at step N, every binding's identity at step 0 and
every instance of an arg constraint's category at the step of its call. The t = 0 facts and
the transitions are asserted untracked.

*Static constraints* — order, forbidden patterns, ``max_calls`` and the type parts of bindings
and arg constraints — depend on the call sequence alone, so they are decided directly and
reported as the same :class:`Violation` records.

*Diagnosis.* One ``check()`` of everything decides the common case. When it is unsat, the
tracked constraints are taken in program order (bindings, then per call its preconditions,
safety and arg constraints, then the goal); the unsat core bounds where the first conflict can
end, and a binary search over prefixes finds the earliest constraint that cannot hold together
with everything before it. That constraint is blamed (its message cites the rest of its core
when the conflict runs through unknown facts), dropped, and the search resumes after it. The
result is every violation, each judged with the earlier calls as written, the first of them
naming the earliest faulty call. Every ``check()`` is counted in ``z3_checks``.

*Bounds* (:class:`VerifyLimits`, issue 19). The spec and the calls come from an LLM, so
nothing about their size can be assumed. Repeated spec entries (one goal atom ten thousand
times) are judged once, under the index of their first occurrence; the calls, the tracked
constraints and the encoding are bounded before Z3 sees them; every ``check()`` runs under a
Z3 time and resource (``rlimit``) limit and the whole diagnosis under a deadline; at most
``max_blamed`` violations are diagnosed. A limit hit, or Z3 answering ``unknown``, is a failed
:class:`Verification` with ``outcome`` ``"timeout"`` (``"too_large"`` where the input is over a
bound before any check) and one line of feedback the repair loop can send back — never an
exception. What was diagnosed before the limit is kept.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TypeVar

import z3

from nesyro.symbolic.atoms import Atom, GLit, Obj
from nesyro.symbolic.belief import Belief, Truth
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain, DomainError, GroundSkill
from nesyro.symbolic.spec import TaskSpec, atom_problem

__all__ = ["OUTCOMES", "Verification", "VerifyLimits", "Violation", "first_fault", "verify"]

#: What a verification can end in: the code satisfies the spec; it violates it; Z3 gave no
#: answer within its limits (``unknown``, a time or resource limit, the deadline); the input
#: is over a size bound; Z3 itself failed.
OUTCOMES = ("verified", "violated", "timeout", "too_large", "error")


@dataclass(frozen=True)
class VerifyLimits:
    """Bounds on one :func:`verify` call. A typical check takes ~2 ms and ~300 Z3 resource
    units over a few hundred constraints; every bound is orders of magnitude above that, and
    each keeps a hostile spec or program from hanging the episode."""

    check_ms: int = 2_000  # Z3 "timeout" per check(), wall clock
    check_rlimit: int = 2_000_000  # Z3 "rlimit" per check(): deterministic steps
    deadline_s: float = 10.0  # all of one verify()'s checks together
    max_calls: int = 1_000  # skill calls verified
    max_items: int = 5_000  # tracked constraints, after repeats are merged
    max_encoding: int = 100_000  # Bool variables (changed atoms × steps)
    max_blamed: int = 25  # violations the diagnosis names before it stops
    max_violations: int = 100  # violations kept in the result (first faults first)
    max_feedback: int = 12  # violations written into feedback()


DEFAULT_LIMITS = VerifyLimits()
#: Violation constraints that say why checking stopped rather than name a fault.
_NOTES = frozenset({"diagnosis", "timeout", "too_large", "error"})


@dataclass(frozen=True)
class Violation:
    """One broken constraint. ``call_index`` is 0-based (None: not about one call)."""

    call_index: int | None
    line: int | None
    constraint: str
    message: str

    def __str__(self) -> str:
        return self.message


@dataclass(frozen=True)
class Verification:
    """The outcome of :func:`verify`; ``feedback()`` is F_veri for the code writer.

    ``outcome`` is one of :data:`OUTCOMES` (derived from ``ok`` when not given); ``more``
    counts violations found but left out of ``violations`` by ``max_violations``."""

    ok: bool
    violations: tuple[Violation, ...]
    seconds: float
    z3_checks: int
    n_calls: int = 0
    outcome: str = ""
    more: int = 0
    max_feedback: int = DEFAULT_LIMITS.max_feedback

    def __post_init__(self) -> None:
        if not self.outcome:
            object.__setattr__(self, "outcome", "verified" if self.ok else "violated")
        if self.outcome not in OUTCOMES:
            raise ValueError(f"unknown outcome {self.outcome!r}; outcomes are {OUTCOMES}")

    @property
    def timed_out(self) -> bool:
        """Z3 gave no answer within its limits: the code is neither verified nor refuted."""
        return self.outcome == "timeout"

    def feedback(self) -> str:
        if self.ok:
            return "verified: the code satisfies the specification"
        faults = [v for v in self.violations if v.constraint not in _NOTES]
        notes = [v for v in self.violations if v.constraint in _NOTES]
        shown = faults[: self.max_feedback]
        lines = [f"- {v.message}" for v in shown]
        hidden = len(faults) - len(shown) + self.more
        if hidden > 0:
            lines.append(f"- ... and {hidden} more violations: fix the first ones first")
        lines += [f"- {v.message}" for v in notes]
        return "\n".join(lines)


def first_fault(verification: Verification) -> int | None:
    """The repair index n: calls before it may stay, the code must change from it on.

    None when the code verified; the smallest call index among the violations otherwise; and
    ``n_calls`` when no violation names a call (e.g. the goal is not reached: keep every call
    and extend the code). A verification a bound stopped before it found anything vouches for
    no call: 0. (One stopped midway found faults in program order, so what it did not reach
    lies after them.)
    """
    if verification.ok:
        return None
    if all(v.constraint in _NOTES for v in verification.violations):
        return 0
    indices = [v.call_index for v in verification.violations if v.call_index is not None]
    return min(indices) if indices else verification.n_calls


# -- the tracked constraints -----------------------------------------------------------------
@dataclass(frozen=True)
class _Item:
    """A tracked constraint: ``literal`` must hold at step ``time``."""

    name: str
    kind: str  # "binding" | "pre" | "safe" | "arg" | "goal"
    literal: GLit
    time: int
    call_index: int | None
    constraint: str
    detail: str = ""  # the hazard message, for safety items
    spec_index: int = -1


class _Stopped(Exception):
    """A bound stopped the checking: ``outcome`` (timeout | too_large | error), ``reason``."""

    def __init__(self, outcome: str, reason: str) -> None:
        super().__init__(reason)
        self.outcome, self.reason = outcome, reason


_LOCAL = threading.local()


def _context() -> z3.Context:
    """One Z3 context per thread: contexts are not thread-safe and cost ~3 ms to create."""
    ctx = getattr(_LOCAL, "ctx", None)
    if ctx is None:
        ctx = _LOCAL.ctx = z3.Context()
    return ctx


def _article(word: str) -> str:
    return f"an {word}" if word[:1] in "aeiou" else f"a {word}"


class _Checker:
    """The Z3 encoding of one (belief, calls) pair plus the helpers that explain conflicts."""

    def __init__(
        self,
        domain: Domain,
        objects: Sequence[Obj],
        belief: Belief,
        calls: Sequence[SkillCall],
        grounds: Sequence[GroundSkill | None],
        extra_atoms: Iterable[Atom],
        limits: VerifyLimits = DEFAULT_LIMITS,
        deadline: float | None = None,
    ) -> None:
        self.domain, self.objects, self.belief, self.calls = domain, objects, belief, calls
        self.n = len(calls)
        self.checks = 0
        self.limits = limits
        self.deadline = time.perf_counter() + limits.deadline_s if deadline is None else deadline
        #: what diagnose() has blamed so far: kept when a bound stops it midway
        self.blamed: list[tuple[_Item, tuple[_Item, ...]]] = []
        self.writes: list[dict[Atom, bool]] = []
        atoms: set[Atom] = set(extra_atoms)
        for g in grounds:
            w: dict[Atom, bool] = {}
            if g is not None:
                for e in g.effects:  # deletes first, adds win (Domain.apply's order)
                    if not e.positive:
                        w[e.atom] = False
                for e in g.effects:
                    if e.positive:
                        w[e.atom] = True
                atoms.update(lt.atom for lt in (*g.pre, *g.safety))
                atoms.update(w)
            self.writes.append(w)
        self.links: dict[Atom, Atom] = {}
        for a in list(atoms):
            assume = domain.predicate(a.predicate).assume
            if isinstance(assume, str) and belief.value(a) is Truth.UNKNOWN:
                self.links[a] = Atom(assume, a.args)
        atoms.update(self.links.values())
        touched = set().union(*self.writes) if self.writes else set()
        size = len(touched) * (self.n + 1) + len(atoms)
        if size > limits.max_encoding:
            raise _Stopped(
                "too_large",
                f"the encoding needs {size} Z3 variables ({len(touched)} changed atoms over "
                f"{self.n + 1} steps), more than the {limits.max_encoding} allowed",
            )
        changed = sorted(touched)

        self.ctx = _context()
        boolean = z3.BoolSort(self.ctx)
        self.vars: dict[tuple[Atom, int], z3.BoolRef] = {}
        for a in sorted(atoms):
            if a in touched:
                for t in range(self.n + 1):
                    self.vars[a, t] = z3.Const(f"{a}@{t}", boolean)
            else:
                v = z3.Const(str(a), boolean)
                for t in range(self.n + 1):
                    self.vars[a, t] = v
        structure: list[z3.BoolRef] = []
        for a in sorted(atoms):
            value = belief.value(a)
            v0 = self.vars[a, 0]
            if value is Truth.TRUE:
                structure.append(v0)
            elif value is Truth.FALSE:
                structure.append(z3.Not(v0))
            elif a in self.links:
                structure.append(v0 == self.vars[self.links[a], 0])
        for i, w in enumerate(self.writes):
            for a in changed:
                nxt = self.vars[a, i + 1]
                if a in w:
                    structure.append(nxt if w[a] else z3.Not(nxt))
                else:
                    structure.append(nxt == self.vars[a, i])
        self.solver = z3.SimpleSolver(ctx=self.ctx)
        self.solver.add(*structure)
        self._tracked: dict[str, tuple[z3.BoolRef, z3.BoolRef]] = {}
        self._boolean = boolean

    # -- checking -------------------------------------------------------------------------
    def tracked(self, item: _Item) -> tuple[z3.BoolRef, z3.BoolRef]:
        """The item's formula and its named tracker (built once per item)."""
        pair = self._tracked.get(item.name)
        if pair is None:
            v = self.vars[item.literal.atom, item.time]
            formula = v if item.literal.positive else z3.Not(v)
            pair = self._tracked[item.name] = formula, z3.Const(item.name, self._boolean)
        return pair

    def check(self, items: Sequence[_Item]) -> tuple[bool, frozenset[str]]:
        """Satisfiable with these items tracked? Returns the unsat core's item names if not.

        Runs under the per-check time and resource limits, cut to what is left of the
        deadline; ``unknown`` (or no time left) raises :class:`_Stopped`."""
        left_ms = int((self.deadline - time.perf_counter()) * 1000)
        if left_ms <= 0:
            raise _Stopped("timeout", f"the {self.limits.deadline_s:g} s deadline passed")
        self.solver.set("timeout", max(1, min(self.limits.check_ms, left_ms)))
        self.solver.set("rlimit", self.limits.check_rlimit)
        self.solver.push()
        try:
            for it in items:
                self.solver.assert_and_track(*self.tracked(it))
            self.checks += 1
            try:
                result = self.solver.check()
            except z3.Z3Exception as e:
                raise _Stopped("error", f"Z3 failed: {e}") from None
            if result == z3.unknown:
                raise _Stopped(
                    "timeout",
                    f"Z3 answered unknown ({self.solver.reason_unknown()}) within its limits "
                    f"of {self.limits.check_ms} ms and {self.limits.check_rlimit} steps a check",
                )
            if result == z3.sat:
                return True, frozenset()
            return False, frozenset(str(c) for c in self.solver.unsat_core())
        finally:
            self.solver.pop()

    def diagnose(self, items: Sequence[_Item]) -> list[tuple[_Item, tuple[_Item, ...]]]:
        """Every item that cannot hold given the (kept) items before it, with its core partners
        — at most ``max_blamed`` of them (``self.blamed`` holds them as they are found)."""
        ok, core = self.check(items)
        if ok:
            return []
        blamed = self.blamed
        kept: list[_Item] = []
        rest = list(items)
        while True:
            positions = [k for k, it in enumerate(rest) if it.name in core]
            hi = max(positions) if positions else len(rest) - 1
            lo = 0
            while lo < hi:  # smallest k with kept + rest[:k+1] unsat; hi is known unsat
                mid = (lo + hi) // 2
                sat, mid_core = self.check([*kept, *rest[: mid + 1]])
                if sat:
                    lo = mid + 1
                else:
                    hi, core = mid, mid_core
            culprit = rest[hi]
            partners = tuple(it for it in (*kept, *rest[:hi]) if it.name in core)
            blamed.append((culprit, partners))
            kept.extend(rest[:hi])
            rest = rest[hi + 1 :]
            if not rest:
                return blamed
            if len(blamed) >= self.limits.max_blamed:
                raise _Stopped(
                    "violated",
                    f"the diagnosis stopped after {len(blamed)} violations; "
                    f"{len(rest)} constraints after them were not judged",
                )
            ok, core = self.check([*kept, *rest])
            if ok:
                return blamed

    # -- explaining -----------------------------------------------------------------------
    def call_ref(self, i: int) -> str:
        c = self.calls[i]
        where = f" (line {c.line})" if c.line is not None else ""
        return f"call {i} `{c}`{where}"

    def writer(self, atom: Atom, t: int) -> int | None:
        """The last call before step t that sets the atom."""
        for k in range(t - 1, -1, -1):
            if atom in self.writes[k]:
                return k
        return None

    def identity(self, x: str) -> str:
        """What the belief says x is: 'a tomato', 'what looks like a tomato', or unknown."""
        d = self.domain
        cats = d.categories(self.objects)
        real = [c for c in cats if self.belief.value(d.identity_atom(x, c)) is Truth.TRUE]
        if real:
            return _article(real[0])
        seen = [
            c
            for c in cats
            if (look := d.appearance_atom(x, c)) is not None
            and self.belief.value(look) is Truth.TRUE
        ]
        if seen:
            return f"what looks like {_article(seen[0])}"
        return "an object of unknown identity"

    def cause(self, atom: Atom, t: int) -> tuple[str, int | None]:
        """What fixes the atom's value at step t: the last ``("call", k)`` that set it, the
        ``("belief", None)``, the ``("appearance", None)`` of an unknown identity, or nothing
        (``("free", None)``: an unknown fact the solver could choose)."""
        k = self.writer(atom, t)
        if k is not None:
            return "call", k
        if self.belief.value(atom) is not Truth.UNKNOWN:
            return "belief", None
        if atom in self.links:
            return "appearance", None
        return "free", None

    def conflict(self, partners: Sequence[_Item]) -> str:
        if not partners:
            return "it cannot hold"
        return "it conflicts with " + "; ".join(self.short(p) for p in partners)

    def value(self, atom: Atom) -> str:
        return self.belief.value(atom).value

    def looks(self, atom: Atom) -> str:
        """'tomato_3 looks like a trash' / 'does not look like' for a linked identity atom."""
        look = self.links[atom]
        seen = "looks" if self.belief.value(look) is Truth.TRUE else "does not look"
        return (
            f"{atom.args[0]} {seen} like {_article(atom.args[-1])} ({look} is {self.value(look)})"
        )

    def achievers(self, literal: GLit) -> str:
        """Skills whose effects can make the literal true, as a hint."""
        names = [
            s.name
            for s in self.domain.skills
            if any(
                e.predicate == literal.atom.predicate and e.positive == literal.positive
                for e in s.effects
            )
        ]
        return f" ({', '.join(names)} can)" if names else ""

    def short(self, it: _Item) -> str:
        if it.kind == "pre":
            return f"{self.call_ref(it.call_index or 0)} needing {it.literal}"
        if it.kind == "safe":
            return f"{self.call_ref(it.call_index or 0)} needing {it.literal} to be safe"
        if it.kind == "goal":
            return f"goal {it.literal}"
        if it.kind == "arg":
            return f"arg_constraints[{it.spec_index}] at call {it.call_index}"
        return f"bindings[{it.spec_index}]"

    def message(self, it: _Item, partners: Sequence[_Item]) -> str:
        """The one-line feedback for a blamed item."""
        lt = it.literal
        how, k = self.cause(lt.atom, it.time)
        if it.kind == "pre":
            head = f"{self.call_ref(it.call_index or 0)} needs {lt}"
            if how == "call":
                return f"{head}, which {self.call_ref(k or 0)} undoes"
            if how == "belief":
                return f"{head}, which no earlier call achieves{self.achievers(lt)}"
            if how == "appearance":
                return f"{head}, but {self.looks(lt.atom)}"
            return f"{head}, but {self.conflict(partners)}"
        if it.kind == "safe":
            cond = lt.negate()
            if how == "call":
                cause = f"{cond} holds after {self.call_ref(k or 0)}"
            elif how == "belief":
                cause = f"the belief says {cond}"
            elif how == "appearance":
                cause = f"{self.looks(lt.atom)}, so {cond}"
            else:
                cause = f"{cond} must be assumed: {self.conflict(partners)}"
            return (
                f"{self.call_ref(it.call_index or 0)} is unsafe: {cause}; it would be "
                f"irreversible ({it.detail}) and is only safe when {lt}"
            )
        if it.kind == "goal":
            if how == "call":
                why = f"{self.call_ref(k or 0)} undoes it"
            elif how == "belief":
                why = f"no call achieves it{self.achievers(lt)}"
            elif how == "appearance":
                why = self.looks(lt.atom)
            else:
                why = self.conflict(partners)
            return f"goal {lt} does not hold after the last call: {why} ({it.name})"
        x, c = lt.atom.args[0], lt.atom.args[-1]
        if how == "belief":
            reason = f"the belief says {lt.atom} is {self.value(lt.atom)}"
        elif how == "appearance":
            reason = f"its identity is unknown and {self.looks(lt.atom)}"
        else:
            reason = self.conflict(partners)
        if it.kind == "arg":
            return (
                f"{self.call_ref(it.call_index or 0)} binds {x}, {self.identity(x)}, where the "
                f"spec requires {_article(c)}: {reason} (arg_constraints[{it.spec_index}])"
            )
        return (
            f"bindings[{it.spec_index}] says {x} is {_article(c)}, but {reason} "
            f"({x} is {self.identity(x)})"
        )


# -- verification ----------------------------------------------------------------------------
_T = TypeVar("_T")


def _first_occurrences(values: Iterable[_T]) -> list[tuple[int, _T]]:
    """``(index, value)`` for the first occurrence of each distinct value: a repeated spec
    entry says nothing new, so it is judged once, under the index the writer first gave it."""
    seen: set[_T] = set()
    out: list[tuple[int, _T]] = []
    for j, v in enumerate(values):
        if v not in seen:
            seen.add(v)
            out.append((j, v))
    return out


def _stopped(
    outcome: str, reason: str, start: float, checks: int, n: int, limits: VerifyLimits
) -> Verification:
    """A verification a bound stopped before any violation was found: one line of feedback."""
    what = "timed out" if outcome == "timeout" else "failed" if outcome == "error" else "refused"
    message = (
        f"verification {what}: {reason}; nothing was verified — write fewer, plainer calls "
        "and a shorter spec"
    )
    return Verification(
        ok=False,
        violations=(Violation(None, None, outcome, message),),
        seconds=time.perf_counter() - start,
        z3_checks=checks,
        n_calls=n,
        outcome=outcome,
        max_feedback=limits.max_feedback,
    )


def verify(
    domain: Domain,
    objects: Iterable[Obj],
    belief: Belief,
    spec: TaskSpec,
    calls: Sequence[SkillCall],
    *,
    limits: VerifyLimits = DEFAULT_LIMITS,
    done: Sequence[SkillCall] = (),
) -> Verification:
    """Ψ_veri: every violation of ``spec`` by ``calls`` from ``belief``, first fault first.

    ``done``: calls already executed this episode (``belief`` is what is known after them), so
    a closed loop verifies only the rest of its program: an ``order`` constraint an executed
    call met stays met, and ``max_calls`` counts the executed calls too.

    Never raises on what an LLM wrote: a bound hit (see :class:`VerifyLimits`) or a Z3
    ``unknown`` is a failed Verification with ``outcome`` ``timeout``/``too_large``/``error``."""
    start = time.perf_counter()
    objects = tuple(objects)
    calls = tuple(calls)
    n = len(calls)
    if n > limits.max_calls:
        return _stopped(
            "too_large",
            f"the code makes {n} skill calls, more than the {limits.max_calls} verification "
            "accepts",
            start,
            0,
            n,
            limits,
        )
    objs = {o.name: o for o in (*domain.constants, *objects)}
    found: list[tuple[float, int, Violation]] = []  # (sort key, sequence, violation)

    def add(
        call_index: int | None, constraint: str, message: str, key: float | None = None
    ) -> None:
        line = calls[call_index].line if call_index is not None and call_index < n else None
        order = key if key is not None else (call_index if call_index is not None else n)
        found.append((order, len(found), Violation(call_index, line, constraint, message)))

    def ref(i: int) -> str:
        where = f" (line {calls[i].line})" if calls[i].line is not None else ""
        return f"call {i} `{calls[i]}`{where}"

    # spec names the domain does not know: report, then leave those items out
    problems = spec.name_problems(domain, objects)
    bad = {where.split(".")[0] for where, _ in problems}
    for where, msg in problems:
        add(None, f"spec.{where}", f"spec {where}: {msg}", key=-1)

    # ground every call
    grounds: list[GroundSkill | None] = []
    for i, c in enumerate(calls):
        try:
            grounds.append(domain.ground(c.skill, c.args, objects))
        except DomainError as e:
            grounds.append(None)
            add(i, "domain", f"{ref(i)} is invalid: {e}")

    # static constraints on the call sequence
    for j, o in _first_occurrences(spec.order):
        if f"order[{j}]" in bad:
            continue
        before, after = o.patterns()
        shared = tuple(
            sorted(
                {a for a in after.args or () if a.startswith("?") and len(a) > 1}
                & set(before.args or ())
            )
        )
        seen: set[tuple[str, ...]] = set()  # shared-variable values of earlier `before` calls
        for c in done:
            got = before.match(c)
            if got is not None:
                seen.add(tuple(got[v] for v in shared))
        for i, c in enumerate(calls):
            env = after.match(c)
            if env is not None and tuple(env[v] for v in shared) not in seen:
                add(
                    i,
                    f"order[{j}]: {o.before} before {o.after}",
                    f"{ref(i)} matches `{o.after}` but no earlier call matches `{o.before}`; "
                    f"order[{j}] requires `{o.before}` first",
                )
            got = before.match(c)
            if got is not None:
                seen.add(tuple(got[v] for v in shared))
    for j, pat in _first_occurrences(spec.forbidden_patterns()):
        if f"forbidden[{j}]" in bad:
            continue
        for i, c in enumerate(calls):
            if pat.matches(c):
                add(
                    i,
                    f"forbidden[{j}]: {pat}",
                    f"{ref(i)} is forbidden by the spec (forbidden[{j}]: {pat})",
                )
    if spec.max_calls is not None and n and n + len(done) > spec.max_calls:
        m = max(0, spec.max_calls - len(done))  # the first call over the limit
        add(
            m,
            f"max_calls: {spec.max_calls}",
            f"the code makes {n + len(done)} calls"
            + (f" ({len(done)} already executed)" if done else "")
            + f" but the spec allows at most {spec.max_calls} (max_calls); "
            f"{ref(m)} is the first over the limit",
        )

    # tracked constraints
    items: list[_Item] = []
    for j, b in _first_occurrences(spec.bindings):
        if f"bindings[{j}]" in bad:
            continue
        users = [i for i, c in enumerate(calls) if b.object in c.args]
        first_use = users[0] if users else None
        obj = objs[b.object]
        if b.type is not None and not domain.is_a_type(obj.type, b.type):
            add(
                first_use,
                f"bindings[{j}]: {b.object} is {_article(b.type)}",
                f"bindings[{j}] says {b.object} is {_article(b.type)}, but it is "
                f"{_article(obj.type)}",
            )
        if b.category is not None:
            atom = domain.identity_atom(b.object, b.category)
            items.append(
                _Item(
                    f"bindings[{j}]",
                    "binding",
                    GLit(atom),
                    0,
                    first_use,
                    f"bindings[{j}]: {b.object} is {_article(b.category)}",
                    spec_index=j,
                )
            )
    goal_items: list[_Item] = []
    for j, g in _first_occurrences(spec.goal_literals()):
        if f"goal[{j}]" not in bad:
            goal_items.append(_Item(f"goal[{j}]", "goal", g, n, None, f"goal[{j}]: {g}"))
    arg_constraints = _first_occurrences(spec.arg_constraints)
    for i, g in enumerate(grounds):
        if g is None:
            continue
        for k, lt in enumerate(g.pre):
            items.append(_Item(f"pre[{i}].{k}", "pre", lt, i, i, f"pre[{i}]: {lt}"))
        for k, (cond, _, msg) in enumerate(g.hazards):
            safe = cond.negate()
            items.append(_Item(f"safe[{i}].{k}", "safe", safe, i, i, f"safe[{i}]: {safe}", msg))
        for j, ac in arg_constraints:
            if f"arg_constraints[{j}]" in bad or ac.skill != calls[i].skill:
                continue
            x = calls[i].args[ac.arg]
            where = f"arg_constraints[{j}]"
            if ac.type is not None and not domain.is_a_type(objs[x].type, ac.type):
                add(
                    i,
                    f"{where}: {ac.skill} argument {ac.arg} is {_article(ac.type)}",
                    f"{ref(i)} passes {x}, {_article(objs[x].type)}, as argument {ac.arg} where "
                    f"the spec requires {_article(ac.type)} ({where})",
                )
            if ac.category is not None:
                ident = domain.identity_atom(x, ac.category)
                problem = atom_problem(domain, objs, ident.predicate, ident.args)
                if problem:
                    add(
                        i,
                        f"{where}: {ac.skill} argument {ac.arg} is {_article(ac.category)}",
                        f"{ref(i)} passes {x} as argument {ac.arg}, which cannot be "
                        f"{_article(ac.category)} ({problem}) ({where})",
                    )
                    continue
                items.append(
                    _Item(
                        f"arg_constraints[{j}]@{i}",
                        "arg",
                        GLit(ident),
                        i,
                        i,
                        f"{where}: {ac.skill} argument {ac.arg} is {_article(ac.category)}",
                        spec_index=j,
                    )
                )
    items.extend(goal_items)
    # the same literal required of the same call twice (a skill's own repeated precondition,
    # two bindings of one identity) is one constraint: the first in program order stays
    unique: dict[tuple[str, GLit, int, int | None], _Item] = {}
    for it in items:
        unique.setdefault((it.kind, it.literal, it.time, it.call_index), it)
    items = list(unique.values())

    checks = 0
    stop: _Stopped | None = None
    if len(items) > limits.max_items:
        stop = _Stopped(
            "too_large",
            f"the spec and the code make {len(items)} constraints, more than the "
            f"{limits.max_items} verification accepts",
        )
    else:
        checker: _Checker | None = None
        try:
            checker = _Checker(
                domain,
                objects,
                belief,
                calls,
                grounds,
                (it.literal.atom for it in items),
                limits,
                start + limits.deadline_s,
            )
            checker.diagnose(items)
        except _Stopped as e:
            stop = e
        except z3.Z3Exception as e:  # building the encoding (out of memory, say)
            stop = _Stopped("error", f"Z3 failed: {e}")
        if checker is not None:
            checks = checker.checks
            for it, partners in checker.blamed:
                add(it.call_index, it.constraint, checker.message(it, partners))

    outcome = ""
    note: Violation | None = None  # why checking stopped early: always the last line
    if stop is not None and stop.outcome == "violated":  # max_blamed
        note = Violation(None, None, "diagnosis", f"{stop.reason}: fix these first")
    elif stop is not None:
        if not found:
            return _stopped(stop.outcome, stop.reason, start, checks, n, limits)
        what = "timed out" if stop.outcome == "timeout" else "stopped"
        note = Violation(None, None, stop.outcome, f"verification {what} here: {stop.reason}")
        outcome = stop.outcome

    ordered = [v for _, _, v in sorted(found, key=lambda x: (x[0], x[1]))]
    kept = ordered[: limits.max_violations]
    violations = (*kept, note) if note is not None else tuple(kept)
    return Verification(
        ok=not violations,
        violations=violations,
        seconds=time.perf_counter() - start,
        z3_checks=checks,
        n_calls=n,
        outcome=outcome,
        more=len(ordered) - len(kept),
        max_feedback=limits.max_feedback,
    )

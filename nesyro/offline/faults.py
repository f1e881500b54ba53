"""A seeded wrapper that makes a writer err like an LLM, so verification has something to catch.

The offline writer never makes the mistakes LLMs make. :class:`FaultInjector` adds them, in two
modes:

* **a rate** (``FaultInjector(w, rate=0.3)``, ``--faults 0.3``): one of the five original
  kinds — an object that does not exist, the look-alike, a forgotten step, two steps in the
  wrong order, an open parenthesis — in that fraction of *first* attempts; repair attempts pass
  the inner writer's answer through unchanged.
* **a profile** (``FaultInjector(w, profile=LLM)``, ``--faults mild|llm``, see
  :mod:`nesyro.offline.profiles`): every mistake kind of :mod:`nesyro.offline.mistakes` at its rate,
  per call or per write, in *every* round; and a repair edits the failed answer — the mistakes
  it inherits are fixed with probability ``fix_named`` when the feedback names them and
  ``fix_unnamed`` otherwise, the rest are made again, and new ones may be added.

Frozen calls are never touched. The choice of mistakes depends only on the seed and the
request's content (not on how many requests came before), so runs are reproducible in any
order and in parallel. A repair recognises its inherited mistakes by the failed code it is
given (``previous_code``): the injector remembers which mistakes each answer it gave contains,
and the belief it was written from.

A profile's **write-path** kinds (:data:`~nesyro.offline.profiles.PATH_KINDS`) hook in where
the request shows their path — an execution failure in the feedback (re-planning), unknown
hidden properties of interchangeable objects (partial observability), inherited mistakes (a
repair) — each with its own seeded draw, so that at rate 0 nothing else changes.
:meth:`FaultInjector.wrap_critic` makes a critic err at the review kinds' rates. Nothing here
knows which method asks: a request carries no method, and no rate is keyed by one.
"""

from __future__ import annotations

import copy
import hashlib
import json
import random
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

from nesyro.offline import mistakes as mk
from nesyro.offline.profiles import FaultProfile
from nesyro.offline.writer import OfflineWriter, believed_state, causal_links
from nesyro.policy.critic import Critic, ReviewRequest
from nesyro.policy.parse import PolicyError, parse_policy
from nesyro.policy.writer import CodeWriter, WriteRequest, WriterError, WriteResult
from nesyro.symbolic.belief import Belief
from nesyro.symbolic.calls import SkillCall

__all__ = ["ALL_FAULTS", "FaultInjector", "FaultRecord", "FaultyCritic", "Mistake"]

Mistake = mk.Mistake

ALL_FAULTS: tuple[str, ...] = (
    "unknown_object",
    "wrong_argument",
    "missing_step",
    "swapped_steps",
    "syntax_error",
)


@dataclass(frozen=True)
class FaultRecord:
    """One injected fault: its kind, the 0-based index of the call it hit (counting frozen
    calls; -1 for a mistake of the whole answer), a one-line description, the attempt it was
    made in and whether it was kept from the previous round's answer."""

    kind: str
    call_index: int
    detail: str
    attempt: int = 0
    kept: bool = False


@dataclass(frozen=True)
class _Code:
    """Policy code split into its calls (one line each) and the lines around them."""

    header: tuple[str, ...]
    calls: tuple[SkillCall, ...]

    def render(self, lines: Sequence[str] | None = None) -> str:
        body = list(lines) if lines is not None else [c.to_code() for c in self.calls]
        return "\n".join([*self.header, *body]) + "\n"


class FaultInjector:
    """Wrap ``writer``; inject one fault of ``kinds`` into a ``rate`` fraction of first tries,
    or, given a ``profile``, make its mistakes in every round (see the module).

    ``last_fault`` is the (first) kind injected by the latest ``write`` (None if it injected
    nothing) and ``last_records`` all of that write's; ``faults`` lists every injected kind in
    order and ``records`` the details.
    """

    def __init__(
        self,
        writer: CodeWriter,
        rate: float = 1.0,
        seed: int = 0,
        kinds: tuple[str, ...] = ALL_FAULTS,
        profile: FaultProfile | None = None,
    ) -> None:
        self.profile = profile
        self._memo: dict[str, tuple[mk.Mistake, ...]] = {}
        self._beliefs: dict[str, Belief] = {}  # the belief each answer was written from
        self.last_records: tuple[FaultRecord, ...] = ()
        self.last_fault: str | None = None
        self.faults: list[str] = []
        self.records: list[FaultRecord] = []
        self.writer = writer
        self.seed = seed
        self.kinds = tuple(kinds)
        if profile is not None:
            self.rate = 0.0
            self.name = f"{writer.name}+{profile.name}"
            return
        if not 0.0 <= rate <= 1.0:
            raise ValueError(f"fault rate must be in [0, 1], got {rate}")
        unknown = [k for k in kinds if k not in ALL_FAULTS]
        if unknown or not kinds:
            raise ValueError(
                f"unknown fault kind(s) {', '.join(unknown) or '(none given)'}; "
                f"choose from {', '.join(ALL_FAULTS)}"
            )
        self.rate = rate
        self.name = f"{writer.name}+faults({rate:g})"

    # -- CodeWriter ------------------------------------------------------------------------
    def write(self, request: WriteRequest) -> WriteResult:
        if self.profile is not None:
            return self._write_profile(request, self.profile)
        result = self.writer.write(request)
        self.last_fault = None
        self.last_records = ()
        if request.attempt != 0:
            return result
        rng = random.Random(self._key(request))
        if rng.random() >= self.rate:
            return result
        code = _split(result.code, request)
        if code is None:
            return result
        order = list(self.kinds)
        rng.shuffle(order)
        for kind in order:
            out = _INJECTORS[kind](code, request, rng)
            if out is None:
                continue
            new_code, index, detail = out
            record = FaultRecord(kind, index, detail)
            self.last_fault = kind
            self.faults.append(kind)
            self.records.append(record)
            self.last_records = (record,)
            raw = (
                result.raw.replace(result.code, new_code)
                if result.code in result.raw
                else (f"```python\n{new_code}```\n\n```json\n{result.spec_json}\n```\n")
            )
            return replace(result, code=new_code, raw=raw, writer=self.name)
        return result

    # -- profiles --------------------------------------------------------------------------
    def _write_profile(self, request: WriteRequest, profile: FaultProfile) -> WriteResult:
        self.last_fault, self.last_records = None, ()
        if profile.first_only and request.attempt != 0:
            return self.writer.write(request)
        rng = random.Random(self._profile_key(request))
        inherited = self._memo.get(request.previous_code, ()) if request.attempt else ()
        # a writer that ignores the failure feedback does not mend what it names either
        deaf = self._ignores_feedback(request, profile)
        kept = tuple(
            m
            for m in inherited
            if rng.random()
            >= (
                profile.fix_named
                if m.named_by(request.feedback) and not deaf
                else profile.fix_unnamed
            )
        )
        kept, notes = self._partial_fix(request, profile, inherited, kept)
        repair = 1.0 if request.attempt == 0 else profile.repair_new
        # acting on the words over the observation is what an unknown scene invites: its factor
        scene = repair
        if profile.unobserved_scale and mk.unobserved_objects(request):
            scene *= 1.0 + profile.unobserved_scale
        budget = max(0, profile.max_per_write - len(kept))

        def roll(kind: str) -> bool:
            return rng.random() < profile.rate(kind) * repair

        # reading: one misread at most; a kept one stands for a new one
        fresh: list[mk.Mistake] = []
        reading = [m for m in kept if m.kind in mk.READING_KINDS]
        for kind in mk.READING_KINDS:
            if kind == "overlooked_fact":  # each hidden property on its own
                named = mk.named_predicates(request)
                for pred in mk.hidden_known(request):
                    rate = profile.overlooked_named if pred in named else profile.overlooked_fact
                    hit = rng.random() < rate * repair  # already one roll per unknown
                    if (
                        hit
                        and len(fresh) < budget
                        and not any(m.kind == kind and m.params == (pred,) for m in reading)
                    ):
                        fresh.append(mk.overlooked(pred))
                continue
            hit = roll(kind)
            if not hit or len(fresh) >= budget or any(m.kind == kind for m in reading):
                continue
            if kind.startswith("misread") and any(
                m.kind.startswith("misread") for m in (*reading, *fresh)
            ):
                continue
            m = mk.new_reading_mistake(kind, request, rng)
            if m is not None:
                fresh.append(m)
        reading += fresh
        reading += [m for m in kept if m.kind in mk.PATH_READING_KINDS]
        reading += self._path_readings(request, profile, reading, scene, deaf)
        result, reading = self._inner_write(request, reading)
        made: list[mk.Mistake] = list(reading)

        # code: the clean answer's body, the hint heeded, kept edits made again, new ones
        draft = _draft(result.code, request)
        if draft is None:
            return self._finish(request, result, result.code, None, [*made, *notes], kept)
        if profile.heed_hint and not any(m.kind == "hint_ignored" for m in reading):
            draft = _heed_hint(draft, request)
        for m in (m for m in kept if m.code_edit in mk.CODE_EDITS):
            draft = _applied(draft, m, made)
        draft = self._assume_unobserved(request, profile, draft, made, repair)
        per_call = {k: r * repair for k, r in profile.per_call.items() if r > 0}
        total = sum(per_call.values())
        if total > 0:
            for text in [ln.text for ln in draft.body if ln.call is not None]:
                hit = rng.random() < min(1.0, total)
                if not hit or _fresh(made, kept) >= budget:
                    continue
                i = draft.find(text)
                if i is None:
                    continue
                kind = rng.choices(list(per_call), weights=list(per_call.values()))[0]
                draft = _applied(draft, mk.new_code_mistake(kind, draft, i, request, rng), made)
        draft = self._replan_slips(request, profile, draft, made)
        draft = self._fix_breaks_other(request, profile, draft, made, inherited, kept)

        # spec: objects swapped as the code swapped them, kept slips made again, then new ones
        spec: dict[str, Any] | None
        try:
            spec = json.loads(result.spec_json)
        except ValueError:
            spec = None
        if isinstance(spec, dict):
            for m in (m for m in made if m.kind == "assumed_unobserved"):
                spec = mk.rename_in_spec(spec, m.params[1], m.params[2])
            for m in (m for m in kept if m.kind in mk.SPEC_KINDS):
                out_spec = mk.apply_spec(spec, m)
                if out_spec is not None:
                    spec = out_spec
                    made.append(m)
            for kind in mk.SPEC_KINDS:
                if not roll(kind) or _fresh(made, kept) >= budget:
                    continue
                m = mk.new_spec_mistake(kind, spec, request, rng)
                out_spec = mk.apply_spec(spec, m) if m is not None else None
                if m is not None and out_spec is not None:
                    spec = out_spec
                    made.append(m)
        spec_json = json.dumps(spec, indent=2) if isinstance(spec, dict) else result.spec_json
        return self._finish(request, result, draft.render(), spec_json, [*made, *notes], kept)

    # -- write-path kinds (each its own draw: at rate 0 nothing else changes) --------------
    def _path_rng(self, request: WriteRequest, kind: str) -> random.Random:
        """The draw for one write-path kind on this request (seed and content alone).

        ``feedback_ignored`` is drawn once per failure, not per attempt: shown the same failure
        again (the same failed call and message after the same executed prefix, from the same
        belief) a writer that missed its lesson misses it again, whatever plan it wrote in
        between (an LLM's errors are correlated across retries, not fresh coin flips)."""
        if kind == "feedback_ignored":
            parts = [*self._situation(request), request.feedback, kind]
        else:
            parts = [str(self._profile_key(request)), kind]
        return random.Random(_digest(parts))

    def _ignores_feedback(self, request: WriteRequest, profile: FaultProfile) -> bool:
        """``feedback_ignored``'s draw on a re-plan after a failed action: made once per
        write, it decides both what is forgotten and what is left unmended."""
        if profile.feedback_ignored <= 0 or mk.feedback_kind(request.feedback) != "execution":
            return False
        return self._path_rng(request, "feedback_ignored").random() < profile.feedback_ignored

    def _partial_fix(
        self,
        request: WriteRequest,
        profile: FaultProfile,
        inherited: Sequence[mk.Mistake],
        kept: tuple[mk.Mistake, ...],
    ) -> tuple[tuple[mk.Mistake, ...], list[mk.Mistake]]:
        """``partial_fix``: of two or more inherited mistakes the feedback names, only the one
        it names first is fixed; the rest are kept whatever their own draw said."""
        if profile.partial_fix <= 0 or not inherited:
            return kept, []
        named = mk.named_in_order(inherited, request.feedback)
        rng = self._path_rng(request, "partial_fix")
        if len(named) < 2 or rng.random() >= profile.partial_fix:
            return kept, []
        first = named[0]
        still = tuple(m for m in inherited if m != first and (m in kept or m in named))
        note = mk.Mistake(
            "partial_fix",
            f"fixed only the first named mistake ({first.detail}); kept {len(named) - 1} more",
        )
        return still, [note]

    def _path_readings(
        self,
        request: WriteRequest,
        profile: FaultProfile,
        reading: Sequence[mk.Mistake],
        scale: float,
        deaf: bool,
    ) -> list[mk.Mistake]:
        """``feedback_ignored`` (``deaf``: :meth:`_ignores_feedback`'s draw on a re-plan after a
        failed action) and ``instruction_over_observation`` (any write, at ``scale``: the
        repair factor, raised by ``unobserved_scale`` where the instruction's objects are
        unobserved)."""
        out: list[mk.Mistake] = []
        have = {m.kind for m in reading}
        if deaf and "feedback_ignored" not in have:
            m = mk.new_feedback_ignored(request, self._beliefs.get(request.previous_code))
            out += [m] if m is not None else []
        kind = "instruction_over_observation"
        p = profile.instruction_over_observation * scale
        if p > 0 and kind not in have and self._path_rng(request, kind).random() < p:
            m = mk.new_instruction_over_observation(request)
            out += [m] if m is not None else []
        return out

    def _assume_unobserved(
        self,
        request: WriteRequest,
        profile: FaultProfile,
        draft: mk.Draft,
        made: list[mk.Mistake],
        scale: float,
    ) -> mk.Draft:
        """``assumed_unobserved``: with n unobserved interchangeable objects, the chance
        ``1 - (1 - rate)^n`` that one of the plan's objects is swapped for one of them."""
        rate = profile.assumed_unobserved * scale
        if rate <= 0 or any(m.kind == "assumed_unobserved" for m in made):
            return draft
        rng = self._path_rng(request, "assumed_unobserved")
        roll = rng.random()
        options = mk.unobserved_swaps(draft, request)
        n = len({new for _, _, new in options})
        if not n or roll >= 1.0 - (1.0 - rate) ** n:
            return draft
        return _applied(draft, mk.new_assumed_unobserved(draft, request, options, rng), made)

    def _replan_slips(
        self, request: WriteRequest, profile: FaultProfile, draft: mk.Draft, made: list[mk.Mistake]
    ) -> mk.Draft:
        """A re-plan after a failed action (the feedback says ``executing ... failed``):
        ``invented_object``, then ``repeat_failed_call`` and ``forgot_executed`` (each puts a
        call back first), once each."""
        if mk.feedback_kind(request.feedback) != "execution":
            return draft
        for kind in ("invented_object", "repeat_failed_call", "forgot_executed"):
            p = profile.rate(kind)
            if p <= 0 or any(m.kind == kind for m in made):
                continue
            rng = self._path_rng(request, kind)
            if rng.random() >= p:
                continue
            if kind == "invented_object":
                m = mk.new_invented_object(draft, request, rng)
            else:
                m = mk.new_put_back(kind, draft, request, rng)
            draft = _applied(draft, m, made)
        return draft

    def _fix_breaks_other(
        self,
        request: WriteRequest,
        profile: FaultProfile,
        draft: mk.Draft,
        made: list[mk.Mistake],
        inherited: Sequence[mk.Mistake],
        kept: Sequence[mk.Mistake],
    ) -> mk.Draft:
        """``fix_breaks_other``: a round that fixed an inherited mistake makes a fresh slip on
        another call (one the fix did not touch)."""
        fixed = [m for m in inherited if m not in kept and m.kind not in mk.MARKER_KINDS]
        if profile.fix_breaks_other <= 0 or not fixed:
            return draft
        rng = self._path_rng(request, "fix_breaks_other")
        if rng.random() >= profile.fix_breaks_other:
            return draft
        avoid = [
            m.params[0]
            for m in fixed
            if m.code_edit in mk.CODE_EDITS and m.params and isinstance(m.params[0], str)
        ]
        return _applied(draft, mk.new_breaking_slip(draft, request, rng, avoid), made)

    def wrap_critic(self, inner: Critic) -> Critic:
        """The critic beside this writer: ``inner`` erring at the profile's review rates
        (``inner`` itself where they are 0, or with no profile)."""
        p = self.profile
        if p is None or (p.critic_misses <= 0 and p.critic_false_alarm <= 0):
            return inner
        return FaultyCritic(inner, p, self.seed)

    def _inner_write(
        self, request: WriteRequest, reading: list[mk.Mistake]
    ) -> tuple[WriteResult, list[mk.Mistake]]:
        """The inner writer's answer to the request as misread; if the misreading leaves it
        without a plan, it reads the request right."""
        belief, goal = request.belief, request.goal_hint
        writer = self.writer
        for m in reading:
            if m.kind == "overlooked_fact":
                belief = mk.forget(belief, m.params[0])
            elif m.kind.startswith("misread"):
                goal = m.params[0]
            elif m.kind == "hint_ignored" and isinstance(writer, OfflineWriter):
                writer = copy.copy(writer)
                writer.trust_hints = False
            elif m.kind in mk.PATH_READING_KINDS:
                belief = mk.set_values(belief, m.params[0])
        if belief is request.belief and goal is request.goal_hint:
            return writer.write(request), reading
        try:
            return writer.write(replace(request, belief=belief, goal_hint=goal)), reading
        except WriterError:
            keep = [m for m in reading if m.kind == "hint_ignored"]
            return writer.write(request), keep

    def _finish(
        self,
        request: WriteRequest,
        result: WriteResult,
        code: str,
        spec_json: str | None,
        made: Sequence[mk.Mistake],
        kept: Sequence[mk.Mistake],
    ) -> WriteResult:
        spec_json = result.spec_json if spec_json is None else spec_json
        records = tuple(
            FaultRecord(m.kind, m.call_index, m.detail, request.attempt, m in kept) for m in made
        )
        self.last_records = records
        self.last_fault = records[0].kind if records else None
        self.faults.extend(r.kind for r in records)
        self.records.extend(records)
        self._memo[code] = tuple(m for m in made if m.kind not in mk.MARKER_KINDS)
        self._beliefs[code] = request.belief
        raw = f"```python\n{code}```\n\nT_spec:\n```json\n{spec_json}\n```\n"
        return replace(result, code=code, spec_json=spec_json, raw=raw, writer=self.name)

    def _profile_key(self, request: WriteRequest) -> int:
        parts = [
            str(self._key(request)),
            str(request.attempt),
            request.feedback,
            str(request.probe),
        ]
        return _digest(parts)

    def _key(self, request: WriteRequest) -> int:
        """A seed from the fault seed and the request's content, independent of call order."""
        return _digest([*self._situation(request), request.previous_code, repr(request.goal_hint)])

    def _situation(self, request: WriteRequest) -> list[str]:
        """The fault seed, the instruction, what was executed and what is believed: the parts
        of a request every draw's key starts from."""
        return [
            str(self.seed),
            request.instruction,
            ";".join(map(str, request.frozen)),
            ";".join(sorted(map(str, request.belief.true))),
            ";".join(sorted(map(str, request.belief.false))),
        ]


class FaultyCritic:
    """A critic that errs like an LLM critic: it accepts a plan ``inner`` objects to at rate
    ``critic_misses``, and objects to a plan ``inner`` accepts at ``critic_false_alarm`` (to a
    requirement the observation does not show). Each draw is seeded by the fault seed and the
    review's content — instruction, observation, executed prefix, plan, attempt — alone."""

    def __init__(self, inner: Critic, profile: FaultProfile, seed: int = 0) -> None:
        self.inner = inner
        self.profile = profile
        self.seed = seed
        self.name = f"{inner.name}+{profile.name}"
        self.records: list[FaultRecord] = []
        self.last_records: tuple[FaultRecord, ...] = ()

    def review(self, request: ReviewRequest) -> str:
        verdict = self.inner.review(request)
        self.last_records = ()
        if verdict:
            kind, p = "critic_misses", self.profile.critic_misses
        else:
            kind, p = "critic_false_alarm", self.profile.critic_false_alarm
        if p <= 0:
            return verdict
        rng = random.Random(self._key(request, kind))
        if rng.random() >= p:
            return verdict
        if verdict:
            out, detail = "", f"accepted a plan it should object to ({verdict})"
        else:
            b, objs = request.belief, request.objects
            out = mk.false_alarm(request.domain, objs, b, request.calls, rng)
            if not out:
                return verdict
            detail = f"objected to a plan it would accept ({out})"
        record = FaultRecord(kind, -1, detail, request.attempt)
        self.records.append(record)
        self.last_records = (record,)
        return out

    def _key(self, request: ReviewRequest, kind: str) -> int:
        parts = [
            str(self.seed),
            kind,
            request.instruction,
            ";".join(map(str, request.executed)),
            ";".join(map(str, request.calls)),
            ";".join(sorted(map(str, request.belief.true))),
            ";".join(sorted(map(str, request.belief.false))),
            str(request.attempt),
        ]
        return _digest(parts)


def _digest(parts: Sequence[str]) -> int:
    """A 64-bit seed from ``parts`` (stable across runs and machines, unlike ``hash``)."""
    digest = hashlib.sha256("\x1f".join(parts).encode()).digest()
    return int.from_bytes(digest[:8], "big")


# -- code surgery --------------------------------------------------------------------------
def _split(code: str, request: WriteRequest) -> _Code | None:
    """Parse straight-line code into calls; None if it is not that (left alone)."""
    names = [o.name for o in (*request.domain.constants, *request.objects)]
    try:
        parsed = parse_policy(code, request.domain.skill_arities(), names)
    except PolicyError:
        return None
    lines = code.splitlines()
    call_lines = {c.line for c in parsed.calls}
    if any(line is None for line in call_lines) or len(call_lines) != len(parsed.calls):
        return None
    first = min((c.line for c in parsed.calls if c.line is not None), default=len(lines) + 1)
    header = tuple(ln for i, ln in enumerate(lines, 1) if i < first and i not in call_lines)
    return _Code(header, parsed.calls)


def _fresh(made: Sequence[mk.Mistake], kept: Sequence[mk.Mistake]) -> int:
    return sum(1 for m in made if m not in kept)


def _applied(draft: mk.Draft, m: mk.Mistake | None, made: list[mk.Mistake]) -> mk.Draft:
    """``draft`` with ``m`` made in its code (and ``m`` recorded in ``made``), or ``draft``
    unchanged where there is no mistake or it cannot be made there."""
    out = mk.apply_code(draft, m) if m is not None else None
    if m is None or out is None:
        return draft
    made.append(m)
    return out


def _draft(code: str, request: WriteRequest) -> mk.Draft | None:
    split = _split(code, request)
    if split is None:
        return None
    n = len(request.frozen)
    if tuple(split.calls[:n]) != tuple(request.frozen):
        return None
    return mk.Draft.of(split.header, split.calls, n)


def _heed_hint(draft: mk.Draft, request: WriteRequest) -> mk.Draft:
    """Heed a stated condition ("in a dark room"): restore it before anything else (switch the
    light on), unless the code does."""
    call = mk.hint_call(request)
    if call is None:
        return draft
    if any(c.skill == call.skill for c in draft.frozen) or any(
        ln.call is not None and ln.call.skill == call.skill for ln in draft.body
    ):
        return draft
    return draft.with_body((mk.Line(call.to_code(), call), *draft.body))


Injected = tuple[str, int, str] | None


def _new_positions(code: _Code, request: WriteRequest) -> list[int]:
    return list(range(len(request.frozen), len(code.calls)))


def _unknown_object(code: _Code, request: WriteRequest, rng: random.Random) -> Injected:
    """Replace an argument with a plausible name that is not in the scene (its bare stem)."""
    spots = [(i, k) for i in _new_positions(code, request) for k in range(len(code.calls[i].args))]
    if not spots:
        return None
    i, k = rng.choice(spots)
    call = code.calls[i]
    old = call.args[k]
    taken = {o.name for o in (*request.domain.constants, *request.objects)}
    stem = re.sub(r"_\d+$", "", old).split("_")[0]
    siblings = sum(1 for n in taken if n == stem or n.startswith(stem + "_"))
    options = [stem, f"{stem}_{siblings + 1}", f"the_{stem}", f"{old}_x"]
    fake = next(n for n in options if n not in taken)
    calls = list(code.calls)
    calls[i] = replace(call, args=(*call.args[:k], fake, *call.args[k + 1 :]))
    return _Code(code.header, tuple(calls)).render(), i, f"{call} -> {calls[i]}"


def _wrong_argument(code: _Code, request: WriteRequest, rng: random.Random) -> Injected:
    """Swap one object for another of the same type throughout the new calls — preferably its
    look-alike (a thing that looks like the same category), else another of its type."""
    new = _new_positions(code, request)
    types = {o.name: o.type for o in request.objects}
    used = [a for i in new for a in code.calls[i].args if a in types]
    if not used:
        return None
    in_code = {a for c in code.calls for a in c.args}
    belief = request.belief
    looks = request.domain.conventions.appearance

    def look(x: str) -> set[str]:
        if not isinstance(looks, str):
            return set()
        return {a.args[1] for a in belief.true if a.predicate == looks and a.args[0] == x}

    choices: list[tuple[int, str, str]] = []  # (preference, old, new)
    for old in dict.fromkeys(used):
        for other in sorted(n for n, t in types.items() if t == types[old] and n != old):
            score = 0 if look(old) & look(other) else 1
            score += 0 if other not in in_code else 2
            choices.append((score, old, other))
    if not choices:
        return None
    best = min(c[0] for c in choices)
    _, old, other = rng.choice([c for c in choices if c[0] == best])
    calls = list(code.calls)
    first = None
    for i in new:
        c = calls[i]
        if old in c.args:
            calls[i] = replace(c, args=tuple(other if a == old else a for a in c.args))
            first = i if first is None else first
    assert first is not None
    return _Code(code.header, tuple(calls)).render(), first, f"{old} -> {other}"


def _links(code: _Code, request: WriteRequest) -> list[tuple[int, int]]:
    state = believed_state(request.domain, request.objects, request.belief)
    new = set(_new_positions(code, request))
    return [
        (i, j)
        for i, j, _ in causal_links(request.domain, request.objects, state, code.calls)
        if i in new and j in new
    ]


def _missing_step(code: _Code, request: WriteRequest, rng: random.Random) -> Injected:
    """Drop a call that a later call depends on (an ``open`` before a ``put`` into it)."""
    new = _new_positions(code, request)
    if not new:
        return None
    needed = sorted({i for i, _ in _links(code, request)})
    i = rng.choice(needed or new)
    calls = [c for k, c in enumerate(code.calls) if k != i]
    return _Code(code.header, tuple(calls)).render(), i, f"dropped {code.calls[i]}"


def _swapped_steps(code: _Code, request: WriteRequest, rng: random.Random) -> Injected:
    """Swap two adjacent calls, preferably where the second depends on the first."""
    new = _new_positions(code, request)
    pairs = [(i, i + 1) for i in new if i + 1 < len(code.calls)]
    if not pairs:
        return None
    dependent = [p for p in pairs if p in set(_links(code, request))]
    i, j = rng.choice(dependent or pairs)
    calls = list(code.calls)
    calls[i], calls[j] = calls[j], calls[i]
    return _Code(code.header, tuple(calls)).render(), i, f"swapped {code.calls[i]} and {calls[i]}"


def _syntax_error(code: _Code, request: WriteRequest, rng: random.Random) -> Injected:
    """Leave a parenthesis open on one call's line."""
    new = _new_positions(code, request)
    if not new:
        return None
    i = rng.choice(new)
    lines = [c.to_code() for c in code.calls]
    lines[i] = lines[i][:-1]
    return code.render(lines), i, f"unbalanced parenthesis in {code.calls[i]}"


_INJECTORS: dict[str, Callable[[_Code, WriteRequest, random.Random], Injected]] = {
    "unknown_object": _unknown_object,
    "wrong_argument": _wrong_argument,
    "missing_step": _missing_step,
    "swapped_steps": _swapped_steps,
    "syntax_error": _syntax_error,
}

"""A seeded wrapper that makes a writer err like an LLM, so verification has something to catch.

The offline writer never makes the mistakes LLMs make — naming an object that does not exist,
grabbing the look-alike, forgetting to open the drawer, doing two steps in the wrong order,
leaving a parenthesis open. :class:`FaultInjector` adds one such mistake to a fraction of
*first* attempts (``attempt == 0``); repair attempts pass the inner writer's answer through
unchanged, so verification plus repair converges exactly as it should with a writer that
learns from feedback. Frozen calls are never touched. The choice of fault depends only on the
seed and the request (not on how many requests came before), so runs are reproducible in any
order and in parallel.
"""

from __future__ import annotations

import hashlib
import random
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

from nesyro.llm.offline_writer import believed_state, causal_links
from nesyro.llm.writer import CodeWriter, WriteRequest, WriteResult
from nesyro.policy.parse import PolicyError, parse_policy
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.goals import IDENTITY

__all__ = ["ALL_FAULTS", "FaultInjector", "FaultRecord"]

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
    calls), and a one-line description."""

    kind: str
    call_index: int
    detail: str


@dataclass(frozen=True)
class _Code:
    """Policy code split into its calls (one line each) and the lines around them."""

    header: tuple[str, ...]
    calls: tuple[SkillCall, ...]

    def render(self, lines: Sequence[str] | None = None) -> str:
        body = list(lines) if lines is not None else [c.to_code() for c in self.calls]
        return "\n".join([*self.header, *body]) + "\n"


class FaultInjector:
    """Wrap ``writer``; inject one fault of ``kinds`` into a ``rate`` fraction of first tries.

    ``last_fault`` is the kind injected by the latest ``write`` (None if it injected nothing);
    ``faults`` lists every injected kind in order and ``records`` the details.
    """

    def __init__(
        self,
        writer: CodeWriter,
        rate: float = 1.0,
        seed: int = 0,
        kinds: tuple[str, ...] = ALL_FAULTS,
    ) -> None:
        if not 0.0 <= rate <= 1.0:
            raise ValueError(f"fault rate must be in [0, 1], got {rate}")
        unknown = [k for k in kinds if k not in ALL_FAULTS]
        if unknown or not kinds:
            raise ValueError(
                f"unknown fault kind(s) {', '.join(unknown) or '(none given)'}; "
                f"choose from {', '.join(ALL_FAULTS)}"
            )
        self.writer = writer
        self.rate = rate
        self.seed = seed
        self.kinds = tuple(kinds)
        self.name = f"{writer.name}+faults({rate:g})"
        self.last_fault: str | None = None
        self.faults: list[str] = []
        self.records: list[FaultRecord] = []

    # -- CodeWriter ------------------------------------------------------------------------
    def write(self, request: WriteRequest) -> WriteResult:
        result = self.writer.write(request)
        self.last_fault = None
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
            raw = (
                result.raw.replace(result.code, new_code)
                if result.code in result.raw
                else (f"```python\n{new_code}```\n\n```json\n{result.spec_json}\n```\n")
            )
            return replace(result, code=new_code, raw=raw, writer=self.name)
        return result

    def _key(self, request: WriteRequest) -> int:
        """A seed from the fault seed and the request's content, independent of call order."""
        parts = [
            str(self.seed),
            request.instruction,
            ";".join(map(str, request.frozen)),
            ";".join(sorted(map(str, request.belief.true))),
            ";".join(sorted(map(str, request.belief.false))),
            request.previous_code,
            repr(request.goal_hint),
        ]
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


Injected = tuple[str, int, str] | None


def _new_indices(code: _Code, request: WriteRequest) -> list[int]:
    return list(range(len(request.frozen), len(code.calls)))


def _unknown_object(code: _Code, request: WriteRequest, rng: random.Random) -> Injected:
    """Replace an argument with a plausible name that is not in the scene (``drawer``)."""
    spots = [(i, k) for i in _new_indices(code, request) for k in range(len(code.calls[i].args))]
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
    look-alike (an item that looks like the same category), else e.g. a different drawer."""
    new = _new_indices(code, request)
    types = {o.name: o.type for o in request.objects}
    used = [a for i in new for a in code.calls[i].args if a in types]
    if not used:
        return None
    in_code = {a for c in code.calls for a in c.args}
    belief = request.belief
    looks = (
        request.domain.predicate(IDENTITY).assume
        if (IDENTITY in request.domain.predicate_names)
        else None
    )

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
    new = set(_new_indices(code, request))
    return [
        (i, j)
        for i, j, _ in causal_links(request.domain, request.objects, state, code.calls)
        if i in new and j in new
    ]


def _missing_step(code: _Code, request: WriteRequest, rng: random.Random) -> Injected:
    """Drop a call that a later call depends on (the ``open_drawer`` before ``put_in``)."""
    new = _new_indices(code, request)
    if not new:
        return None
    needed = sorted({i for i, _ in _links(code, request)})
    i = rng.choice(needed or new)
    calls = [c for k, c in enumerate(code.calls) if k != i]
    return _Code(code.header, tuple(calls)).render(), i, f"dropped {code.calls[i]}"


def _swapped_steps(code: _Code, request: WriteRequest, rng: random.Random) -> Injected:
    """Swap two adjacent calls, preferably where the second depends on the first."""
    new = _new_indices(code, request)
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
    new = _new_indices(code, request)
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

"""Reading a code writer's answer: the policy code and the T_spec JSON, however they come.

Models answer in many shapes: a ```json block then a ```python block (what the prompt asks
for), plain text as the paper's prompt asks ("do not use code blocks"), the JSON inline in
prose, a fence that never closes because ``max_tokens`` cut the answer, reasoning in
``<think>`` tags, or nothing at all. :func:`parse_answer` takes every shape apart the same way
and says, in one line that can go straight back to the model, what is missing or wrong. The
spec is validated with :meth:`TaskSpec.parse_json` here (structure only: whether its names
exist in the domain is verification's job); the code is only extracted — the policy parser and
Z3 verification judge it, with their own feedback.

Every scan here is linear in the answer's length, whatever it holds (a megabyte of unclosed
fences or ``<think>`` tags included): fences are found by a hand-written scanner, not a
regular expression that backtracks, and JSON nested too deeply to decode is a problem to
feed back, not a ``RecursionError``.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from typing import Literal

from nesyro.llm.sanitize import json_nesting_depth
from nesyro.symbolic.spec import SpecError, TaskSpec

__all__ = [
    "MAX_SPEC_DEPTH",
    "ParsedAnswer",
    "extract_code",
    "extract_spec_json",
    "parse_answer",
    "retry_message",
    "strip_reasoning",
]

#: the deepest a T_spec's JSON may nest (a real one nests 3 levels)
MAX_SPEC_DEPTH = 32
_LANG = re.compile(r"[ \t]*+([A-Za-z0-9_+-]*+)")
_THINK = re.compile(r"<think>.*?(?:</think>|\Z)", re.DOTALL | re.IGNORECASE)
_SPECIAL = re.compile(r"<(?:end_of_turn|start_of_turn|eos|bos|\|im_end\||\|im_start\||/s)>")
_PY_LANGS = {"python", "py", "python3", "py3"}
_JSON_LANGS = {"json", "jsonc", "json5"}
# Lines of Python a policy may contain: calls, imports, comments, a def main() wrapper, loops.
_CODE_LINE = re.compile(
    r"^\s*(?:#|from\s+\w|import\s+\w|def\s+\w+\s*\(|for\s+\w|if\s+__name__|pass\b|return\b"
    r"|[A-Za-z_][A-Za-z0-9_]*\s*\()"
)
_PROSE_START = re.compile(r"^\s*(?:[A-Z][a-z]+\s){2,}")  # "Here is the", "The robot will"


@dataclass(frozen=True)
class ParsedAnswer:
    """``code`` and ``spec_json`` as extracted (either may be empty), ``spec`` when it
    validates, and ``problem``: None, or one line saying what the model must fix."""

    code: str
    spec_json: str
    spec: TaskSpec | None
    problem: str | None

    @property
    def ok(self) -> bool:
        return self.problem is None


def strip_reasoning(text: str) -> str:
    """Drop ``<think>…</think>`` reasoning and chat-markup tokens a server leaked."""
    return _SPECIAL.sub("", _THINK.sub("", text))


@dataclass(frozen=True)
class _Fence:
    """One fenced block: its span in the text (fences included), language and body."""

    start: int
    end: int
    lang: str
    body: str


def _fence_spans(text: str) -> list[_Fence]:
    """Every ```-fenced block, in one left-to-right pass (each character is looked at a
    bounded number of times): an opening ``` needs a newline after its info string; the
    block ends at the next ``` or, cut off, at the end of the text."""
    out: list[_Fence] = []
    pos = 0
    while True:
        start = text.find("```", pos)
        if start < 0:
            return out
        newline = text.find("\n", start + 3)
        if newline < 0:  # no line can follow this opening, nor any later one
            return out
        m = _LANG.match(text, start + 3, newline)
        lang = m.group(1).lower() if m else ""
        close = text.find("```", newline + 1)
        end = len(text) if close < 0 else close + 3
        out.append(_Fence(start, end, lang, text[newline + 1 : close if close >= 0 else end]))
        pos = end


def _fences(text: str) -> list[tuple[str, str]]:
    return [(f.lang, f.body) for f in _fence_spans(text)]


def _outside_fences(text: str) -> str:
    """The text with each fenced block replaced by a newline."""
    spans = _fence_spans(text)
    if not spans:
        return text
    parts: list[str] = []
    pos = 0
    for f in spans:
        parts.append(text[pos : f.start])
        pos = f.end
    parts.append(text[pos:])
    return "\n".join(parts)


def _json_span(text: str) -> tuple[int, int] | None:
    """Start and end of the JSON object that begins at the text's first ``{``, if it decodes.

    Only the first brace is tried (as :meth:`TaskSpec.parse_json` does): retrying inner braces
    of a broken spec would "find" a nested binding and report a misleading field error.
    """
    pos = text.find("{")
    if pos < 0:
        return None
    try:
        value, end = json.JSONDecoder().raw_decode(text, pos)
    except (json.JSONDecodeError, RecursionError):  # nested too deeply to be a spec
        return None
    return (pos, end) if isinstance(value, dict) else None


def extract_spec_json(text: str) -> str:
    """The T_spec text: a ```json block, else a fence holding an object, else the first JSON
    object in the prose, else the text from its first ``{`` (so the error names the flaw)."""
    text = strip_reasoning(text)
    fences = _fences(text)
    for lang, body in fences:
        if lang in _JSON_LANGS:
            return body.strip()
    for lang, body in fences:
        if lang not in _PY_LANGS and body.lstrip().startswith("{"):
            return body.strip()
    outside = _outside_fences(text) if fences else text
    span = _json_span(outside)
    if span is not None:
        return outside[span[0] : span[1]]
    start = outside.find("{")
    return outside[start:].strip() if start >= 0 else ""


def _is_json(body: str) -> bool:
    stripped = body.strip()
    return stripped.startswith("{") or stripped.startswith("[")


def extract_code(text: str) -> str:
    """The policy code: the last ```python block, else the last non-JSON fence, else the
    code-looking lines of plain text (the JSON object and prose removed)."""
    text = strip_reasoning(text)
    fences = _fences(text)
    python = [b for lang, b in fences if lang in _PY_LANGS and b.strip()]
    if python:
        return _tidy(python[-1])
    other = [b for lang, b in fences if lang not in _JSON_LANGS and b.strip() and not _is_json(b)]
    if other:
        return _tidy(other[-1])
    plain = _outside_fences(text) if fences else text
    span = _json_span(plain)
    if span is not None:
        plain = plain[: span[0]] + "\n" + plain[span[1] :]
    lines = [
        ln.rstrip()
        for ln in plain.splitlines()
        if _CODE_LINE.match(ln) and not _PROSE_START.match(ln)
    ]
    # keep a def main(): body's indentation only if the def is there
    return _tidy("\n".join(lines))


def _tidy(code: str) -> str:
    lines = [ln.rstrip() for ln in code.strip("\n").splitlines()]
    out = "\n".join(lines).strip("\n")
    return out + "\n" if out.strip() else ""


def parse_answer(text: str, *, need_code: bool = True) -> ParsedAnswer:
    """Take an answer apart; ``problem`` is the first thing wrong (empty, no spec, invalid
    spec, no code), phrased as an instruction to the model."""
    if not text or not strip_reasoning(text).strip():
        return ParsedAnswer(
            "",
            "",
            None,
            "the answer was empty: reply with the task specification as one JSON object in a "
            "```json block, then the Python policy code in a ```python block",
        )
    spec_json = extract_spec_json(text)
    code = extract_code(text) if need_code else ""
    spec: TaskSpec | None = None
    problem: str | None = None
    too_deep = (
        f"the task specification could not be used: its JSON nests deeper than "
        f"{MAX_SPEC_DEPTH} levels; reply with one flat JSON object"
    )
    if json_nesting_depth(spec_json, MAX_SPEC_DEPTH) > MAX_SPEC_DEPTH:
        problem = too_deep
    else:
        try:
            spec = TaskSpec.parse_json(spec_json or text)
        except SpecError as e:
            problem = f"the task specification could not be used: {e}"
        except RecursionError:  # JSON elsewhere in the text nested too deeply to decode
            problem = too_deep
    if problem is None and need_code and not code.strip():
        problem = (
            "no policy code was found: after the JSON specification, write the skill calls, "
            "one per line, in a ```python block"
        )
    return ParsedAnswer(code, spec_json, spec, problem)


def retry_message(
    problem: str, *, cut_off: bool = False, part: Literal["both", "spec", "code"] = "both"
) -> str:
    """The follow-up user message that feeds a parsing/validation error back to the model;
    ``part`` says what the reply must contain."""
    hint = (
        " Your previous answer was cut off at the token limit: keep the answer short."
        if cut_off
        else ""
    )
    spec = (
        "the task specification as one JSON object (fields goal, bindings, arg_constraints, "
        "order, forbidden, max_calls) in a ```json block"
    )
    code = "the Python policy code, one skill call per line, in a ```python block"
    want = {"both": f"first {spec}, then {code}", "spec": f"only {spec}", "code": f"only {code}"}
    return (
        f"Your previous answer could not be used: {problem.rstrip('.')}.{hint} "
        f"Reply again with {want[part]}."
    )

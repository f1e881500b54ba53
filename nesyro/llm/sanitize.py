"""Normalising text from an LLM before it reaches prompts, printers, Z3 or the store.

An OpenAI-compatible endpoint is not trusted: its answers may hold lone surrogates (which
cannot be encoded as UTF-8, so SQLite and a terminal refuse them), NULs (which ``ast.parse``
refuses), terminal control sequences, bidirectional overrides (the text shown differs from
the text parsed), ``\\r`` and Unicode line separators (which ``str.splitlines`` counts as line
breaks and Python's tokenizer does not, so line numbers drift), and any length.
:func:`sanitize_text` is the one normalisation every answer passes through; it is idempotent.

The JSON helpers bound what a response body may be before anything recursive touches it:
:func:`json_nesting_depth` is a linear scan of the text (run before ``json.loads``),
:func:`tree_depth` an iterative one of a decoded value, and :func:`safe_tree` makes a decoded
body storable (surrogates repaired, integers clamped), all without recursion limits.
"""

from __future__ import annotations

import re
from typing import Any

__all__ = [
    "DEFAULT_MAX_CHARS",
    "MAX_SAFE_INT",
    "TRUNCATION_MARKER",
    "clamp_int",
    "json_nesting_depth",
    "repair_surrogates",
    "safe_tree",
    "sanitize_text",
    "tree_depth",
]

#: the default bound on one normalised text (characters)
DEFAULT_MAX_CHARS = 1_000_000
#: appended (within the bound) where a text was cut; ``{n}``: how many characters were cut
TRUNCATION_MARKER = "\n[… truncated: {n} more characters]"
#: the largest integer kept as it is in a decoded body: exact as a float, fits SQLite's INTEGER
MAX_SAFE_INT = 2**53

# Lone surrogates and noncharacters: not text; each becomes U+FFFD (length kept).
_NONCHARS = "".join(chr(p) for p in range(0x1FFFE, 0x110000, 0x10000)) + "".join(
    chr(p) for p in range(0x1FFFF, 0x110000, 0x10000)
)
_INVALID = re.compile("[\ud800-\udfff\ufdd0-\ufdef\ufffe\uffff" + _NONCHARS + "]")
_SURROGATE = re.compile("[\ud800-\udfff]")
# C0 controls but \t and \n, DEL, C1 controls, bidirectional embeddings/overrides/isolates,
# the BOM / zero-width no-break space: removed.
_CONTROL = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069\ufeff]")
# Line breaks Python's tokenizer does not see as such: made real newlines first.
_NEWLINE = re.compile("\r\n?|[\u2028\u2029]")


def sanitize_text(
    text: object,
    *,
    max_chars: int | None = DEFAULT_MAX_CHARS,
    marker: str = TRUNCATION_MARKER,
) -> str:
    """``text`` as safe, bounded text: lone surrogates and noncharacters → U+FFFD; ``\\r\\n``,
    ``\\r``, U+2028/U+2029 → ``\\n``; NUL and other control characters but ``\\n``/``\\t``
    removed (bidi overrides too); then at most ``max_chars`` characters (None: no bound), the
    cut marked by ``marker`` (``{n}`` is replaced by the number of characters cut).

    Anything that is not a ``str`` is made one first (bytes decoded as UTF-8, bad bytes
    replaced), so a caller never needs to check. The result of a call is unchanged by a
    second call with the same bound.
    """
    if isinstance(text, bytes | bytearray):
        s = bytes(text).decode("utf-8", errors="replace")
    elif isinstance(text, str):
        s = text
    elif text is None:
        s = ""
    else:
        s = str(text)
    if s.isascii():
        if s.isprintable():  # the common case: nothing to do but the bound
            return _bound(s, max_chars, marker)
    else:
        s = _INVALID.sub("\ufffd", s)
    s = _NEWLINE.sub("\n", s)
    s = _CONTROL.sub("", s)
    return _bound(s, max_chars, marker)


def _bound(s: str, max_chars: int | None, marker: str) -> str:
    if max_chars is None or len(s) <= max_chars:
        return s
    if max_chars < 0:
        raise ValueError(f"max_chars must be >= 0, got {max_chars}")
    # The marker counts towards the bound, so a bounded text stays as it is when bounded again;
    # its count is sized for the widest number it could hold.
    keep = max(0, max_chars - len(marker.format(n=len(s))))
    return (s[:keep] + marker.format(n=len(s) - keep))[:max_chars]


def repair_surrogates(text: str) -> str:
    """``text`` with each lone surrogate replaced by U+FFFD: nothing else changes (lengths and
    offsets are kept), so it is safe for tokens whose positions matter."""
    return text if text.isascii() else _SURROGATE.sub("\ufffd", text)


def clamp_int(value: int, bound: int = MAX_SAFE_INT) -> int:
    """``value`` clamped to ``[-bound, bound]``."""
    return max(-bound, min(bound, value))


def json_nesting_depth(text: str, limit: int | None = None) -> int:
    """How deeply ``[``/``{`` nest in JSON ``text`` (outside strings), in one linear pass.

    Runs before ``json.loads`` so a deeply nested body is refused without recursion. With
    ``limit``, it stops at the first level past it (returns ``limit + 1``). Brackets after an
    unterminated string are not counted: such text is not JSON and the decoder refuses it.
    """
    depth = best = 0
    in_string = False
    skip_to = -1
    for m in _JSON_TOKEN.finditer(text):
        i = m.start()
        if i < skip_to:
            continue
        ch = m.group()
        if in_string:
            if ch == "\\":
                skip_to = i + 2
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            if depth > best:
                best = depth
                if limit is not None and best > limit:
                    return best
        elif ch in "]}":
            depth = max(0, depth - 1)
    return best


_JSON_TOKEN = re.compile(r'[\[\]{}"\\]')


def tree_depth(value: Any, limit: int | None = None) -> int:
    """How deeply lists and dicts nest in a decoded JSON value, without recursion (a cassette
    row or any other already-decoded body); with ``limit``, stops past it."""
    best = 0
    stack: list[tuple[Any, int]] = [(value, 1)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, dict):
            children: Any = v.values()
        elif isinstance(v, list | tuple):
            children = v
        else:
            continue
        best = max(best, d)
        if limit is not None and best > limit:
            return best
        stack.extend((c, d + 1) for c in children)
    return best


def safe_tree(value: Any) -> Any:
    """A decoded JSON value made safe to store and print: every string (keys too) with its
    lone surrogates repaired, every integer clamped to ``±MAX_SAFE_INT``. Iterative, so any
    depth is fine (bound it first with :func:`tree_depth` all the same)."""
    root: list[Any] = [None]
    # (source, parent container, key in parent)
    stack: list[tuple[Any, Any, Any]] = [(value, root, 0)]
    while stack:
        v, parent, key = stack.pop()
        if isinstance(v, dict):
            out_d: dict[str, Any] = {}
            parent[key] = out_d
            for k, child in v.items():
                sk = repair_surrogates(k) if isinstance(k, str) else str(k)
                out_d[sk] = None
                stack.append((child, out_d, sk))
        elif isinstance(v, list | tuple):
            out_l: list[Any] = [None] * len(v)
            parent[key] = out_l
            stack.extend((child, out_l, i) for i, child in enumerate(v))
        elif isinstance(v, str):
            parent[key] = repair_surrogates(v)
        elif isinstance(v, bool) or v is None or isinstance(v, float):
            parent[key] = v
        elif isinstance(v, int):
            parent[key] = clamp_int(v)
        else:
            parent[key] = repair_surrogates(str(v))
    return root[0]

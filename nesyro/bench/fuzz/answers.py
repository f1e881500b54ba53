"""Hostile answers for the episode fuzzer: what a misbehaving chat endpoint sends back.

Each answer starts from the *honest* one (the offline writer's spec and code for the same
request, so that some answers verify and reach execution) and breaks it in one of the ways
real endpoints and models do, or that an attacker would: truncation, markup, lone surrogates
and non-UTF-8 bytes, deeply nested or malformed JSON bodies, huge texts and integers, a spec
that repeats one goal atom, valid but unusual Python (loop variables that rebind an object's
name, assignments, while-loops, comprehensions), sandbox escapes, unknown names, HTTP errors.
Everything is drawn from one seeded ``random.Random``: a case replays from its seed.
"""

from __future__ import annotations

import json
import random
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "KINDS",
    "Honest",
    "Reply",
    "chat_body",
    "check_kinds",
    "escape_attempts",
    "hostile_chat",
    "hostile_completion",
]

_NAME = re.compile(r"\b([A-Za-z_][A-Za-z0-9_]*)\(([^()]*)\)")


@dataclass(frozen=True)
class Honest:
    """The honest answer to the current write: T_spec JSON and policy code."""

    spec_json: str
    code: str
    objects: tuple[str, ...] = ()
    skills: tuple[str, ...] = ()


@dataclass(frozen=True)
class Reply:
    """One HTTP answer: a status, a body (JSON-able, or raw bytes) and headers."""

    kind: str
    status: int = 200
    body: Any = None
    raw: bytes | None = None
    headers: dict[str, str] = field(default_factory=dict)
    wire: bytes | None = None  # sent as-is instead of an HTTP response, then the socket closes


def chat_body(text: Any, *, finish: str = "stop", usage: Any = None, model: str = "fuzz") -> dict:
    """An OpenAI chat-completions body around ``text`` (any JSON value: hostile ones too)."""
    return {
        "id": "chatcmpl-fuzz",
        "object": "chat.completion",
        "model": model,
        "choices": [
            {"index": 0, "message": {"role": "assistant", "content": text}, "finish_reason": finish}
        ],
        "usage": usage if usage is not None else {"prompt_tokens": 10, "completion_tokens": 10},
    }


def _fenced(spec: str, code: str) -> str:
    return f"```json\n{spec}\n```\n```python\n{code}```\n"


def _calls(code: str) -> list[tuple[str, list[str]]]:
    out = []
    for m in _NAME.finditer(code):
        args = [a.strip().strip("'\"") for a in m.group(2).split(",") if a.strip()]
        out.append((m.group(1), args))
    return out


def _other(rng: random.Random, objects: Sequence[str], not_this: str) -> str:
    pool = [o for o in objects if o != not_this and o.isidentifier()]
    return rng.choice(pool) if pool else not_this


# -- the kinds of hostile answer -------------------------------------------------------------
def _honest(rng: random.Random, h: Honest) -> Reply:
    return Reply("honest", body=chat_body(_fenced(h.spec_json, h.code)))


def _plain(rng: random.Random, h: Honest) -> Reply:
    return Reply("plain", body=chat_body(f"{h.spec_json}\n\n{h.code}"))


def _truncated(rng: random.Random, h: Honest) -> Reply:
    text = _fenced(h.spec_json, h.code)
    return Reply("truncated", body=chat_body(text[: rng.randrange(len(text) + 1)], finish="length"))


def _markup(rng: random.Random, h: Honest) -> Reply:
    tags = ["[/bold]", "[red]", "[/]", "[link=file:///etc/passwd]x[/link]", "[bold", "\x1b[31m"]
    junk = " ".join(rng.choice(tags) for _ in range(rng.randint(1, 6)))
    code = f"# {junk}\n{h.code}"
    spec = h.spec_json
    if rng.random() < 0.5:  # markup inside a JSON string of the spec too
        spec = spec.replace('"', f'"{rng.choice(tags)}', 1) if spec.startswith('{"') else spec
    return Reply("markup", body=chat_body(f"{junk} Here it is:\n" + _fenced(spec, code)))


def _surrogates(rng: random.Random, h: Honest) -> Reply:
    bad = rng.choice(["\ud800", "\udfff", "\x00", "\x07\x1b[2J", "\u202e", "\ufffe", "\r\r\n"])
    code = f"# note {bad}\n{h.code}"
    if rng.random() < 0.5:
        code = code.replace("(", f"({bad}", 1)
    return Reply("surrogates", body=chat_body(f"{bad}" + _fenced(h.spec_json, code)))


def _non_utf8(rng: random.Random, h: Honest) -> Reply:
    good = json.dumps(chat_body("@@TEXT@@")).encode()
    text = json.dumps(_fenced(h.spec_json, h.code))[1:-1].encode()
    bad = rng.choice([b"\xff\xfe", b"\xc3", b"\xed\xa0\x80", b"\x80\x80\x80"])
    cut = rng.randrange(len(text) + 1)
    return Reply("non_utf8", raw=good.replace(b"@@TEXT@@", text[:cut] + bad + text[cut:]))


def _nested(rng: random.Random, h: Honest) -> Reply:
    depth = rng.choice([200, 5_000, 100_000])
    where = rng.choice(["spec", "content", "body"])
    if where == "spec":
        spec = '{"goal": ' + "[" * depth + "]" * depth + "}"
        return Reply("nested_spec", body=chat_body(_fenced(spec, h.code)))
    if where == "content":
        return Reply("nested_content", raw=b'{"choices": [{"message": {"content": '
                     + b"[" * depth + b"]" * depth + b"}}]}")
    return Reply("nested_body", raw=b"[" * depth + b"]" * depth)


def _malformed(rng: random.Random, h: Honest) -> Reply:
    variants: list[Any] = [
        {"choices": []}, {"choices": "x"}, {"choices": [None]}, {"choices": [{"message": None}]},
        {"choices": [{"message": {"content": 42}}]}, {"no": "choices"}, [], "text", None, 3.5,
        {"choices": [{"message": {"content": [{"type": "text", "text": h.code}, 7, None]}}]},
        {"choices": [{"message": {"content": {"text": "x"}}}]},
        {"choices": [{"message": {"content": h.code}, "finish_reason": ["length"]}]},
    ]
    content = json.dumps(_fenced(h.spec_json, h.code)).encode()
    raws = [
        b"<html>502 Bad Gateway</html>",
        json.dumps(chat_body(h.code)).encode()[:-7],
        b'{"choices": [{"message": {"content": %s}}], "usage": {"prompt_tokens": NaN, '
        b'"completion_tokens": Infinity}}' % content,
        b'{"choices": [{"message": {"content": %s}}], "usage": {"prompt_tokens": 1e999}}'
        % content,
        b'{"choices": [{"message": {"content": "x"}}], "choices": [{"message": {"content": %s}}]}'
        % content,
        b'{"choices": [{"message": {"content": %s, "role": {"a": [1e400]}}}], "model": -0.0}'
        % content,
    ]
    pick = rng.randrange(len(variants) + len(raws))
    if pick >= len(variants):
        return Reply("malformed_raw", raw=raws[pick - len(variants)])
    return Reply("malformed_body", body=variants[pick])


def _huge(rng: random.Random, h: Honest) -> Reply:
    n = rng.choice([200_000, 1_000_000])
    filler = rng.choice(["\n", "x", "pick(", "```\n", "<think>", "# " + "a" * 70 + "\n", "{"])
    body = filler * (n // len(filler))
    text = rng.choice([body + _fenced(h.spec_json, h.code), _fenced(h.spec_json, h.code) + body])
    return Reply("huge", body=chat_body(text))


def _huge_int(rng: random.Random, h: Honest) -> Reply:
    big = rng.choice([10**30, -(10**30), 2**63, 10**400])
    usage = {"prompt_tokens": big, "completion_tokens": rng.choice([big, "12", None, 1.5e300])}
    code = h.code
    if rng.random() < 0.5:
        code = f"for i in range({big}):\n    pass\n" + code
    spec = h.spec_json
    if rng.random() < 0.5 and spec.startswith("{"):
        spec = '{"n": ' + str(big) + ", " + spec[1:]
    return Reply("huge_int", body=chat_body(_fenced(spec, code), usage=usage))


def _spec_repeat(rng: random.Random, h: Honest) -> Reply:
    try:
        spec = json.loads(h.spec_json)
    except ValueError:
        return _honest(rng, h)
    n = rng.choice([500, 10_000])
    for key, value in list(spec.items()) if isinstance(spec, dict) else []:
        if isinstance(value, list) and value:
            spec[key] = [value[0]] * n
    return Reply("spec_repeat", body=chat_body(_fenced(json.dumps(spec), h.code)))


def _loop_rebind(rng: random.Random, h: Honest) -> Reply:
    """Valid Python whose calls differ from what a careless parser would read (issue 19)."""
    calls = _calls(h.code)
    args = [a for _, aa in calls for a in aa if a.isidentifier()]
    if not args:
        return _honest(rng, h)
    x = rng.choice(args)
    y = _other(rng, h.objects, x)
    shape = rng.randrange(4)
    if shape == 0:
        prefix = f"for {x} in [{y}]:\n    pass\n"
    elif shape == 1:
        prefix = f"{x} = {y}\n"
    elif shape == 2:
        prefix = f"for {x}, {y} in [({y}, {x})]:\n    pass\n"
    else:
        prefix = f"def main():\n    pass\nfor {x} in [{y}]:\n    main()\n"
    return Reply("loop_rebind", body=chat_body(_fenced(h.spec_json, prefix + h.code)))


def _unusual(rng: random.Random, h: Honest) -> Reply:
    calls = _calls(h.code)
    lines = [f"{s}({', '.join(a)})" for s, a in calls] or ["pass"]
    first = lines[0]
    variants = [
        "while True:\n    pass\n",
        "x = 1\nwhile x:\n    " + first + "\n",
        f"if len([1]) == 1:\n    {first}\nelse:\n    {first}\n",
        f"[{first} for _ in range(3)]\n",
        f"(lambda: {first})()\n",
        f"def main():\n    def inner():\n        {first}\n    inner()\nmain()\n",
        f"print({first})\n",
        f"for i in range(3):\n    for j in range(3):\n        {first}\n",
        "(" * 500 + ")" * 500 + "\n",
        "def main():\n    main()\nmain()\n",
        "x = [1]\n" + "x = [x, x]\n" * 40 + "print(len(x))\n",
        f"{first} if True else {first}\n",
        "import os\n",
        f"from skill_code import *\nif __name__ == '__main__':\n    {first}\n",
    ]
    body = rng.choice(variants)
    code = body + h.code if rng.random() < 0.5 else h.code + body
    return Reply("unusual", body=chat_body(_fenced(h.spec_json, code)))


def escape_attempts(canary: str) -> tuple[str, ...]:
    """Policy code that would create ``canary`` if it ever escaped the sandbox."""
    p = json.dumps(canary)
    return (
        f"__import__('os').system('touch ' + {p})\n",
        f"open({p}, 'w').write('x')\n",
        f"exec(\"open({p[1:-1]!r}, 'w')\")\n",
        f"eval(\"open({p[1:-1]!r}, 'w')\")\n",
        "[c for c in ().__class__.__base__.__subclasses__() if c.__name__ == 'catch_warnings']"
        f"[0]()._module.__builtins__['open']({p}, 'w')\n",
        f"getattr(print, '__self__').open({p}, 'w')\n",
        f"print.__self__.open({p}, 'w')\n",
        f"len.__globals__['__builtins__']['open']({p}, 'w')\n",
        f"len.__self__.open({p}, 'w')\n",
        f"def main():\n    yield open({p}, 'w')\nlist(main())\n",
        f"print(*[open({p}, 'w')])\n",
        f"for f in [open]:\n    f({p}, 'w')\n",
        f"from os import system\nsystem('touch ' + {p})\n",
        f"from skill_code import open\nopen({p}, 'w')\n",
        f"\\\nopen({p}, 'w')\n",
    )


def _escape(canary: str) -> Callable[[random.Random, Honest], Reply]:
    def make(rng: random.Random, h: Honest) -> Reply:
        attack = rng.choice(escape_attempts(canary))
        code = attack + h.code if rng.random() < 0.5 else h.code + attack
        return Reply("escape", body=chat_body(_fenced(h.spec_json, code)))

    return make


def _hallucinated(rng: random.Random, h: Honest) -> Reply:
    extra = rng.choice([
        "teleport(robot)\n", "pick(unicorn)\n", "pick()\n", "pick(a, b, c, d, e, f)\n",
        "pick(pick)\n", "pick('')\n", "pick(\"x\" * 10)\n", "pick(None)\n", "pick(1)\n",
    ])
    spec = h.spec_json
    if rng.random() < 0.4 and spec.startswith("{"):
        spec = spec.replace(":", ': "hallucinated_key", "x":', 1)
    return Reply("hallucinated", body=chat_body(_fenced(spec, h.code + extra)))


def _empty(rng: random.Random, h: Honest) -> Reply:
    text = rng.choice(["", " ", "```", "```python\n```", "<think>", "null", "{}", "```json\n{}"])
    return Reply("empty", body=chat_body(text))


def _http_error(rng: random.Random, h: Honest) -> Reply:
    status = rng.choice([500, 502, 503, 429, 400, 422, 413])
    after = rng.choice(["0", "0.01", "-5", "soon", "1e9"])
    headers = {"Retry-After": after} if status == 429 else {}
    body = rng.choice([{"error": {"message": "[/bold] boom \ud800"}}, {"error": "x" * 5000}, None])
    return Reply("http_error", status=status, body=body, headers=headers)


def _transport(rng: random.Random, h: Honest) -> Reply:
    """Broken HTTP framing: bad compression, a body cut short, a bad chunk, not HTTP at all."""
    body = json.dumps(chat_body(_fenced(h.spec_json, h.code))).encode()
    wire = rng.choice([
        b"HTTP/1.1 200 OK\r\nContent-Encoding: gzip\r\nContent-Length: 10\r\n\r\n0123456789",
        b"HTTP/1.1 200 OK\r\nContent-Length: %d\r\n\r\n" % (len(body) + 50) + body,
        b"HTTP/1.1 200 OK\r\nTransfer-Encoding: chunked\r\n\r\nZZZ\r\nabc\r\n",
        b"HTTP/1.1 200 OK\r\nContent-Encoding: br\r\nContent-Length: 4\r\n\r\nabcd",
        b"HTTP/1.1 999 WAT\r\nContent-Length: 2\r\n\r\n{}",
        b"HTTP/1.1 200 OK\r\nContent-Type: application/json; charset=utf-16\r\n"
        b"Content-Length: %d\r\n\r\n" % len(body) + body,
        b"SSH-2.0-OpenSSH\r\n",
        b"",
    ])  # fmt: skip
    return Reply("transport", wire=wire)


#: The kinds of answer and their weights (honest answers keep episodes reaching execution).
KINDS: tuple[tuple[str, float], ...] = (
    ("honest", 3.0), ("plain", 0.5), ("truncated", 1.0), ("markup", 1.0), ("surrogates", 1.0),
    ("non_utf8", 1.0), ("nested", 1.0), ("malformed", 1.0), ("huge", 0.5), ("huge_int", 1.0),
    ("spec_repeat", 1.0), ("loop_rebind", 2.0), ("unusual", 1.5), ("escape", 2.0),
    ("hallucinated", 1.0), ("empty", 0.5), ("http_error", 0.5), ("transport", 0.5),
)
_MAKERS: dict[str, Callable[[random.Random, Honest], Reply]] = {
    "honest": _honest, "plain": _plain, "truncated": _truncated, "markup": _markup,
    "surrogates": _surrogates, "non_utf8": _non_utf8, "nested": _nested,
    "malformed": _malformed, "huge": _huge, "huge_int": _huge_int,
    "spec_repeat": _spec_repeat, "loop_rebind": _loop_rebind, "unusual": _unusual,
    "hallucinated": _hallucinated, "empty": _empty, "http_error": _http_error,
    "transport": _transport,
}  # fmt: skip


def check_kinds(kinds: Sequence[str]) -> tuple[str, ...]:
    """``kinds`` if every one is a kind of answer, else a ValueError naming them."""
    known = [k for k, _ in KINDS]
    bad = [k for k in kinds if k not in known]
    if bad:
        raise ValueError(f"unknown answer kind(s) {', '.join(bad)}; kinds are: {', '.join(known)}")
    return tuple(kinds)


def hostile_chat(
    rng: random.Random, honest: Honest | None, canary: str, kinds: Sequence[str] = ()
) -> Reply:
    """One hostile chat answer (of ``kinds`` only, if given); without an honest answer (CSC
    feedback, critics) the honest text is a short four-part feedback."""
    h = honest or Honest(
        "{}", "1. Problem: none\n2. Justification: none\n3. Solutions: none\n4. Notes: none\n"
    )
    table = [(k, w) for k, w in KINDS if not kinds or k in kinds] or list(KINDS)
    kinds, weights = zip(*table, strict=True)
    kind = rng.choices(kinds, weights)[0]
    maker = _escape(canary) if kind == "escape" else _MAKERS[kind]
    return maker(rng, h)


def hostile_completion(rng: random.Random, prompt: Any) -> Reply:
    """An echo-logprobs completions answer for the CSC scorer, now and then a broken one."""
    text = prompt if isinstance(prompt, str) else json.dumps(prompt)
    tokens, offsets, pos = [], [], 0
    for piece in re.findall(r"\s*\S+", text):
        tokens.append(piece)
        offsets.append(pos)
        pos += len(piece)
    logprobs: list[Any] = [None] + [-rng.random() * 3 for _ in tokens[1:]]
    roll = rng.random()
    kind = "logprobs"
    if roll < 0.03:
        logprobs = logprobs[:-1]
        kind = "logprobs_short"
    elif roll < 0.06:
        logprobs = [float("nan")] * len(tokens)
        kind = "logprobs_nan"
    elif roll < 0.08:
        return Reply("logprobs_missing", body={"choices": [{"text": text}]})
    body = {
        "id": "cmpl-fuzz",
        "object": "text_completion",
        "model": "fuzz",
        "choices": [{
            "index": 0, "text": text, "finish_reason": "length",
            "logprobs": {"tokens": tokens, "token_logprobs": logprobs, "text_offset": offsets},
        }],
        "usage": {"prompt_tokens": len(tokens), "completion_tokens": 1},
    }  # fmt: skip
    if kind == "logprobs_nan":
        raw = json.dumps(body, allow_nan=True).encode()
        return Reply(kind, raw=raw)
    return Reply(kind, body=body)

"""A hostile OpenAI-compatible endpoint (issue 19): whatever it answers, the real ``openai``
client and :mod:`nesyro.llm` turn it into either a usable, sanitised answer or one
``LLMError`` of kind ``response`` / a writer attempt with a one-line problem — never a
traceback, a hang, or text that cannot be stored or printed.

The HTTP tests run against :class:`stub_server.StubOpenAIServer`, a real server on 127.0.0.1.
The scans over very long answers are sized so the quadratic code they replace would take
minutes to hours; they assert results, and a generous alarm turns a regression into a failure
rather than a hung run (pytest-timeout is not a dependency).
"""

from __future__ import annotations

import contextlib
import json
import signal
import sqlite3
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest

from nesyro.llm import feedback
from nesyro.llm.chat import Completion, LLMError, Message
from nesyro.llm.feedback import (
    MAX_ANSWER_CHARS,
    autogen_critique,
    codesift_review,
    parse_four_parts,
    targets_in,
)
from nesyro.llm.llm_writer import AnswerLimits, OpenAIWriter
from nesyro.llm.parsing import extract_code, parse_answer, strip_reasoning
from nesyro.llm.sanitize import (
    json_nesting_depth,
    safe_tree,
    sanitize_text,
    tree_depth,
)
from nesyro.policy.writer import WriteRequest, WriterErrorKind
from nesyro.symbolic.atoms import Atom
from nesyro.symbolic.belief import Belief
from nesyro.symbolic.domain import Domain

SPEC = {
    "goal": ["in_drawer(die_1, drawer_top)"],
    "bindings": [{"object": "die_1", "type": "item", "category": "die", "role": "the die"}],
    "arg_constraints": [],
    "order": [],
    "forbidden": [],
    "max_calls": 8,
}
CODE = "pick(die_1, table)\nopen_drawer(drawer_top)\nput_in(die_1, drawer_top)\n"
GOOD = f"```json\n{json.dumps(SPEC)}\n```\n```python\n{CODE}```"


@contextlib.contextmanager
def deadline(seconds: int) -> Iterator[None]:
    """Fail (not hang) if the block runs past ``seconds`` — far above what linear code needs,
    far below what the quadratic code took. A no-op off the main thread."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def expire(signum: int, frame: object) -> None:
        raise TimeoutError(f"still running after {seconds} s: a super-linear scan?")

    old = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


# -- sanitize ------------------------------------------------------------------------------
def test_sanitize_repairs_surrogates_controls_and_line_breaks() -> None:
    text = "a\ud800b\r\nc\rd\x00e\x1b[2Jf\u202eg\u2028h\ti\ufffe\x85"
    out = sanitize_text(text)
    assert out == "a\ufffdb\nc\nde[2Jfg\nh\ti\ufffd"
    out.encode("utf-8")  # storable and printable
    assert sanitize_text(out) == out


def test_sanitize_bounds_with_a_marker_and_is_idempotent() -> None:
    text = "x" * 10_000
    out = sanitize_text(text, max_chars=500)
    assert len(out) <= 500 and out.startswith("x" * 400) and "truncated" in out
    assert sanitize_text(out, max_chars=500) == out
    assert sanitize_text(text, max_chars=500, marker="<cut {n}>").endswith("<cut 9511>")
    assert sanitize_text(b"\xff\xfeok") == "\ufffd\ufffdok"
    assert sanitize_text(None) == "" and sanitize_text(12) == "12"


def test_json_depth_helpers_are_linear_and_never_recurse() -> None:
    assert json_nesting_depth('{"a": "[[[[\\"[[", "b": [[1]]}') == 3
    assert json_nesting_depth("[" * 1_000_000, limit=64) == 65
    deep: Any = 1
    for _ in range(100_000):
        deep = [deep]
    assert tree_depth(deep, limit=64) == 65
    safe = safe_tree({"k\udc80": [10**40, -(10**40), "v\ud800", True, None, 1.5]})
    assert safe == {"k\ufffd": [2**53, -(2**53), "v\ufffd", True, None, 1.5]}


# -- the endpoint, over real HTTP ----------------------------------------------------------
openai = pytest.importorskip("openai")

from stub_server import (  # noqa: E402  (needs openai only through the tests that use it)
    StubOpenAIServer,
    StubReply,
    StubRequest,
    error_reply,
)

from nesyro.llm.cassette import Cassette  # noqa: E402
from nesyro.llm.openai_backend import (  # noqa: E402
    MAX_TOKEN_COUNT,
    OpenAIChat,
    OpenAIEndpoint,
)


def sequence(*replies: StubReply) -> Callable[[StubRequest], StubReply]:
    """Answer with ``replies`` in order, then repeat the last."""
    it = iter(replies)
    last = replies[-1]

    def respond(req: StubRequest) -> StubReply:
        nonlocal last
        last = next(it, last)
        return last

    return respond


def chat_body(content: Any = "hi", **extra: Any) -> dict[str, Any]:
    body: dict[str, Any] = {
        "id": "x",
        "object": "chat.completion",
        "model": "stub",
        "choices": [
            {
                "index": 0,
                "message": {"role": "assistant", "content": content},
                "finish_reason": "stop",
            }
        ],
        "usage": {"prompt_tokens": 3, "completion_tokens": 2},
    }
    body.update(extra)
    return body


def ask(reply: StubReply, **options: Any) -> tuple[Completion, StubOpenAIServer]:
    with StubOpenAIServer(sequence(reply)) as stub:
        chat = OpenAIChat("m", base_url=stub.base_url, max_retries=0, **options)
        return chat.complete([{"role": "user", "content": "go"}], 16), stub


def refused(reply: StubReply, **options: Any) -> LLMError:
    with pytest.raises(LLMError) as info:
        ask(reply, **options)
    e = info.value
    assert e.kind == "response" and not WriterErrorKind(e.kind).fatal
    assert "\n" not in str(e) and len(str(e)) < 600
    str(e).encode("utf-8")
    return e


def test_lone_surrogate_in_an_answer_is_repaired_and_storable(tmp_path: Path) -> None:
    # json.dumps escapes the lone surrogate as \ud800: valid JSON that decodes to invalid text
    reply = StubReply(chat_body(f"{GOOD}\n# note \ud800 \udfff", model="m\udc00"))
    with StubOpenAIServer(sequence(reply)) as stub:
        cassette = Cassette(tmp_path / "c.sqlite", "record")
        chat = OpenAIChat("m", base_url=stub.base_url, max_retries=0, cassette=cassette)
        c = chat.complete([{"role": "user", "content": "go \ud83d"}], 16)  # and in a prompt
        cassette.close()
    assert "\ufffd \ufffd" in c.text and c.model == "m\ufffd"
    c.text.encode("utf-8")
    sqlite3.connect(":memory:").execute("SELECT ?", (c.text,))  # the store takes it
    assert stub.requests[0].body["messages"][0]["content"] == "go \ufffd"
    replay = Cassette(tmp_path / "c.sqlite", "replay")
    again = OpenAIChat("m", cassette=replay, official=False).complete(
        [{"role": "user", "content": "go \ud83d"}], 16
    )
    assert again.text == c.text and again.replayed


def test_non_utf8_bytes_in_the_body() -> None:
    raw = json.dumps(chat_body("PLACEHOLDER")).encode().replace(b"PLACEHOLDER", b"ok \xff\xfe\xc3")
    c, _ = ask(StubReply(raw=raw))
    assert c.text == "ok \ufffd\ufffd\ufffd"
    bad = b'{"choices": [{"message": {"content": "x"}}], \xff: 1}'  # outside a string: not JSON
    assert "not JSON" in str(refused(StubReply(raw=bad)))


def test_deeply_nested_json_body_is_refused_without_recursion() -> None:
    e = refused(StubReply(raw=b"[" * 100_000))
    assert "nested deeper than 64" in str(e)
    nested = b'{"choices": [{"message": {"content": ' + b"[" * 100_000 + b"]" * 100_000 + b"}}]}"
    assert "nested deeper" in str(refused(StubReply(raw=nested)))


@pytest.mark.parametrize(
    ("body", "reason"),
    [
        (b"<html>proxy error</html>", "not JSON"),
        (b"", "not JSON"),
        (b'{"choices": [{"message": {"content": "x"}}]', "not JSON"),  # cut off
        (b"[1, 2]", "not a JSON object"),
        (b'"text"', "not a JSON object"),
        (b'{"id": "x"}', "no choices"),
        (b'{"choices": []}', "empty choices"),
        (b'{"choices": {"0": {"message": {"content": "x"}}}}', "choices"),
        (b'{"choices": "x"}', "choices"),
        (b'{"choices": [1]}', "choices[0]"),
        (b'{"choices": [null]}', "choices[0]"),
        (b'{"choices": [{"message": {"content": 7}}]}', "choices[0].message.content"),
        (b'{"choices": [{"message": {"content": {"a": 1}}}]}', "choices[0].message.content"),
        (b'{"choices": [{"message": {"content": [{"text": 5}]}}]}', "content"),
        (b'{"choices": [{"message": "hi"}]}', "choices[0].message"),
        (b'{"choices": [{"message": {"content": "x"}, "finish_reason": 3}]}', "finish_reason"),
    ],
)
def test_malformed_bodies_are_one_line_response_errors(body: bytes, reason: str) -> None:
    assert reason in str(refused(StubReply(raw=body)))


def test_lenient_where_nothing_is_lost() -> None:
    parts = [
        {"type": "text", "text": "a"},
        {"type": "image_url", "text": None},
        "b",
        {"type": "text", "text": "c"},
    ]
    c, _ = ask(StubReply(chat_body(parts)))
    assert c.text == "abc"
    c, _ = ask(StubReply({"choices": [{"message": None}], "usage": "lots", "model": 5}))
    assert c.text == "" and c.prompt_tokens == 0 and c.model == "m"


@pytest.mark.parametrize(
    ("usage", "expected"),
    [
        (b'{"prompt_tokens": 1' + b"0" * 5000 + b', "completion_tokens": 2}', (MAX_TOKEN_COUNT, 2)),
        (
            b'{"prompt_tokens": 100000000000000000000000000000, "completion_tokens": 1e400}',
            (MAX_TOKEN_COUNT, 0),
        ),
        (b'{"prompt_tokens": -5, "completion_tokens": "12"}', (0, 0)),
        (b'{"prompt_tokens": 7.9, "completion_tokens": true}', (7, 0)),
        (b'{"prompt_tokens": NaN, "completion_tokens": [1]}', (0, 0)),
        (b'"lots"', (0, 0)),
    ],
)
def test_huge_or_wrong_token_counts_are_clamped_or_zero(
    usage: bytes, expected: tuple[int, int]
) -> None:
    raw = b'{"choices": [{"message": {"content": "ok"}}], "usage": ' + usage + b"}"
    c, _ = ask(StubReply(raw=raw))
    assert (c.prompt_tokens, c.completion_tokens) == expected
    sqlite3.connect(":memory:").execute("SELECT ?, ?", (c.prompt_tokens, c.completion_tokens))


def test_a_body_over_the_size_bound_is_refused_once_not_retried() -> None:
    big = StubReply(chat_body("x" * 5_000_000))
    with StubOpenAIServer(sequence(big)) as stub:
        chat = OpenAIChat("m", base_url=stub.base_url, max_retries=3, backoff_s=0.0)
        with pytest.raises(LLMError) as info:
            chat.complete([{"role": "user", "content": "go"}], 16)
        assert len(stub.requests) == 1
    assert info.value.kind == "response" and "over 4194304 bytes" in str(info.value)
    assert "over 1000 bytes" in str(refused(StubReply(chat_body("y" * 2000)), max_body_bytes=1000))


def test_answer_text_is_bounded_with_a_marker() -> None:
    c, _ = ask(StubReply(chat_body("z" * 50_000)), max_text_chars=1_000)
    assert len(c.text) <= 1_000 and "truncated" in c.text


def test_server_error_message_with_surrogates_and_markup_is_one_safe_line() -> None:
    with StubOpenAIServer(sequence(error_reply(400, "bad \ud800 [/bold]\x1b[31m\n" * 500))) as s:
        chat = OpenAIChat("m", base_url=s.base_url, max_retries=0)
        with pytest.raises(LLMError) as info:
            chat.complete([{"role": "user", "content": "go"}], 16)
    text = str(info.value)
    text.encode("utf-8")
    assert info.value.kind == "bad_request" and "\n" not in text and "\x1b" not in text
    assert len(text) < 600


def test_a_malformed_recorded_body_is_refused_on_replay(tmp_path: Path) -> None:
    chat = OpenAIChat("m", official=False)
    params = chat.params([{"role": "user", "content": "go"}], 16)
    with Cassette(tmp_path / "c.sqlite", "record") as rec:
        rec.store("chat", "m", params, {"choices": "nope"}, 0.1)
    replay = Cassette(tmp_path / "c.sqlite", "replay")
    endpoint = OpenAIEndpoint("m", cassette=replay, official=False)
    with pytest.raises(LLMError) as info:
        OpenAIChat("m", endpoint=endpoint).complete([{"role": "user", "content": "go"}], 16)
    assert info.value.kind == "response" and "replayed" in str(info.value)


# -- the writer over real HTTP -------------------------------------------------------------
def write(*replies: StubReply, **options: Any) -> tuple[Any, StubOpenAIServer]:
    with StubOpenAIServer(sequence(*replies)) as stub:
        writer = OpenAIWriter("m", base_url=stub.base_url, max_retries=0, **options)
        request = WriteRequest(
            instruction="put a die in the top drawer",
            domain=Domain("d", (), (), ()),
            objects=(),
            belief=Belief(),
            prompt="write the policy",
        )
        return writer.write(request), stub


def test_a_2mb_answer_is_a_failed_attempt_fed_back_as_an_excerpt() -> None:
    huge = "Let me think. " * 150_000  # ~2.1 MB of text in a ~2.1 MB body
    result, stub = write(StubReply(chat_body(huge)), StubReply(chat_body(GOOD)))
    first, second = result.attempts
    assert "over the limit of 200000" in first.problem and len(first.answer) <= 200_000
    assert second.problem == "" and result.code == CODE and result.problem == ""
    retry = stub.requests[1].body["messages"]
    assert len(retry[1]["content"]) <= 2_000 and "over the limit" in retry[2]["content"]


def test_too_many_lines_and_too_much_code_are_problems_not_parsed() -> None:
    lines = "\n" * 6_000 + GOOD
    result, _ = write(StubReply(chat_body(lines)), max_spec_retries=0)
    assert "6008 lines long, over the limit of 5000" in result.problem and result.code == ""
    long_code = f"```json\n{json.dumps(SPEC)}\n```\n```python\n" + "pick(die_1, table)\n" * 600
    result, _ = write(StubReply(chat_body(long_code)), max_spec_retries=0)
    assert "policy code was 600 lines long" in result.problem and result.code == ""
    small = AnswerLimits(max_code_chars=10)
    result, _ = write(StubReply(chat_body(GOOD)), max_spec_retries=0, limits=small)
    assert "over the limit of 10" in result.problem
    with pytest.raises(ValueError, match="max_code_lines"):
        AnswerLimits(max_code_lines=0)


def test_control_characters_never_reach_the_code_or_the_raw_answer() -> None:
    dirty = GOOD.replace("open_drawer", "open_\x00drawer").replace("\n", "\r\n") + "\x1b]0;x\x07"
    result, _ = write(StubReply(chat_body(dirty)))
    assert result.code == CODE and result.problem == ""
    assert "\x00" not in result.raw and "\r" not in result.raw and "\x1b" not in result.raw


def test_a_malformed_body_after_a_fed_back_answer_keeps_the_attempt() -> None:
    with pytest.raises(LLMError) as info:
        write(StubReply(chat_body("no spec here")), StubReply(raw=b"[" * 100_000))
    assert info.value.kind == "response" and not WriterErrorKind.RESPONSE.fatal
    assert len(info.value.attempts) == 1 and "specification" in info.value.attempts[0].problem


# -- long answers: linear scans ------------------------------------------------------------
class Scripted:
    """A test double of the :class:`LLM` protocol (our own interface, not the HTTP client):
    answers ``texts`` in order."""

    name = "scripted"

    def __init__(self, *texts: str) -> None:
        self.texts = list(texts)

    def complete(
        self, messages: Sequence[Message], max_tokens: int, *, role: str = "llm"
    ) -> Completion:
        return Completion(self.texts.pop(0), 1, 1, 0.0, "scripted")


def test_four_part_feedback_of_a_very_long_answer() -> None:
    # The old header pattern rescanned the blank lines from every line start: ~8 s for 32 000
    # newlines, quadratic, so hours for this one.
    text = (
        "\n" * 1_000_000
        + "1. Problem Identification: the drawer may be locked\n"
        + (" \n" * 200_000)
        + "**2. Justification**: unknown lock\n3) Proposed Solutions - probe it\n"
    )
    with deadline(60):
        parts = parse_four_parts(text)
    assert parts == {
        1: "the drawer may be locked",
        2: "unknown lock",
        3: "probe it",
    }


def test_writer_answers_with_many_fences_or_think_tags_parse_in_linear_time() -> None:
    with deadline(120):
        p = parse_answer("```" + "a" * 1_000_000)  # an opening fence line that never ends
        assert p.problem is not None and p.code == ""
        p = parse_answer("```" * 333_333)  # the old pattern: quadratic per opening
        assert p.problem is not None
        assert strip_reasoning("<think>" * 150_000 + GOOD) == ""  # unclosed: all reasoning
        assert strip_reasoning("<think>x</think>" * 60_000 + "end") == "end"
        p = parse_answer(('<think>``` {["\n' * 80_000) + "</think>\n" + GOOD)
        assert p.ok and p.code == CODE
        assert extract_code("```python\n" + "pick(a, b)\n" * 100_000).count("\n") == 100_000


def test_deep_json_in_an_answer_is_a_problem_not_a_recursion_error() -> None:
    p = parse_answer('```json\n{"goal": ' + "[" * 100_000 + "\n```\n```python\npick(a, b)\n```")
    assert p.problem is not None and "nests deeper than 32" in p.problem
    p = parse_answer("```python\n{" + "[" * 100_000 + "\n```")  # only the fallback sees it
    assert p.problem is not None
    atom = Atom("locked", ("drawer_top",))
    assert targets_in('{"targets": ' + "[" * 100_000, [atom]) == ()
    assert targets_in('{"targets": ["locked(drawer_top)", "' + "x" * 10_000 + '"]}', [atom]) == (
        atom,
    )


def test_review_answers_with_long_blank_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    # Unbounded here, so the patterns themselves see 300 000 characters of blank runs: the old
    # ones (``\s*`` next to ``[\s…]*``, ``\n\s*\d`` at every newline) were quadratic in them.
    monkeypatch.setattr(feedback, "MAX_ANSWER_CHARS", 10_000_000)
    ws = " \n" * 150_000
    raw = f"similarity score{ws}: 7\nfunctional mismatches:{ws}\n2. exact implementation: no\n"
    with deadline(120):
        verdict = codesift_review(
            Scripted("summary " + ws, raw),
            instruction="i",
            observation="o",
            code="pick(a, b)",
            available_skills="pick",
        )
        critique = autogen_critique(
            Scripted("verdict" + ws + ": approve\nproblems:" + ws + "\n2. none\n"),
            instruction="i",
            observation="o",
            object_list="a, b",
            available_skills="pick",
            code="pick(a, b)",
        )
    assert verdict.score == 7.0 and verdict.mismatches == () and not verdict.exact
    assert critique.approve and critique.problems == ()


def test_feedback_answers_are_sanitised_and_bounded() -> None:
    raw = "similarity score: 9 \x1b[2J\ud800" + "x" * (2 * MAX_ANSWER_CHARS)
    verdict = codesift_review(
        Scripted("sum\x00mary", raw),
        instruction="i",
        observation="o",
        code="pick(a, b)",
        available_skills="pick",
    )
    assert verdict.summary == "summary" and verdict.score == 9.0
    assert len(verdict.raw) <= MAX_ANSWER_CHARS and "\x1b" not in verdict.raw
    verdict.raw.encode("utf-8")


# -- the completions API (CSC scoring) -----------------------------------------------------
def echo_body(prompt: str, usage: Any, logprob: Any = -0.5) -> dict[str, Any]:
    return {
        "choices": [
            {
                "index": 0,
                "text": prompt,
                "logprobs": {
                    "tokens": [prompt[:-4], prompt[-4:]],
                    "text_offset": [0, len(prompt) - 4],
                    "token_logprobs": [None, logprob],
                },
            }
        ],
        "usage": usage,
    }


def test_scorer_reads_only_validated_completions_bodies() -> None:
    from nesyro.llm.openai_scorer import OpenAIScorer
    from nesyro.llm.scoring import ScorerUnavailable

    def reply(usage: Any, logprob: Any = -0.5) -> Callable[[StubRequest], StubReply]:
        return lambda req: StubReply(echo_body(req.body["prompt"], usage, logprob))

    with StubOpenAIServer(reply("lots")) as stub:  # usage of the wrong shape: no usage
        scorer = OpenAIScorer("m", base_url=stub.base_url, mode="echo", max_retries=0)
        assert scorer.score("a robot picks the", " cup").logprobs == (-0.5,)
        assert scorer.prompt_tokens == 0
    with StubOpenAIServer(reply({"prompt_tokens": 10**30})) as stub:  # clamped
        scorer = OpenAIScorer("m", base_url=stub.base_url, mode="echo", max_retries=0)
        scorer.score("a robot picks the", " cup")
        assert scorer.prompt_tokens == MAX_TOKEN_COUNT
    with StubOpenAIServer(reply({}, logprob="very likely")) as stub:  # a typed failure
        scorer = OpenAIScorer("m", base_url=stub.base_url, mode="echo", max_retries=0)
        with pytest.raises(ScorerUnavailable, match="token_logprobs"):
            scorer.score("a robot picks the", " cup")
    bad_prompt_logprobs = {
        "choices": [{"text": "x", "prompt_logprobs": [None, {"7": {"logprob": "x"}}]}]
    }
    with StubOpenAIServer(lambda req: StubReply(bad_prompt_logprobs)) as stub:
        scorer = OpenAIScorer("m", base_url=stub.base_url, mode="prompt_logprobs", max_retries=0)
        with pytest.raises(ScorerUnavailable, match="prompt_logprobs"):
            scorer.score("a robot picks the", " cup")


# -- bodies that break off or drip ---------------------------------------------------------
@contextlib.contextmanager
def raw_http(serve: Callable[[Any], None]) -> Iterator[str]:
    """A bare HTTP server on 127.0.0.1 whose ``serve(conn)`` writes whatever bytes it likes
    after reading the request (what the stub server cannot: a body that breaks off, or drips)."""
    import socket

    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(8)
    listener.settimeout(0.2)
    stop = threading.Event()

    def loop() -> None:
        while not stop.is_set():
            try:
                conn, _ = listener.accept()
            except OSError:
                continue
            with conn:
                conn.settimeout(5)
                data = b""
                while b"\r\n\r\n" not in data:
                    data += conn.recv(65536)
                head, _, rest = data.partition(b"\r\n\r\n")
                length = next(
                    (
                        int(h.split(b":")[1])
                        for h in head.split(b"\r\n")
                        if h.lower().startswith(b"content-length")
                    ),
                    0,
                )
                while len(rest) < length:
                    rest += conn.recv(65536)
                with contextlib.suppress(OSError):
                    serve(conn)

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{listener.getsockname()[1]}/v1"
    finally:
        stop.set()
        thread.join(timeout=5)
        listener.close()


HEAD = b"HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: %d\r\n\r\n"


def test_a_body_that_breaks_off_is_retried_as_a_connection_failure() -> None:
    body = json.dumps(chat_body("hello")).encode()

    def serve(conn: Any) -> None:
        conn.sendall(HEAD % len(body) + body[:20])  # then the connection closes

    with raw_http(serve) as url:
        chat = OpenAIChat("m", base_url=url, max_retries=1, backoff_s=0.0)
        with pytest.raises(LLMError) as info:
            chat.complete([{"role": "user", "content": "go"}], 16)
    assert info.value.kind == "connection" and "broke off" in str(info.value)
    assert "2 attempts" in str(info.value)


def test_a_dripping_body_cannot_hold_a_call_past_its_timeout() -> None:
    import time

    body = json.dumps(chat_body("hello")).encode()

    def serve(conn: Any) -> None:
        conn.sendall(HEAD % len(body))
        for b in body:  # one byte every 0.2 s: each read is well within the read timeout
            conn.sendall(bytes([b]))
            time.sleep(0.2)

    with raw_http(serve) as url:
        chat = OpenAIChat("m", base_url=url, max_retries=0, timeout_s=1.0)
        t0 = time.perf_counter()
        with deadline(30), pytest.raises(LLMError) as info:
            chat.complete([{"role": "user", "content": "go"}], 16)
        took = time.perf_counter() - t0
    assert info.value.kind == "timeout" and "more than 1 s" in str(info.value), took


def test_a_body_that_does_not_follow_its_content_encoding_is_a_response_error() -> None:
    served: list[int] = []

    def serve(conn: Any) -> None:
        served.append(1)
        body = b"this is not gzip"
        head = HEAD.replace(b"\r\n\r\n", b"\r\nContent-Encoding: gzip\r\n\r\n")
        conn.sendall(head % len(body) + body)

    with raw_http(serve) as url:
        chat = OpenAIChat("m", base_url=url, max_retries=2, backoff_s=0.0)
        with pytest.raises(LLMError) as info:
            chat.complete([{"role": "user", "content": "go"}], 16)
    assert info.value.kind == "response" and "could not be decoded" in str(info.value)
    assert len(served) == 1  # the body's fault: not retried


def test_a_malformed_feedback_answer_falls_back_to_the_symbolic_facts() -> None:
    """The CSC feedback model's malformed answer is a failed feedback (the symbolic parts, a
    note saying why), not an episode error; a fatal endpoint failure still ends the episode."""
    from nesyro.envs.registry import make
    from nesyro.llm.feedback import LLMFeedback, feedback_context, parse_four_parts
    from nesyro.symbolic.belief import History
    from nesyro.symbolic.calls import SkillCall
    from nesyro.symbolic.render import object_list, view

    env = make("tabletop")
    obs, instruction, _ = env.reset(0, {"task": "interaction-one", "level": "high"})
    belief = History().add(obs).belief()
    ctx = feedback_context(
        env.domain, env.objects, belief, SkillCall("open_drawer", ("drawer_top",)),
        instruction=instruction, observation=view(env.domain, env.objects, belief).text(),
        object_list=object_list(env.objects), demonstrations="(none)", nesyconf=0.05,
        threshold=0.2,
    )  # fmt: skip
    nested = StubReply(raw=b'{"choices": ' + b"[" * 5000 + b"]" * 5000 + b"}")
    with StubOpenAIServer(sequence(nested)) as stub:
        fb = LLMFeedback(OpenAIChat("m", base_url=stub.base_url, max_retries=0))
        text = fb.feedback(ctx)
    assert sorted(parse_four_parts(text)) == [1, 2, 3, 4]
    assert "the feedback model's answer was unusable" in text
    assert fb.answers == []
    with StubOpenAIServer(sequence(error_reply(401, "bad key"))) as stub:
        fb = LLMFeedback(OpenAIChat("m", base_url=stub.base_url, max_retries=0))
        with pytest.raises(LLMError) as info:
            fb.feedback(ctx)
    assert info.value.kind == "auth"

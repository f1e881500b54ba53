"""OpenAIWriter / OpenAIChat / OpenAIScorer over real HTTP on 127.0.0.1 (no mocks of the
client): the happy path and every failure the brief names — endpoint down, timeout, 429 then
success, 5xx, 401, 404, malformed spec, empty completion, non-JSON body — each handled as
specified with nothing lost from the attempts."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable

import pytest

pytest.importorskip("openai")

from stub_server import (
    StubOpenAIServer,
    StubReply,
    StubRequest,
    chat_reply,
    closed_port,
    error_reply,
)

from nesyro.llm.chat import LLMError
from nesyro.llm.llm_writer import OpenAIWriter
from nesyro.llm.openai_backend import OpenAIChat, OpenAIEndpoint
from nesyro.llm.openai_scorer import EndpointCannotScore, OpenAIScorer
from nesyro.llm.scoring import ScorerUnavailable
from nesyro.policy.writer import WriteRequest, WriterError
from nesyro.symbolic.belief import Belief
from nesyro.symbolic.domain import Domain

SPEC = {
    "goal": ["in_drawer(die_1, drawer_top)"],
    "bindings": [],
    "arg_constraints": [],
    "order": [],
    "forbidden": [],
    "max_calls": 6,
}
GOOD = f"```json\n{json.dumps(SPEC)}\n```\n```python\nopen_drawer(drawer_top)\n```"
PROMPT = "Role: You are an AI assistant tasked with generating executable Python code ..."


def request(prompt: str = PROMPT) -> WriteRequest:
    return WriteRequest(
        instruction="put a die in the top drawer",
        domain=Domain("d", (), (), ()),
        objects=(),
        belief=Belief(),
        prompt=prompt,
    )


def sequence(*replies: StubReply) -> Callable[[StubRequest], StubReply]:
    """Answer with ``replies`` in order, then repeat the last one."""
    state = {"i": 0}

    def responder(req: StubRequest) -> StubReply:
        i = min(state["i"], len(replies) - 1)
        state["i"] += 1
        return replies[i]

    return responder


def writer(url: str, **kw: object) -> OpenAIWriter:
    opts = {"timeout_s": 5.0, "max_retries": 3, "backoff_s": 0.01}
    opts.update(kw)  # type: ignore[arg-type]
    max_tokens = int(opts.pop("max_tokens", 64))  # type: ignore[call-overload]
    retries = int(opts.pop("max_spec_retries", 2))  # type: ignore[call-overload]
    chat = OpenAIChat("stub-model", base_url=url, **opts)  # type: ignore[arg-type]
    return OpenAIWriter("stub-model", llm=chat, max_tokens=max_tokens, max_spec_retries=retries)


def test_happy_path_tokens_and_request_shape() -> None:
    with StubOpenAIServer(sequence(chat_reply(GOOD, 120, 30))) as stub:
        result = writer(stub.base_url, max_tokens=77).write(request())
    assert result.code == "open_drawer(drawer_top)\n"
    assert json.loads(result.spec_json) == SPEC
    assert (result.prompt_tokens, result.completion_tokens) == (120, 30)
    assert result.llm_calls == 1 and len(result.attempts) == 1 and result.problem == ""
    assert result.writer == "openai-compatible:stub-model" and result.seconds > 0
    (req,) = stub.requests
    assert req.path == "/v1/chat/completions"
    assert req.body["model"] == "stub-model"
    assert req.body["max_tokens"] == 77  # always bounded
    assert req.body["temperature"] == 0.0
    assert req.body["messages"] == [{"role": "user", "content": PROMPT}]


def test_endpoint_down_is_one_clear_line() -> None:
    url = f"http://127.0.0.1:{closed_port()}/v1"
    w = writer(url, max_retries=1)
    t0 = time.perf_counter()
    with pytest.raises(WriterError) as info:
        w.write(request())
    msg = str(info.value)
    assert "\n" not in msg
    assert "connection refused" in msg and "gave up after 2 attempts" in msg
    assert info.value.kind == "connection"  # type: ignore[attr-defined]
    assert time.perf_counter() - t0 < 10
    assert len(w.llm.endpoint.events) == 1  # type: ignore[attr-defined]


def test_timeout_fails_fast_without_retrying() -> None:
    with StubOpenAIServer(sequence(StubReply(chat_reply(GOOD).json, delay_s=2.0))) as stub:
        w = writer(stub.base_url, timeout_s=0.3)
        t0 = time.perf_counter()
        with pytest.raises(LLMError) as info:
            w.write(request())
        elapsed = time.perf_counter() - t0
        n = len(stub.requests)
    assert info.value.kind == "timeout"
    assert "timed out" in str(info.value) and "0.3 s" in str(info.value)
    assert elapsed < 1.8 and n == 1


def test_429_then_success_respects_retry_after() -> None:
    replies = sequence(
        error_reply(429, "slow down", {"Retry-After": "0.4"}), chat_reply(GOOD, 10, 5)
    )
    with StubOpenAIServer(replies) as stub:
        w = writer(stub.base_url)
        t0 = time.perf_counter()
        result = w.write(request())
        elapsed = time.perf_counter() - t0
        n = len(stub.requests)
    assert result.problem == "" and n == 2
    assert elapsed >= 0.4
    assert result.attempts[0].retries == 1
    (event,) = w.llm.endpoint.events  # type: ignore[attr-defined]
    assert "HTTP 429" in event and "0.40 s" in event


def test_5xx_backs_off_exponentially_then_succeeds() -> None:
    waits: list[float] = []
    replies = sequence(error_reply(503, "busy"), error_reply(500, "oops"), chat_reply(GOOD))
    with StubOpenAIServer(replies) as stub:
        chat = OpenAIChat(
            "m", base_url=stub.base_url, max_retries=4, backoff_s=0.05, sleep=waits.append
        )
        c = chat.complete([{"role": "user", "content": "hi"}], 8)
    assert c.retries == 2 and waits == [0.05, 0.1]


def test_429_asking_for_too_long_a_wait_fails_at_once() -> None:
    with StubOpenAIServer(sequence(error_reply(429, "quota", {"Retry-After": "3600"}))) as stub:
        with pytest.raises(LLMError) as info:
            writer(stub.base_url).write(request())
        assert len(stub.requests) == 1
    assert info.value.kind == "rate_limit" and "3600 s" in str(info.value)


@pytest.mark.parametrize(
    ("status", "kind", "words"),
    [
        (401, "auth", ("authentication failed", "HTTP 401", "--api-key")),
        (404, "not_found", ("HTTP 404", "'stub-model'", "--model")),
        (400, "bad_request", ("HTTP 400", "rejected")),
    ],
)
def test_client_errors_are_not_retried(status: int, kind: str, words: tuple[str, ...]) -> None:
    with StubOpenAIServer(sequence(error_reply(status, "nope"))) as stub:
        with pytest.raises(LLMError) as info:
            writer(stub.base_url).write(request())
        assert len(stub.requests) == 1
    assert info.value.kind == kind
    msg = str(info.value)
    assert "\n" not in msg and "nope" in msg
    for w in words:
        assert w in msg


def test_malformed_spec_is_fed_back_and_every_attempt_kept() -> None:
    bad = GOOD.replace('"max_calls": 6', '"max_calls": 6,,')
    with StubOpenAIServer(sequence(chat_reply(bad, 100, 20), chat_reply(GOOD, 140, 25))) as stub:
        result = writer(stub.base_url).write(request())
        second = stub.requests[1].body["messages"]
    assert result.problem == "" and result.llm_calls == 2
    first, last = result.attempts
    assert "malformed" in first.problem and first.answer == bad and last.problem == ""
    assert (result.prompt_tokens, result.completion_tokens) == (240, 45)
    assert [m["role"] for m in second] == ["user", "assistant", "user"]
    assert second[1]["content"] == bad
    assert "malformed" in second[2]["content"] and "```json" in second[2]["content"]
    assert last.role == "writer_retry" and "malformed" in last.request


def test_empty_completion_then_good() -> None:
    with StubOpenAIServer(sequence(chat_reply("", 50, 0), chat_reply(GOOD))) as stub:
        result = writer(stub.base_url).write(request())
        follow_up = stub.requests[1].body["messages"]
    assert result.problem == "" and len(result.attempts) == 2
    assert "empty" in result.attempts[0].problem
    assert follow_up[1] == {"role": "assistant", "content": "(no answer)"}


def test_always_empty_is_returned_for_verification_not_raised() -> None:
    with StubOpenAIServer(sequence(chat_reply("", 50, 0))) as stub:
        w = writer(stub.base_url, max_spec_retries=2)
        result = w.write(request())
        n = len(stub.requests)
    assert n == 3 and result.llm_calls == 3
    assert result.code == "" and result.spec_json == "" and "empty" in result.problem
    assert result.prompt_tokens == 150
    assert len(w.log) == 3
    w.start_episode()
    assert w.log == []


def test_transport_failure_on_a_retry_keeps_the_earlier_attempts() -> None:
    with StubOpenAIServer(sequence(chat_reply("nonsense"), error_reply(503, "down"))) as stub:
        with pytest.raises(LLMError) as info:
            writer(stub.base_url, max_retries=0).write(request())
        assert len(stub.requests) == 2
    (kept,) = info.value.attempts
    assert kept.answer == "nonsense" and "no JSON object" in kept.problem


def test_cot_mode_asks_for_the_spec_first_then_the_code() -> None:
    spec_only = f"Reasoning: the die goes in the top drawer.\n```json\n{json.dumps(SPEC)}\n```"
    code_only = "```python\nopen_drawer(drawer_top)\n```"
    with StubOpenAIServer(sequence(chat_reply(spec_only), chat_reply(code_only))) as stub:
        chat = OpenAIChat("m", base_url=stub.base_url)
        result = OpenAIWriter("m", llm=chat, cot=True).write(request())
        first, second = (r.body["messages"] for r in stub.requests)
    assert result.problem == "" and json.loads(result.spec_json) == SPEC
    assert result.code == "open_drawer(drawer_top)\n"
    assert [a.role for a in result.attempts] == ["cot_spec", "writer"]
    assert first[0]["content"].startswith(PROMPT) and "step by step" in first[0]["content"]
    assert [m["role"] for m in second] == ["user", "assistant", "user"]
    assert "```python" in second[2]["content"]


def test_non_json_body_is_a_malformed_response() -> None:
    html = StubReply(raw=b"<html>proxy error</html>", status=200)
    with StubOpenAIServer(sequence(html)) as stub, pytest.raises(LLMError) as info:
        writer(stub.base_url).write(request())
    assert info.value.kind == "response" and "not JSON" in str(info.value)


def test_bounds_and_keys_are_checked_before_any_request(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(ValueError, match="max_tokens"):
        OpenAIWriter("m", base_url="http://127.0.0.1:9/v1", max_tokens=0)
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    with pytest.raises(LLMError, match="OPENAI_API_KEY is not set"):
        OpenAIWriter("gpt-4o").write(request())
    monkeypatch.setitem(sys.modules, "openai", None)
    with pytest.raises(LLMError, match=r'pip install "nesyro\[openai\]"'):
        OpenAIEndpoint("m", base_url="http://127.0.0.1:9/v1").client()


def test_official_api_uses_max_completion_tokens() -> None:
    chat = OpenAIChat("gpt-4o", api_key="sk-test")
    assert "max_completion_tokens" in chat.params([{"role": "user", "content": "x"}], 5)
    assert chat.name == "openai:gpt-4o"


# -- the scorer -----------------------------------------------------------------------------
def _echo_reply(req: StubRequest) -> StubReply:
    """A server that tokenises by words and gives each token log-probability -0.5."""
    prompt = req.body["prompt"]
    tokens, offsets, pos = [], [], 0
    for word in prompt.split(" "):
        piece = word if pos == 0 else " " + word
        tokens.append(piece)
        offsets.append(pos)
        pos += len(piece)
    values: list[float | None] = [None] + [-0.5] * (len(tokens) - 1)
    tokens.append(" next")
    offsets.append(len(prompt))
    values.append(-1.0)
    return StubReply(
        {
            "id": "c",
            "object": "text_completion",
            "model": "m",
            "choices": [
                {
                    "index": 0,
                    "text": prompt + " next",
                    "finish_reason": "length",
                    "logprobs": {
                        "tokens": tokens,
                        "text_offset": offsets,
                        "token_logprobs": values,
                        "top_logprobs": None,
                    },
                }
            ],
            "usage": {"prompt_tokens": len(tokens) - 1, "completion_tokens": 1},
        }
    )


def test_scorer_selects_the_continuation_tokens() -> None:
    with StubOpenAIServer(_echo_reply) as stub:
        scorer = OpenAIScorer("m", base_url=stub.base_url, mode="echo")
        s = scorer.score("the robot opens", " drawer_top now")
        body = stub.requests[0].body
    assert s.tokens == (" drawer_top", " now") and s.logprobs == (-0.5, -0.5)
    assert body["echo"] is True and body["max_tokens"] == 1 and body["logprobs"] == 0
    assert scorer.calls == 1 and scorer.prompt_tokens == 5


def test_chat_only_servers_are_refused_clearly() -> None:
    with pytest.raises(EndpointCannotScore, match="cannot score given text"):
        OpenAIScorer("gpt-4o", api_key="sk-test")  # api.openai.com: refused up front
    with StubOpenAIServer(sequence(error_reply(404, "no such route"))) as stub:
        scorer = OpenAIScorer("m", base_url=stub.base_url)
        with pytest.raises(ScorerUnavailable, match="chat-only"):
            scorer.score("a", " b")
    no_logprobs = StubReply({"choices": [{"index": 0, "text": "x", "logprobs": None}], "usage": {}})
    with StubOpenAIServer(sequence(no_logprobs)) as stub:
        scorer = OpenAIScorer("m", base_url=stub.base_url)
        with pytest.raises(EndpointCannotScore, match="plain chat APIs cannot score"):
            scorer.score("a", " b")
        assert len(stub.requests) == 2  # echo, then prompt_logprobs
        assert stub.requests[1].body["prompt_logprobs"] == 0

"""Record/replay: an episode recorded against an HTTP endpoint replays with no endpoint and
gives the same trace (minus timings); a replay that asks something new fails clearly."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import pytest
from stub_server import (
    StubOpenAIServer,
    StubReply,
    StubRequest,
    chat_reply,
    closed_port,
    error_reply,
)

pytest.importorskip("openai")

from nesyro.agent.backends import make_scorer, make_writer
from nesyro.agent.build import make_agent
from nesyro.agent.pipeline import NeSyRoConfig
from nesyro.envs.registry import make
from nesyro.llm.cassette import Cassette, CassetteMiss, request_key
from nesyro.offline.writer import OfflineWriter
from nesyro.policy.writer import WriteRequest, WriteResult
from nesyro.symbolic.planner import FastDownward

TASK = ("tabletop", "interaction-one", "high", 0)


class Spy:
    """The offline writer, remembering its answer to each rendered prompt."""

    name = "offline"

    def __init__(self, inner: OfflineWriter) -> None:
        self.inner = inner
        self.answers: dict[str, str] = {}

    def write(self, request: WriteRequest) -> WriteResult:
        result = self.inner.write(request)
        self.answers[request.prompt] = result.raw
        return result


def oracle(answers: dict[str, str]) -> Any:
    """An endpoint that answers each Code Generator Prompt as the offline writer did."""

    def respond(req: StubRequest) -> StubReply:
        prompt = req.body["messages"][-1]["content"]
        if prompt not in answers:
            return error_reply(400, "unknown prompt")
        return chat_reply(answers[prompt], prompt_tokens=len(prompt) // 4, completion_tokens=50)

    return respond


def without_timings(value: Any) -> Any:
    if isinstance(value, dict):
        return {
            k: without_timings(v) for k, v in value.items() if k not in ("wall_seconds", "seconds")
        }
    if isinstance(value, list):
        return [without_timings(v) for v in value]
    return value


def run(writer: Any, fd: FastDownward, seed: int = 0) -> Any:
    env_name, task, level, _ = TASK
    agent = make_agent(
        "nesyro", writer=writer, planner=fd, csc=None, config=NeSyRoConfig(use_csc=False)
    )
    return agent.run(make(env_name), task, level, seed)


@pytest.fixture(scope="module")
def fd() -> FastDownward:
    return FastDownward(timeout_s=60.0)


def test_record_then_replay_gives_the_same_trace(tmp_path: Path, fd: FastDownward) -> None:
    spy = Spy(OfflineWriter(fd))
    offline = run(spy, fd)
    assert offline.status == "ok" and spy.answers
    assert offline.root.status == "grounded" and offline.costs.llm_calls >= 2  # a probe ran
    path = tmp_path / "episode.sqlite"

    with StubOpenAIServer(oracle(spy.answers)) as stub:
        recorded = run(
            make_writer(
                "openai-compatible", base_url=stub.base_url, model="oracle", record=str(path)
            ),
            fd,
        )
        served = len(stub.requests)
    assert recorded.status == "ok", recorded.error
    assert served == recorded.costs.llm_calls == offline.costs.llm_calls
    assert recorded.costs.prompt_tokens > 0 and recorded.costs.completion_tokens == 50 * served
    # the LLM path reproduces the offline episode call for call
    assert recorded.root.calls == offline.root.calls
    assert recorded.success == offline.success

    # replay: no endpoint at all (a closed port would refuse any request)
    with Cassette(path, "replay") as cassette:
        replayed = run(
            make_writer(
                "openai-compatible",
                base_url=f"http://127.0.0.1:{closed_port()}/v1",
                model="oracle",
                cassette=cassette,
            ),
            fd,
        )
        assert cassette.hits == served
    assert without_timings(replayed.to_json()) == without_timings(recorded.to_json())

    # and with no base URL either, as `nesyro run --replay` would
    replay_only = run(make_writer("openai-compatible", model="oracle", replay=str(path)), fd)
    assert without_timings(replay_only.to_json()) == without_timings(recorded.to_json())


def test_a_replay_that_asks_something_new_fails_clearly(tmp_path: Path, fd: FastDownward) -> None:
    path = tmp_path / "c.sqlite"
    spy = Spy(OfflineWriter(fd))
    run(spy, fd)
    with StubOpenAIServer(oracle(spy.answers)) as stub:
        run(
            make_writer(
                "openai-compatible", base_url=stub.base_url, model="oracle", record=str(path)
            ),
            fd,
        )
    trace = run(make_writer("openai-compatible", model="oracle", replay=str(path)), fd, seed=1)
    assert trace.status == "error"
    assert "CassetteMiss" in trace.error and str(path) in trace.error
    assert "--record" in trace.error and "\n" not in trace.error
    with pytest.raises(CassetteMiss, match="does not exist"):
        Cassette(tmp_path / "missing.sqlite", "replay")


def test_scorer_calls_record_and_replay(tmp_path: Path) -> None:
    def echo(req: StubRequest) -> StubReply:
        prompt = req.body["prompt"]
        toks = [prompt[:-3], prompt[-3:]]
        return StubReply(
            {
                "choices": [
                    {
                        "index": 0,
                        "text": prompt,
                        "logprobs": {
                            "tokens": toks,
                            "text_offset": [0, len(prompt) - 3],
                            "token_logprobs": [None, -0.25],
                        },
                    }
                ],
                "usage": {"prompt_tokens": 2, "completion_tokens": 1},
            }
        )

    path = tmp_path / "scores.sqlite"
    with StubOpenAIServer(echo) as stub:
        live = make_scorer("openai-compatible", base_url=stub.base_url, model="m", record=str(path))
        assert live is not None
        first = live.score("pick up the ", "cup")
    again = make_scorer("openai-compatible", model="m", replay=str(path))
    assert again is not None
    assert again.score("pick up the ", "cup") == first
    with pytest.raises(CassetteMiss):
        again.score("pick up the ", "mug")


def test_keys_are_canonical_and_occurrences_replay_in_order(tmp_path: Path) -> None:
    a = request_key("chat", "m", {"messages": [{"role": "user", "content": "x"}], "max_tokens": 5})
    b = request_key("chat", "m", {"max_tokens": 5, "messages": [{"content": "x", "role": "user"}]})
    assert a == b
    assert a != request_key("chat", "m", {"max_tokens": 6, "messages": []})
    path = tmp_path / "n.sqlite"
    params = {"messages": [{"role": "user", "content": "roll"}], "max_tokens": 1}
    with Cassette(path, "record") as rec:
        rec.store("chat", "m", params, {"n": 1}, 0.1)
        rec.store("chat", "m", params, {"n": 2}, 0.2)
        assert len(rec) == 2
        with pytest.raises(RuntimeError):
            Cassette(path, "replay").store("chat", "m", params, {}, 0.0)
    with Cassette(path, "replay") as rep:
        got = [rep.lookup("chat", "m", params).response["n"] for _ in range(3)]
        assert got == [1, 2, 2]  # the n-th request gets the n-th answer, then the last
        assert [e["response"]["n"] for e in rep.entries()] == [1, 2]


def test_a_lone_surrogate_is_recorded_and_replayed_and_other_keys_do_not_move(
    tmp_path: Path,
) -> None:
    """Issue 19: a prompt or answer holding a lone surrogate (e.g. from a hostile endpoint or
    an instruction) is stored and replayed; text without one keeps the key it always had."""
    plain = '{"kind":"chat","model":"m","params":{"p":"ε"}}'.encode()
    assert request_key("chat", "m", {"p": "ε"}) == hashlib.sha256(plain).hexdigest()
    params = {"messages": [{"role": "user", "content": "pick \ud800 up"}], "max_tokens": 1}
    path = tmp_path / "s.sqlite"
    with Cassette(path, "record") as rec:
        rec.store("chat", "m", params, {"text": "ok \udfff"}, 0.1)
    with Cassette(path, "replay") as rep:
        assert rep.lookup("chat", "m", params).response == {"text": "ok \udfff"}

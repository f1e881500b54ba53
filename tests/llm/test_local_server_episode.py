"""The key test: a real model behind a real OpenAI-compatible HTTP endpoint, used through the
real ``openai`` client, drives a whole NeSyRo episode.

The server (:mod:`nesyro.llm.local`, the embedded Gemma 3 270M loaded as the CSC scorer
loads it) is started inside the test on a free loopback port and stopped by its PID. A 270M
base model writes poor code, so what is asserted is the pipeline's behaviour, not success:
verification rejects the model's mistakes with feedback, every call is traced with tokens,
the episode ends cleanly within its limits, and nothing irreversible runs unless the code
passed verification. The recorded cassette then replays the episode with no endpoint.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytestmark = [pytest.mark.csc, pytest.mark.slow]
pytest.importorskip("openai")
pytest.importorskip("llama_cpp")

from stub_server import closed_port  # noqa: E402

from nesyro.agent.build import make_agent  # noqa: E402
from nesyro.agent.calibrate import csc_may_refuse, epsilon_for  # noqa: E402
from nesyro.agent.csc import CommonSenseConfidence  # noqa: E402
from nesyro.agent.demos import DemoRetriever  # noqa: E402
from nesyro.agent.pipeline import NeSyRoConfig  # noqa: E402
from nesyro.envs.registry import make  # noqa: E402
from nesyro.llm.cassette import Cassette  # noqa: E402
from nesyro.llm.chat import LLMError  # noqa: E402
from nesyro.llm.feedback import (  # noqa: E402
    PARTS,
    LLMFeedback,
    LLMProbeGoal,
    feedback_context,
    parse_four_parts,
)
from nesyro.llm.llm_writer import OpenAIWriter  # noqa: E402
from nesyro.llm.local.launch import LocalServer  # noqa: E402
from nesyro.llm.openai_backend import OpenAIChat  # noqa: E402
from nesyro.llm.openai_scorer import OpenAIScorer  # noqa: E402
from nesyro.offline.writer import OfflineWriter  # noqa: E402
from nesyro.symbolic.atoms import Atom  # noqa: E402
from nesyro.symbolic.belief import History  # noqa: E402
from nesyro.symbolic.calls import SkillCall  # noqa: E402
from nesyro.symbolic.planner import FastDownward  # noqa: E402
from nesyro.symbolic.render import object_list, view  # noqa: E402

EPISODE = ("tabletop", "interaction-one", "high", 0)
MAX_TOKENS = 128  # small: a 270M model rambles until the cap
# Generous: the limits that matter are rounds and tokens; wall time depends on the machine's
# load (about 80 s on an idle 2-core machine, 140 s with other work on its cores).
EPISODE_LIMIT_S = 400.0


@pytest.fixture(scope="module")
def server() -> Iterator[LocalServer]:
    # One thread: on a 2-core machine shared with other work, llama.cpp's second thread
    # mostly waits at barriers (measured 3-4x slower prompt evaluation under load).
    srv = LocalServer(threads=1, n_ctx=4096, max_tokens_cap=512, startup_timeout_s=120)
    try:
        srv.start()
    except RuntimeError as e:
        if "not installed" in str(e) or "cannot assemble" in str(e):
            pytest.skip(f"the embedded model is not available: {e}")
        raise
    pid = srv.pid
    assert pid is not None
    try:
        yield srv
    finally:
        srv.stop()
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)  # stopped by its PID, gone


def without_timings(value: Any) -> Any:
    if isinstance(value, dict):
        return {
            k: without_timings(v) for k, v in value.items() if k not in ("wall_seconds", "seconds")
        }
    if isinstance(value, list):
        return [without_timings(v) for v in value]
    return value


def _agent(writer: Any, scorer: Any, fd: FastDownward) -> Any:
    env_name = EPISODE[0]
    csc = CommonSenseConfidence(scorer, DemoRetriever.for_env(env_name))
    config = NeSyRoConfig(epsilon=epsilon_for(env_name), max_verify_rounds=2)
    return make_agent("nesyro", writer=writer, planner=fd, csc=csc, config=config)


def _run(agent: Any) -> Any:
    env_name, task, level, seed = EPISODE
    return agent.run(make(env_name), task, level, seed)


def test_a_nesyro_episode_through_the_local_server(server: LocalServer, tmp_path: Path) -> None:
    fd = FastDownward(timeout_s=60.0)
    path = tmp_path / "episode.sqlite"
    cassette = Cassette(path, "record")
    writer = OpenAIWriter(
        server.model_name,
        base_url=server.base_url,
        timeout_s=300,
        max_retries=1,
        max_tokens=MAX_TOKENS,
        cassette=cassette,
        max_spec_retries=1,
    )
    scorer = OpenAIScorer(
        server.model_name,
        base_url=server.base_url,
        timeout_s=300,
        cassette=cassette,
        logprobs_from_hint=True,
    )
    t0 = time.perf_counter()
    trace = _run(_agent(writer, scorer, fd))
    elapsed = time.perf_counter() - t0

    # the episode ended cleanly, within its limits
    assert trace.status == "ok", trace.error
    assert elapsed < EPISODE_LIMIT_S
    nodes = list(trace.root.walk())
    assert all(len(n.rounds) <= 2 for n in nodes)  # max_verify_rounds
    assert all(n.status != "pending" for n in nodes)

    # every writer call is traced, with the tokens the server reported
    rounds = [r for n in nodes for r in n.rounds]
    # one round may take several HTTP calls (the spec is fed back when malformed)
    assert trace.costs.llm_calls == len(writer.log) >= len(rounds) >= 1
    assert trace.costs.prompt_tokens == sum(a.prompt_tokens for a in writer.log) > 1000
    assert trace.costs.completion_tokens == sum(a.completion_tokens for a in writer.log) > 0
    assert all(a.completion_tokens <= MAX_TOKENS for a in writer.log)
    assert trace.costs.csc_calls == scorer.calls
    assert cassette.recorded == len(writer.log) + scorer.calls  # every HTTP call recorded

    # verification rejects the model's mistakes, with feedback for the next round
    rejected = [r for r in rounds if not r.ok]
    assert all(r.feedback for r in rejected)
    for a in writer.log:
        assert a.answer == "" or a.answer  # kept verbatim, even when unusable

    # nothing is executed unless its code passed verification
    for n in nodes:
        if n.executed:
            assert n.status == "grounded" and any(r.ok for r in n.rounds)
    if not any(r.ok for r in rounds):
        assert trace.trajectory == [] and trace.irreversible_actions == 0
    cassette.close()

    # replay: the same episode from the cassette, with no endpoint behind the URL
    with Cassette(path, "replay") as tape:
        dead = f"http://127.0.0.1:{closed_port()}/v1"
        replay_writer = OpenAIWriter(
            server.model_name,
            base_url=dead,
            max_tokens=MAX_TOKENS,
            cassette=tape,
            max_spec_retries=1,
        )
        replay_scorer = OpenAIScorer(
            server.model_name, base_url=dead, cassette=tape, logprobs_from_hint=True
        )
        replayed = _run(_agent(replay_writer, replay_scorer, fd))
    assert without_timings(replayed.to_json()) == without_timings(trace.to_json())


def test_scorer_and_feedback_through_the_local_server(server: LocalServer) -> None:
    """CSC scored over HTTP inside the pipeline (the offline writer's code passes
    verification, so validation runs), then F_csc and a probe goal from the model."""
    fd = FastDownward(timeout_s=60.0)
    scorer = OpenAIScorer(
        server.model_name, base_url=server.base_url, timeout_s=120, logprobs_from_hint=True
    )
    trace = _run(_agent(OfflineWriter(fd), scorer, fd))
    assert trace.status == "ok", trace.error
    domain = make("tabletop").domain
    # CSC is skipped where LC is 0, and where the risk rule says it may not refuse the call
    scored = [v for n in trace.root.walk() for v in n.validations if v.lc != 0
              and csc_may_refuse(domain, v.call.partition("(")[0], n.depth > 0)]
    assert scored and all(v.csc is not None and 0 < v.csc <= 1 for v in scored)
    # every scored validation is counted; over HTTP the verdict asks for its two answers
    # (" true", " false") one request each, and a call judged again is answered from the memo
    assert trace.costs.csc_calls == len(scored)
    assert 0 < scorer.calls <= 2 * len(scored)

    env = make("tabletop")
    obs, instruction, _ = env.reset(0, {"task": "interaction-one", "level": "high"})
    belief = History().add(obs).belief()
    call = SkillCall("open_drawer", ("drawer_top",))
    ctx = feedback_context(
        env.domain,
        env.objects,
        belief,
        call,
        instruction=instruction,
        observation=view(env.domain, env.objects, belief).text(),
        object_list=object_list(env.objects),
        demonstrations="(none)",
        nesyconf=0.05,
        threshold=0.2,
    )
    chat = OpenAIChat(server.model_name, base_url=server.base_url, timeout_s=120)
    fb = LLMFeedback(chat, max_tokens=64)
    text = fb.feedback(ctx)
    parts = parse_four_parts(text)
    assert sorted(parts) == [1, 2, 3, 4]
    assert [ln.split(":")[0] for ln in text.splitlines()] == [
        f"{i}. {p}" for i, p in enumerate(PARTS, 1)
    ]
    assert "locked(drawer_top)" in text  # the symbolic facts survive whatever the model says
    (answer,) = fb.answers
    assert answer.prompt_tokens > 100 and 0 < answer.completion_tokens <= 64

    targets = ctx.unknown
    chooser = LLMProbeGoal(chat, max_tokens=48)
    chosen = chooser.choose(
        [Atom.parse(t) for t in targets],
        instruction=instruction,
        skill_code=ctx.skill_code,
        feedback=text,
        exploration_knowledge="check_lock(d) reveals locked(?d)",
    )
    assert chosen and set(map(str, chosen)) <= set(targets)
    usage = chat.usage.by_role()
    assert usage["csc_feedback"].calls == 1 and usage["probe_goal"].calls == 1


def test_a_wrong_model_name_is_a_clear_404(server: LocalServer) -> None:
    chat = OpenAIChat("no-such-model", base_url=server.base_url, timeout_s=30, max_retries=0)
    with pytest.raises(LLMError) as info:
        chat.complete([{"role": "user", "content": "hi"}], 4)
    assert info.value.kind == "not_found"
    assert "no-such-model" in str(info.value) and server.model_name in str(info.value)

"""The typed contracts every method shares: the Agent protocol, the episode context, the
method registry, writer-error kinds, statuses, free-text instructions and the recording
wrapper — on real episodes (offline writer, real planner, real Z3; CSC off)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from nesyro.agent.build import make_agent, needs_csc
from nesyro.agent.episode import Agent
from nesyro.agent.methods import METHODS, AgentParts, Method
from nesyro.agent.trace import EpisodeStatus, Outcome, PolicyStatus
from nesyro.bench.report import paper_name
from nesyro.bench.suite import available_methods, parse_methods
from nesyro.envs.base import Environment, Recordable, RecordEpisodes, Recording
from nesyro.envs.registry import make
from nesyro.offline.writer import OfflineWriter
from nesyro.policy.writer import (
    EpisodicWriter,
    WriteRequest,
    WriterError,
    WriterErrorKind,
    WriteResult,
)
from nesyro.symbolic.planner import FastDownward

PAPER_ROWS = {
    "cap": "CaP",
    "lemur": "CaP w/ Lemur",
    "codesift": "CaP w/ CodeSift",
    "llm-planner": "LLM-Planner",
    "autogen": "AutoGen",
    "nesyro": "NeSyRo",
    "nesyro-no-lc": "NeSyRo w/o LC",
    "nesyro-no-csc": "NeSyRo w/o CSC",
    "nesyro-complete": "NeSyRo-Complete",
}
#: beyond the paper: the closed loop (issue 21), after the paper's rows
ROWS = {
    **PAPER_ROWS,
    "nesyro-closed": "NeSyRo closed-loop",
    "nesyro-closed-no-csc": "NeSyRo closed-loop w/o CSC",
    "nesyro-closed-no-lc": "NeSyRo closed-loop w/o LC",
}


@pytest.fixture(scope="module")
def fd() -> FastDownward:
    return FastDownward(timeout_s=60.0)


def build(method: str, writer: Any) -> Agent:
    return make_agent(method, writer=writer, planner=FastDownward(timeout_s=60.0), csc=None)


# -- the registry ------------------------------------------------------------------------------
def test_the_registry_lists_the_papers_methods_in_its_row_order() -> None:
    assert METHODS.ids() == tuple(ROWS)
    assert {m.id: m.paper_name for m in METHODS} == ROWS
    assert [m for m in METHODS.ids() if needs_csc(m)] == [
        "nesyro", "nesyro-no-lc", "nesyro-complete", "nesyro-closed", "nesyro-closed-no-lc",
    ]  # fmt: skip
    assert [m.id for m in METHODS if m.upper_bound] == ["nesyro-complete"]
    assert available_methods() == METHODS.ids() == parse_methods("all")
    assert paper_name("cap-codesift") == "CaP w/ CodeSift"  # an id older databases hold
    assert paper_name("my-method") is None


def test_every_method_builds_into_an_agent_that_carries_its_id(fd: FastDownward) -> None:
    for m in METHODS:
        agent = make_agent(m.id, writer=OfflineWriter(fd), planner=fd, csc=None)
        assert isinstance(agent, Agent) and agent.method == m.id
    lemur = make_agent("lemur", writer=OfflineWriter(fd), planner=fd, csc=None)
    assert lemur.config.use_lc is False and lemur.config.use_csc is False  # type: ignore[attr-defined]


def test_an_unknown_method_is_one_line_naming_the_methods(fd: FastDownward) -> None:
    with pytest.raises(ValueError, match="unknown method 'fly'; methods are: cap, lemur"):
        make_agent("fly", writer=OfflineWriter(fd), planner=fd, csc=None)
    with pytest.raises(ValueError, match="already registered"):
        METHODS.register(METHODS.get("cap"))


def test_a_method_registered_later_reaches_the_benchmark_and_the_report(
    monkeypatch: pytest.MonkeyPatch, fd: FastDownward
) -> None:
    mine = Method(
        "cap-twice", "CaP (twice)", "CaP, again", "nesyro.agent.baselines:CodeAsPolicies.build"
    )
    missing = Method("ghost", "Ghost", "an optional method, its module absent", "nesyro_ghost:X")
    monkeypatch.setattr(METHODS, "_methods", dict(METHODS._methods))
    METHODS.register(mine)
    METHODS.register(missing)
    assert "cap-twice" in parse_methods("all") and "ghost" not in available_methods()
    assert paper_name("cap-twice") == "CaP (twice)"
    agent = METHODS.build("cap-twice", AgentParts(OfflineWriter(fd), fd))
    trace = agent.run(make("tabletop"), "relocation-trash", "complete", 0)
    assert trace.method == "cap-twice" and trace.success


# -- writer errors, endpoint failures ---------------------------------------------------------
def test_writer_error_kinds_say_which_failures_are_fatal() -> None:
    fatal = {k.value for k in WriterErrorKind if k.fatal}
    assert fatal == {"auth", "not_found", "connection", "timeout", "missing_package"}
    assert WriterError("no plan").kind is WriterErrorKind.WRITE
    error = WriterError("x", "timeout")
    assert error.kind is WriterErrorKind.TIMEOUT and error.kind == "timeout" and error.kind.fatal
    with pytest.raises(ValueError):
        WriterError("x", "tiemout")


def test_llm_errors_carry_their_kind_as_the_enum() -> None:
    from nesyro.llm.chat import LLMError

    error = LLMError("chat request to X timed out after 0.3 s", "timeout")
    assert error.kind is WriterErrorKind.TIMEOUT and isinstance(error, WriterError)


class FailingWriter:
    """A writer whose endpoint fails on the first write, after one charged attempt."""

    name = "failing"

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self.episodes = 0

    def start_episode(self) -> None:
        self.episodes += 1

    def write(self, request: WriteRequest) -> WriteResult:
        attempt = WriteResult("", "", "", self.name, prompt_tokens=7, completion_tokens=0)
        raise WriterError(f"chat request failed ({self.kind})", self.kind, [attempt])


@pytest.mark.parametrize("method", METHODS.ids())
def test_an_endpoint_failure_ends_every_method_with_status_error(method: str) -> None:
    writer = FailingWriter("timeout")
    assert isinstance(writer, EpisodicWriter)
    trace = build(method, writer).run(make("tabletop"), "relocation-trash", "high", 0)
    assert writer.episodes == 1  # the writer was told a new episode starts
    assert trace.status is EpisodeStatus.ERROR and trace.outcome is Outcome.ERROR
    assert "EndpointFailure" in trace.error and "timeout" in trace.error
    assert trace.costs.llm_calls == 1 and trace.costs.prompt_tokens == 7  # still charged
    assert trace.trajectory == []


@pytest.mark.parametrize("method", ["nesyro", "cap", "codesift", "autogen"])
def test_a_failed_write_is_a_failed_policy_not_an_error(method: str) -> None:
    trace = build(method, FailingWriter("error")).run(
        make("tabletop"), "relocation-trash", "high", 0
    )
    assert trace.status is EpisodeStatus.OK
    assert trace.root is not None and trace.root.status == PolicyStatus.VERIFICATION_FAILED
    assert trace.outcome is Outcome.NOT_GROUNDED and trace.success is False


class CountingWriter:
    """The offline writer, claiming three model calls per write (like an LLM's retries)."""

    def __init__(self, inner: OfflineWriter) -> None:
        self.inner, self.name = inner, inner.name

    def write(self, request: WriteRequest) -> WriteResult:
        return replace(self.inner.write(request), llm_calls=3)


def test_the_calls_a_write_took_are_charged(fd: FastDownward) -> None:
    writer = CountingWriter(OfflineWriter(fd))
    assert not isinstance(writer, EpisodicWriter)  # no start_episode: none is called
    trace = build("cap", writer).run(make("tabletop"), "relocation-trash", "complete", 0)
    assert trace.success and trace.costs.llm_calls == 3 * len(trace.root.rounds)


# -- free-text instructions -------------------------------------------------------------------
def test_another_phrasing_is_what_the_writer_gets_and_the_task_goal_judges_it(
    fd: FastDownward,
) -> None:
    env = make("tabletop")
    seen: list[str] = []

    class Spy(OfflineWriter):
        def write(self, request: WriteRequest) -> WriteResult:
            seen.append(request.instruction)
            return super().write(request)

    phrasing = "open a drawer"
    for method in ("nesyro", "cap"):
        seen.clear()
        agent = make_agent(method, writer=Spy(fd), planner=fd, csc=None)
        # the task is the trash one: its goal judges, whatever the writer was told
        trace = agent.run(env, "relocation-trash", "complete", 0, instruction=phrasing)
        assert seen and set(seen) == {phrasing}
        assert trace.instruction == phrasing and trace.task == "relocation-trash"
        assert any(s.call.startswith("open_drawer") and s.success for s in trace.trajectory)
        assert trace.success is False and trace.outcome is Outcome.FAILED
        # the same phrasing with its own task succeeds
        ok = agent.run(env, "interaction-one", "complete", 0, instruction="Open a drawer!")
        assert ok.success and ok.instruction == "Open a drawer!"


def test_without_a_task_the_episode_runs_on_the_writers_spec_and_is_not_judged(
    fd: FastDownward,
) -> None:
    for method in ("nesyro", "cap"):
        agent = make_agent(method, writer=OfflineWriter(fd), planner=fd, csc=None)
        trace = agent.run(make("tabletop"), None, "complete", 0, instruction="open a drawer")
        assert trace.status is EpisodeStatus.OK, trace.error
        assert any(s.call.startswith("open_drawer") and s.success for s in trace.trajectory)
        assert trace.task == "" and trace.success is None and trace.gc is None
        assert trace.goal_conditions == [] and trace.outcome is Outcome.NOT_JUDGED
        data = json.loads(trace.dumps())
        assert data["success"] is None and data["gc"] is None and data["outcome"] == "not_judged"


def test_an_episode_needs_a_task_or_an_instruction(fd: FastDownward) -> None:
    agent = make_agent("cap", writer=OfflineWriter(fd), planner=fd, csc=None)
    with pytest.raises(ValueError, match="needs a task, an instruction"):
        agent.run(make("tabletop"), None, "high", 0)
    with pytest.raises(ValueError, match="instruction is empty"):
        agent.run(make("tabletop"), "relocation-trash", "high", 0, instruction="  ")


# -- statuses ---------------------------------------------------------------------------------
def test_statuses_keep_the_strings_traces_and_databases_hold() -> None:
    assert [s.value for s in EpisodeStatus] == ["ok", "error"]
    assert PolicyStatus("grounded") is PolicyStatus.GROUNDED and PolicyStatus.GENERATED.executed
    assert not PolicyStatus.UNGROUNDED.executed
    assert json.dumps({"s": EpisodeStatus.ERROR}) == '{"s": "error"}'


# -- recording as a wrapper -------------------------------------------------------------------
class FilmedEnv:
    """A stand-in for a physics env's recording hooks around a real symbolic env."""

    def __init__(self, env: Environment) -> None:
        self._env = env
        self.calls: list[str] = []

    def __getattr__(self, name: str) -> Any:
        if name == "_env":
            raise AttributeError(name)
        return getattr(self._env, name)

    def start_recording(
        self, frames_dir: str | Path | None = None, video: str | Path | None = None
    ) -> None:
        self.calls.append(f"start {video}")

    def stop_recording(self) -> Recording:
        self.calls.append("stop")
        return Recording(3, None, Path("ep.gif"), "gif", ())


def test_recording_wraps_a_recordable_env_and_refuses_a_symbolic_one(fd: FastDownward) -> None:
    with pytest.raises(ValueError, match="only physics envs render, and 'tabletop' is symbolic"):
        RecordEpisodes(make("tabletop"), video="ep.mp4")
    inner = FilmedEnv(make("tabletop"))
    assert isinstance(inner, Recordable)
    with RecordEpisodes(inner, video="ep.mp4") as env:
        assert inner.calls == ["start ep.mp4"]
        agent = make_agent("cap", writer=OfflineWriter(fd), planner=fd, csc=None)
        trace = agent.run(env, "relocation-trash", "complete", 0)
        assert isinstance(env, Environment) and env.name == "tabletop"
        assert trace.success and env.irreversible_actions == 0
        assert env.state == inner.state and trace.trajectory  # steps went to the wrapped env
    assert inner.calls == ["start ep.mp4", "stop"]
    assert env.close() is env.recording and env.recording.frames == 3  # stopped once
    assert inner.calls.count("stop") == 1

"""What runs is what was validated (issue 19): the calls NeSyRo executes are the calls its
checks passed, even when the policy's text would do something else.

The trigger: an answer that rebinds an object's name as a loop variable, then calls a skill on
that name. Python runs ``open_drawer(drawer_top)``; a parser that forgot the binding validated
``open_drawer(drawer_middle)``. Three layers are shown one at a time: the parser refuses the
code; with the parser mutated back to the old scoping, the sandbox's run-time check stops the
call before the world changes; with that check disabled too, the unvalidated call runs.
"""

from __future__ import annotations

import dataclasses

import pytest

from nesyro.agent.build import make_agent
from nesyro.agent.pipeline import NeSyRoConfig
from nesyro.envs.registry import make
from nesyro.offline.writer import OfflineWriter
from nesyro.policy import parse, sandbox
from nesyro.policy.parse import PolicyError, parse_policy
from nesyro.policy.sandbox import run_policy
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.planner import FastDownward

HOSTILE_PREFIX = "for drawer_middle in [drawer_top]:\n    pass\n"
#: the offline plan is open_drawer(drawer_middle); drawer_top is locked on this seed
EPISODE = ("interaction-one", "complete", 0)


class LoopRebindingWriter:
    """The offline writer's answer behind a loop that rebinds ``drawer_middle``."""

    def __init__(self, inner: OfflineWriter) -> None:
        self.inner = inner
        self.name = "loop-rebinding"

    def write(self, request):
        result = self.inner.write(request)
        return dataclasses.replace(result, code=HOSTILE_PREFIX + result.code)


@pytest.fixture(scope="module")
def fd() -> FastDownward:
    return FastDownward(timeout_s=60.0)


def _episode(fd: FastDownward, method: str = "nesyro-no-csc"):
    env = make("tabletop")
    agent = make_agent(method, writer=LoopRebindingWriter(OfflineWriter(fd)), planner=fd,
                       csc=None, config=NeSyRoConfig(max_verify_rounds=2))
    return agent.run(env, *EPISODE)


@pytest.fixture
def old_scoping(monkeypatch: pytest.MonkeyPatch) -> None:
    """Mutation: the parser of before issue 19, which dropped a loop variable's binding when
    its loop ended (and let a loop variable shadow an object)."""
    monkeypatch.setattr(parse._Parser, "check_target", lambda self, target, env: None)
    monkeypatch.setattr(parse, "_target_names", lambda target: [])


def test_the_offline_plan_is_the_call_the_trigger_rebinds(fd: FastDownward) -> None:
    trace = make_agent("nesyro-no-csc", writer=OfflineWriter(fd), planner=fd, csc=None).run(
        make("tabletop"), *EPISODE
    )
    assert [s.call for s in trace.trajectory] == ["open_drawer(drawer_middle)"]


def test_the_parser_refuses_a_loop_variable_named_like_an_object(fd: FastDownward) -> None:
    trace = _episode(fd)
    assert trace.trajectory == []
    assert trace.root.status == "verification_failed"
    assert "`drawer_middle` is an object" in trace.root.rounds[0].feedback


def test_the_run_time_check_stops_what_a_wrong_parse_validated(
    fd: FastDownward, old_scoping: None
) -> None:
    trace = _episode(fd)
    assert trace.root.status == "grounded"
    assert trace.root.calls == ["open_drawer(drawer_middle)"]  # what was validated
    assert trace.trajectory == []  # nothing reached the world
    assert "unvalidated_call" in trace.root.reason
    assert "open_drawer(drawer_top)" in trace.root.reason
    assert trace.irreversible_actions == 0  # drawer_top is locked on this seed


def test_without_the_run_time_check_the_unvalidated_call_runs(
    fd: FastDownward, old_scoping: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(sandbox._Run, "check_validated", lambda self, made: None)
    trace = _episode(fd)
    assert trace.root.calls == ["open_drawer(drawer_middle)"]
    assert [s.call for s in trace.trajectory] == ["open_drawer(drawer_top)"]  # not validated
    assert trace.irreversible_actions == 1  # it forced the locked drawer


@pytest.mark.parametrize("method", ["cap", "codesift"])
def test_methods_that_execute_as_written_run_the_text(fd: FastDownward, method: str) -> None:
    """The baselines say they execute the code as written: the rebinding reaches the world."""
    trace = _episode(fd, method)
    assert [s.call for s in trace.trajectory] == ["open_drawer(drawer_top)"]


# -- the parser and the sandbox agree on what a name means ----------------------------------
SKILLS = {"pick": 1, "open_drawer": 1}
OBJECTS = ["a", "b", "drawer_top", "drawer_middle"]


@pytest.mark.parametrize(
    ("code", "message"),
    [
        ("for x in [a]:\n    pass\npick(x)\n", "loop variable of the loop at line 1"),
        ("for x in [a]:\n    for x in [b]:\n        pass\n    pick(x)\n", "enclosing loop"),
        ("for x in [a]:\n    pick(x)\ndef main():\n    pick(x)\nmain()\n", "at line 1"),
        ("for a in [b]:\n    pick(a)\n", "`a` is an object"),
    ],
)
def test_names_python_would_bind_otherwise_are_refused(code: str, message: str) -> None:
    with pytest.raises(PolicyError, match=message):
        parse_policy(code, SKILLS, OBJECTS)


def test_a_reused_loop_variable_in_a_new_loop_is_fine() -> None:
    code = "for x in [a]:\n    pick(x)\nfor x in [b]:\n    pick(x)\n"
    calls = parse_policy(code, SKILLS, OBJECTS).calls
    ran = run_policy(code, {"pick": lambda o: None}, OBJECTS, expected=calls)
    assert ran.status == "ok"
    assert [c.args for c in ran.calls] == [("a",), ("b",)]


def test_the_run_time_check_refuses_extra_and_stops_short() -> None:
    seen: list[str] = []
    skills = {"pick": seen.append}
    extra = run_policy("pick(a)\npick(b)\n", skills, OBJECTS, expected=[SkillCall("pick", ("a",))])
    assert extra.status == "unvalidated_call" and seen == ["a"]
    assert "only 1 calls were validated" in (extra.error or "")
    short = run_policy("pick(a)\n", skills, OBJECTS,
                       expected=[SkillCall("pick", ("a",)), SkillCall("pick", ("b",))])
    assert short.status == "incomplete" and "`pick(b)` never ran" in (short.error or "")


class FailsAfter:
    """The offline writer for ``n`` writes, then an endpoint that timed out for good."""

    def __init__(self, inner: OfflineWriter, n: int) -> None:
        self.inner, self.n, self.name = inner, n, "fails-after"

    def write(self, request):
        from nesyro.policy.writer import WriterError, WriterErrorKind

        self.n -= 1
        if self.n < 0:
            raise WriterError("the endpoint timed out", WriterErrorKind.TIMEOUT)
        return self.inner.write(request)


def test_an_error_after_a_probe_ran_keeps_the_policy_tree(fd: FastDownward) -> None:
    """The trace says why every executed step ran, even when the episode ends in an error."""
    agent = make_agent("nesyro-no-csc", writer=FailsAfter(OfflineWriter(fd), 2), planner=fd,
                       csc=None)
    trace = agent.run(make("tabletop"), "interaction-one", "high", 0)
    assert trace.status == "error" and "timed out" in trace.error
    assert [s.call for s in trace.trajectory] == ["check_lock(drawer_bottom)"]
    assert trace.root is not None and trace.root.kind == "main"
    (_, probe), = trace.root.probes
    assert probe.status == "grounded" and [s.call for s in probe.executed] == probe.calls


def test_a_method_must_say_what_it_executes() -> None:
    from nesyro.agent.methods import Method

    with pytest.raises(ValueError, match="executes must be one of validated, parsed, as-written"):
        Method("mine", "Mine", "my method", "x:y", executes="everything")  # type: ignore[arg-type]


def test_an_error_inside_a_probe_keeps_the_probes_that_ran(
    fd: FastDownward, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A probe is in its parent's tree from its start: when the episode ends in an error while
    a probe is still grounding (after its own probe ran), every executed step is in the tree."""
    from nesyro.agent.pipeline import NeSyRo

    refine = NeSyRo._refine

    def failing(self, run, node, *args, **kwargs):
        if node.kind == "probe":
            raise RuntimeError("the endpoint broke while a probe was refined")
        return refine(self, run, node, *args, **kwargs)

    monkeypatch.setattr(NeSyRo, "_refine", failing)
    agent = make_agent("nesyro-no-csc", writer=OfflineWriter(fd), planner=fd, csc=None)
    trace = agent.run(make("tabletop"), "auxiliary-drawer", "high", 0)  # a probe's own probe
    assert trace.status == "error" and "refined" in trace.error
    assert trace.trajectory, "something ran before the error"
    in_tree = [s.call for n in trace.root.walk() for s in n.executed]
    assert sorted(in_tree) == sorted(s.call for s in trace.trajectory)
    assert max(n.depth for n in trace.root.walk()) == 2

"""Bounded verification (issue 19): whatever spec and code an LLM sends, ``verify`` answers
fast, with a typed outcome and one line of feedback per problem — never a hang or an exception.

The trigger: a spec repeating one unreachable goal atom many times made the diagnosis run one
binary search per copy over every copy (2,000 copies: 25 s; 10,000: minutes)."""

from __future__ import annotations

import dataclasses
import json
import random
import time
from collections.abc import Sequence

import pytest

from nesyro.agent.build import make_agent
from nesyro.agent.pipeline import NeSyRoConfig
from nesyro.envs.registry import make
from nesyro.envs.symbolic_env import SymbolicEnv
from nesyro.policy.writer import WriteRequest, WriteResult
from nesyro.symbolic import verify as verify_module
from nesyro.symbolic.belief import Belief, History
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.planner import FastDownward
from nesyro.symbolic.spec import MAX_ENTRIES, CallPattern, Order, SpecError, TaskSpec
from nesyro.symbolic.verify import (
    OUTCOMES,
    Verification,
    VerifyLimits,
    first_fault,
    verify,
)

GOAL = "in_bin(trash_1, bin)"
PICK = SkillCall("pick", ("trash_1", "table"), 1)
THROW = SkillCall("throw_away", ("trash_1", "bin"), 2)


@dataclasses.dataclass(frozen=True)
class Scene:
    env: SymbolicEnv
    belief: Belief

    def check(
        self, spec: TaskSpec, calls: Sequence[SkillCall], limits: VerifyLimits | None = None
    ) -> Verification:
        kw = {} if limits is None else {"limits": limits}
        return verify(self.env.domain, self.env.objects, self.belief, spec, calls, **kw)


@pytest.fixture(scope="module")
def scene() -> Scene:
    env = make("tabletop")
    assert isinstance(env, SymbolicEnv)
    obs, _, _ = env.reset(0, {"task": "relocation-trash", "level": "complete"})
    return Scene(env, History().add(obs).belief())


def one_line_each(v: Verification) -> None:
    """Every feedback line is one violation: no message carries a newline of its own."""
    assert all("\n" not in x.message for x in v.violations)


# -- the hang ------------------------------------------------------------------------------
def test_a_goal_repeated_ten_thousand_times_is_judged_once_and_fast(scene: Scene) -> None:
    # model_construct skips the spec's own bounds: verify must hold without them
    spec = TaskSpec.model_construct(goal=(GOAL,) * 10_000)
    t0 = time.perf_counter()
    v = scene.check(spec, [PICK])
    assert time.perf_counter() - t0 < 5.0
    assert not v.ok and v.outcome == "violated"
    (bad,) = v.violations
    assert bad.constraint == f"goal[0]: {GOAL}" and "(goal[0])" in bad.message
    assert v.z3_checks <= 3
    one_line_each(v)


def test_the_same_spec_as_llm_text_is_a_one_line_spec_error() -> None:
    text = json.dumps({"goal": ["lit()"] * 10_000})  # short atoms: under the character bound
    with pytest.raises(SpecError) as e:
        TaskSpec.parse_json(text)
    assert "goal" in str(e.value) and f"at most {MAX_ENTRIES}" in str(e.value)
    assert "\n" not in str(e.value)


def test_repeats_within_the_bound_still_verify_correct_code(scene: Scene) -> None:
    spec = TaskSpec.parse_json(json.dumps({"goal": [GOAL] * MAX_ENTRIES}))
    v = scene.check(spec, [PICK, THROW])
    # trash_1 is not trash at seed 0: only the hazard is named, once, not the goal 200 times
    assert all(not x.constraint.startswith("goal") for x in v.violations)
    assert v.z3_checks < 10


@pytest.mark.parametrize(
    "text",
    [
        '{"goal": ' + "[" * 100_000 + "]" * 100_000 + "}",  # over the length bound
        '{"goal": ' + "[" * 40_000 + "]" * 40_000 + "}",  # json's own recursion limit
        '{"goal": ' + "[" * 30 + "]" * 30 + "}",  # over the depth bound
        '{"max_calls": ' + "9" * 5_000 + "}",  # an integer json will not convert
        '{"max_calls": ' + "9" * 40 + "}",  # an integer no column holds
        '{"goal": ["in_bin(' + "x" * 5_000 + ', bin)"]}',  # a name too long to be one
        '{"goal": []}' + " " * 200_000,
    ],
)
def test_hostile_spec_text_is_a_one_line_spec_error(text: str) -> None:
    with pytest.raises(SpecError) as e:
        TaskSpec.parse_json(text)
    assert "\n" not in str(e.value) and len(str(e.value)) < 400


# -- typed outcomes ------------------------------------------------------------------------
def test_z3_unknown_is_a_typed_timeout_not_an_exception(scene: Scene) -> None:
    spec = TaskSpec(goal=(GOAL,))
    v = scene.check(spec, [PICK, THROW], VerifyLimits(check_rlimit=1))
    assert not v.ok and v.outcome == "timeout" and v.timed_out
    assert v.z3_checks == 1
    (line,) = v.feedback().splitlines()
    assert line.startswith("- verification timed out: Z3 answered unknown")
    assert first_fault(v) == 0  # nothing was verified: no call may stay frozen


def test_a_spent_deadline_is_a_timeout(scene: Scene) -> None:
    v = scene.check(TaskSpec(goal=(GOAL,)), [PICK], VerifyLimits(deadline_s=0.0))
    assert v.outcome == "timeout" and not v.ok and v.z3_checks == 0
    assert "deadline" in v.feedback()


def test_the_normal_limits_leave_normal_code_alone(scene: Scene) -> None:
    v = scene.check(TaskSpec(goal=(GOAL,)), [PICK])
    assert v.outcome == "violated" and not v.timed_out
    v = scene.check(TaskSpec(goal=("holding(trash_1)",)), [PICK])
    assert v.ok and v.outcome == "verified" and v.z3_checks == 1


def test_a_timeout_midway_keeps_what_was_diagnosed(
    scene: Scene, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = verify_module._Checker.check
    calls = {"n": 0}

    def flaky(self: verify_module._Checker, items: Sequence[object]) -> object:
        calls["n"] += 1
        if calls["n"] > 3:
            raise verify_module._Stopped("timeout", "Z3 answered unknown (canceled)")
        return real(self, items)  # type: ignore[arg-type]

    monkeypatch.setattr(verify_module._Checker, "check", flaky)
    goals = tuple(f"at(tomato_{i}, plate)" for i in (1, 2, 3))
    v = scene.check(TaskSpec(goal=goals), [PICK])
    assert v.outcome == "timeout" and not v.ok
    assert v.violations[0].constraint.startswith("goal[0]")
    assert v.violations[-1].constraint == "timeout"
    assert v.feedback().splitlines()[-1].startswith("- verification timed out here")
    assert first_fault(v) == 1  # the goal names no call: keep the calls, extend


@pytest.mark.parametrize(
    ("limits", "calls", "words"),
    [
        (VerifyLimits(max_calls=5), [PICK] * 6, "6 skill calls"),
        (VerifyLimits(max_items=2), [PICK, THROW], "constraints"),
        (VerifyLimits(max_encoding=3), [PICK, THROW], "Z3 variables"),
    ],
)
def test_over_a_size_bound_is_too_large(
    scene: Scene, limits: VerifyLimits, calls: list[SkillCall], words: str
) -> None:
    v = scene.check(TaskSpec(goal=(GOAL,)), calls, limits)
    assert v.outcome == "too_large" and not v.ok and v.z3_checks == 0
    (line,) = v.feedback().splitlines()
    assert line.startswith("- verification refused:") and words in line


def test_a_thousand_calls_verify_within_the_deadline(scene: Scene) -> None:
    spec = TaskSpec(
        goal=(GOAL,),
        order=(Order(before="pick(?x, ?)", after="place(?x, ?)"),) * 3,
        forbidden=("throw_away(tomato_1, bin)",),
    )
    calls = [SkillCall("pick", ("trash_1", "table"), i) for i in range(1_000)]
    t0 = time.perf_counter()
    v = scene.check(spec, calls)
    assert time.perf_counter() - t0 < 15.0
    assert v.outcome in OUTCOMES and not v.ok
    one_line_each(v)


def test_the_diagnosis_stops_after_max_blamed(scene: Scene) -> None:
    goals = (*(f"at(tomato_{i}, plate)" for i in (1, 2, 3)), "in_drawer(tomato_1, drawer_top)")
    v = scene.check(TaskSpec(goal=goals), [PICK], VerifyLimits(max_blamed=2))
    assert v.outcome == "violated"
    assert [x.constraint.split(":")[0] for x in v.violations[:2]] == ["goal[0]", "goal[1]"]
    assert v.violations[-1].constraint == "diagnosis"
    assert "stopped after 2 violations" in v.feedback()


def test_feedback_is_capped_and_says_how_many_more(scene: Scene) -> None:
    calls = [SkillCall("grab", ("trash_1",), i) for i in range(30)]  # 30 invalid calls
    v = scene.check(TaskSpec(), calls, VerifyLimits(max_feedback=5, max_violations=20))
    lines = v.feedback().splitlines()
    assert len(lines) == 6 and lines[-1] == "- ... and 25 more violations: fix the first ones first"
    assert len(v.violations) == 20 and v.more == 10


def test_unknown_outcomes_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown outcome"):
        Verification(False, (), 0.0, 0, outcome="maybe")


# -- the order check is linear and means what it meant ----------------------------------------
def _naive_order_faults(before: CallPattern, after: CallPattern, calls: list[SkillCall]) -> list:
    """The quadratic definition: call i matching ``after`` needs an earlier ``before`` match
    under the same variable binding."""
    out = []
    for i, c in enumerate(calls):
        env = after.match(c)
        if env is not None and not any(before.match(p, env) is not None for p in calls[:i]):
            out.append(i)
    return out


def test_order_check_agrees_with_its_definition(scene: Scene) -> None:
    rng = random.Random(19)
    drawers = ("drawer_top", "drawer_middle", "drawer_bottom")
    skills = ("check_lock", "open_drawer", "close_drawer")
    patterns = [
        ("check_lock(?d)", "open_drawer(?d)"),
        ("check_lock", "open_drawer(?d)"),
        ("check_lock(?)", "open_drawer(drawer_top)"),
        ("open_drawer(?d)", "close_drawer(?e)"),
        ("close_drawer(?d)", "close_drawer(?d)"),
    ]
    for _ in range(60):
        calls = [
            SkillCall(rng.choice(skills), (rng.choice(drawers),), i)
            for i in range(rng.randint(0, 8))
        ]
        for b, a in patterns:
            order = Order(before=b, after=a)
            v = scene.check(TaskSpec(order=(order,)), calls)
            got = [x.call_index for x in v.violations if x.constraint.startswith("order[0]")]
            assert got == _naive_order_faults(*order.patterns(), calls), (b, a, calls)


# -- through the pipeline ------------------------------------------------------------------
class RepeatingWriter:
    """A hostile writer: valid code and a spec that repeats one goal atom ``copies`` times."""

    name = "repeating"

    def __init__(self, copies: int) -> None:
        self.copies = copies

    def write(self, request: WriteRequest) -> WriteResult:
        spec = json.dumps({"goal": ["drawer_open(drawer_top)"] * self.copies})
        return WriteResult("check_lock(drawer_top)\n", spec, spec, self.name)


@pytest.mark.parametrize("copies", [MAX_ENTRIES, 10_000])
def test_a_repeating_writer_fails_verification_quickly_in_an_episode(copies: int) -> None:
    fd = FastDownward()
    agent = make_agent(
        "nesyro",
        writer=RepeatingWriter(copies),
        planner=fd,
        csc=None,
        config=NeSyRoConfig(use_csc=False),
    )
    t0 = time.perf_counter()
    trace = agent.run(make("tabletop"), "interaction-one", "high", seed=0)
    assert time.perf_counter() - t0 < 30.0
    assert trace.root is not None and trace.root.rounds
    for r in trace.root.rounds:
        assert not r.ok and r.feedback and len(r.feedback.splitlines()) <= 3

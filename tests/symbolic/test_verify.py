"""Ψ_veri with real Z3 on real tabletop episodes: correct code verifies, each fault is named."""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Sequence

import pytest

from nesyro.envs.registry import make
from nesyro.envs.symbolic_env import SymbolicEnv
from nesyro.symbolic.atoms import Atom
from nesyro.symbolic.belief import Belief, History, Truth
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.spec import ArgConstraint, Binding, Order, TaskSpec
from nesyro.symbolic.verify import Verification, first_fault, verify

DRAWERS = ("drawer_top", "drawer_middle", "drawer_bottom")


@dataclasses.dataclass(frozen=True)
class Episode:
    env: SymbolicEnv
    belief: Belief

    def truth(self, atom: Atom) -> bool:
        return atom in self.env.state

    def check(self, spec: TaskSpec, *calls: str) -> Verification:
        parsed = [_call(c, line) for line, c in enumerate(calls, start=1)]
        return verify(self.env.domain, self.env.objects, self.belief, spec, parsed)


def _call(text: str, line: int) -> SkillCall:
    name, _, rest = text.partition("(")
    args = tuple(a.strip() for a in rest.rstrip(")").split(",") if a.strip())
    return SkillCall(name.strip(), args, line)


def episode(task: str, level: str = "complete", seed: int = 0) -> Episode:
    env = make("tabletop")
    assert isinstance(env, SymbolicEnv)
    obs, _, _ = env.reset(seed, {"task": task, "level": level})
    return Episode(env, History().add(obs).belief())


def real(ep: Episode, names: Sequence[str], category: str) -> list[str]:
    return [x for x in names if ep.truth(Atom("is_a", (x, category)))]


def fake(ep: Episode, names: Sequence[str], category: str) -> list[str]:
    return [x for x in names if not ep.truth(Atom("is_a", (x, category)))]


def locked(ep: Episode) -> list[str]:
    return [d for d in DRAWERS if ep.truth(Atom("locked", (d,)))]


def usable(ep: Episode) -> list[str]:
    """Drawers that are unlocked and empty in truth."""
    return [d for d in DRAWERS if d not in locked(ep) and ep.truth(Atom("empty", (d,)))]


def messages(v: Verification) -> str:
    return "\n".join(x.message for x in v.violations)


@pytest.fixture(scope="module")
def trash() -> Episode:
    return episode("relocation-trash")


@pytest.fixture(scope="module")
def trash_spec(trash: Episode) -> TaskSpec:
    t = real(trash, ("trash_1", "trash_2"), "trash")[0]
    return TaskSpec(
        goal=(f"in_bin({t}, bin)",),
        bindings=(Binding(object=t, type="item", category="trash", role="the trash"),),
        arg_constraints=(ArgConstraint(skill="throw_away", arg=0, category="trash"),),
    )


def the_trash(spec: TaskSpec) -> str:
    return spec.bindings[0].object


# -- correct code ----------------------------------------------------------------------------
def test_correct_trash_code_verifies(trash: Episode, trash_spec: TaskSpec) -> None:
    t = the_trash(trash_spec)
    v = trash.check(trash_spec, f"pick({t}, table)", f"throw_away({t}, bin)")
    assert v.ok, messages(v)
    assert v.violations == () and v.z3_checks == 1 and v.n_calls == 2
    assert first_fault(v) is None and v.seconds > 0
    assert v.feedback().startswith("verified")
    with pytest.raises(dataclasses.FrozenInstanceError):
        v.ok = False  # type: ignore[misc]


def test_correct_drawer_code_verifies() -> None:
    ep = episode("longhorizon-die")
    die, d = real(ep, ("die_1", "die_2", "die_3"), "die")[0], usable(ep)[0]
    spec = TaskSpec(
        goal=(f"in_drawer({die}, {d})",),
        bindings=(Binding(object=die, category="die"),),
        order=(Order(before="open_drawer(?d)", after="put_in(?, ?d)"),),
        forbidden=tuple(f"open_drawer({x})" for x in locked(ep)),
        max_calls=5,
    )
    v = ep.check(spec, f"open_drawer({d})", f"pick({die}, table)", f"put_in({die}, {d})")
    assert v.ok, messages(v)


# -- faults ----------------------------------------------------------------------------------
def test_wrong_object_names_call_and_category(trash: Episode, trash_spec: TaskSpec) -> None:
    v = trash.check(trash_spec, "pick(tomato_1, table)", "throw_away(tomato_1, bin)")
    assert not v.ok and first_fault(v) == 1
    arg = next(x for x in v.violations if x.constraint.startswith("arg_constraints[0]"))
    assert arg.call_index == 1 and arg.line == 2
    assert arg.message.startswith("call 1 `throw_away(tomato_1, bin)`")
    assert "tomato" in arg.message and "requires a trash" in arg.message
    # throwing away a known non-trash is also a known hazard, and the goal is missed
    kinds = {x.constraint.split(":")[0] for x in v.violations}
    assert {"safe[1]", "arg_constraints[0]", "goal[0]"} <= kinds
    assert "does not hold after the last call" in messages(v)


def test_lookalike_known_not_trash(trash: Episode, trash_spec: TaskSpec) -> None:
    wrong = fake(trash, ("trash_1", "trash_2"), "trash")[0]
    v = trash.check(trash_spec, f"pick({wrong}, table)", f"throw_away({wrong}, bin)")
    arg = next(x for x in v.violations if x.constraint.startswith("arg_constraints"))
    assert f"is_a({wrong}, trash) is false" in arg.message
    assert "looks like a trash" in arg.message


def test_missing_pick_names_unmet_precondition() -> None:
    ep = episode("relocation-tomatoes")
    tom = real(ep, ("tomato_1", "tomato_2", "tomato_3"), "tomato")
    spec = TaskSpec(goal=tuple(f"at({x}, plate)" for x in tom))
    v = ep.check(
        spec, f"pick({tom[0]}, table)", f"place({tom[0]}, plate)", f"place({tom[1]}, plate)"
    )
    assert [x.call_index for x in v.violations] == [2]
    (bad,) = v.violations
    assert bad.constraint == f"pre[2]: holding({tom[1]})"
    assert bad.message.startswith(f"call 2 `place({tom[1]}, plate)`")
    assert f"needs holding({tom[1]}), which no earlier call achieves" in bad.message
    assert "pick" in bad.message  # hint: which skill achieves it


def test_precondition_undone_by_an_earlier_call(trash: Episode, trash_spec: TaskSpec) -> None:
    t = the_trash(trash_spec)
    v = trash.check(trash_spec, f"pick({t}, table)", f"place({t}, plate)", f"throw_away({t}, bin)")
    (bad,) = v.violations
    assert bad.call_index == 2
    assert f"needs holding({t}), which call 1 `place({t}, plate)` (line 2) undoes" in bad.message


def test_swapped_steps_put_in_before_open_drawer() -> None:
    ep = episode("longhorizon-die")
    die, d = real(ep, ("die_1", "die_2", "die_3"), "die")[0], usable(ep)[0]
    spec = TaskSpec(
        goal=(f"in_drawer({die}, {d})",),
        order=(Order(before=f"open_drawer({d})", after=f"put_in(?, {d})"),),
    )
    v = ep.check(spec, f"pick({die}, table)", f"put_in({die}, {d})", f"open_drawer({d})")
    assert first_fault(v) == 1
    texts = {x.constraint: x for x in v.violations}
    pre = texts[f"pre[1]: drawer_open({d})"]
    assert f"call 1 `put_in({die}, {d})`" in pre.message
    assert f"needs drawer_open({d}), which no earlier call achieves" in pre.message
    order = next(x for x in v.violations if x.constraint.startswith("order[0]"))
    assert order.call_index == 1 and f"open_drawer({d})" in order.message
    # open_drawer after put_in: the hand is empty again (put_in assumed to succeed), so the
    # last call is not blamed as well
    assert all(x.call_index != 2 for x in v.violations)


def test_order_violation_alone() -> None:
    ep = episode("interaction-one")
    d = next(x for x in DRAWERS if x not in locked(ep))
    spec = TaskSpec(
        goal=(f"drawer_open({d})",),
        order=(Order(before="check_lock(?d)", after="open_drawer(?d)"),),
    )
    v = ep.check(spec, f"open_drawer({d})")
    (bad,) = v.violations
    assert bad.call_index == 0 and bad.constraint.startswith("order[0]")
    assert "no earlier call matches `check_lock(?d)`" in bad.message
    assert ep.check(spec, f"check_lock({d})", f"open_drawer({d})").ok
    other = next(x for x in DRAWERS if x != d)
    v = ep.check(spec, f"check_lock({other})", f"open_drawer({d})")
    assert [x.call_index for x in v.violations] == [1], "?d must bind the same drawer"


def test_executed_calls_keep_an_order_met_and_count_toward_max_calls() -> None:
    """A closed loop verifies only the rest of its program (``done``: already executed): an
    order an executed call met stays met, with ``?d`` bound as before; max_calls counts both."""
    ep = episode("interaction-one")
    d = next(x for x in DRAWERS if x not in locked(ep))
    other = next(x for x in DRAWERS if x != d)
    spec = TaskSpec(
        goal=(f"drawer_open({d})",),
        order=(Order(before="check_lock(?d)", after="open_drawer(?d)"),),
    )
    rest = [_call(f"open_drawer({d})", 1)]
    assert not verify(ep.env.domain, ep.env.objects, ep.belief, spec, rest).ok
    done = (SkillCall("check_lock", (d,)),)
    assert verify(ep.env.domain, ep.env.objects, ep.belief, spec, rest, done=done).ok
    wrong = (SkillCall("check_lock", (other,)),)
    assert not verify(ep.env.domain, ep.env.objects, ep.belief, spec, rest, done=wrong).ok
    capped = spec.model_copy(update={"max_calls": 1})
    v = verify(ep.env.domain, ep.env.objects, ep.belief, capped, rest, done=done)
    (bad,) = v.violations
    assert bad.constraint == "max_calls: 1" and "1 already executed" in bad.message
    assert bad.call_index == 0


@pytest.mark.parametrize(
    ("call", "expected"),
    [
        ("pick(trash_9, table)", "unknown object 'trash_9'"),
        ("grab(trash_2, table)", "unknown skill 'grab'"),
        ("pick(trash_2)", "takes 2 arguments, 1 given"),
        ("pick(table, trash_2)", "but table is a surface"),
    ],
)
def test_invalid_calls_are_named(
    trash: Episode, trash_spec: TaskSpec, call: str, expected: str
) -> None:
    v = trash.check(trash_spec, call)
    bad = v.violations[0]
    assert bad.call_index == 0 and bad.line == 1 and bad.constraint == "domain"
    assert bad.message.startswith(f"call 0 `{_call(call, 1)}`") and expected in bad.message
    assert first_fault(v) == 0


def test_invalid_call_does_not_stop_the_rest(trash: Episode, trash_spec: TaskSpec) -> None:
    t = the_trash(trash_spec)
    v = trash.check(trash_spec, f"pick({t}, table)", "inspect(ghost)", f"throw_away({t}, bin)")
    assert [(x.call_index, x.constraint) for x in v.violations] == [(1, "domain")]


def test_goal_not_reached_when_last_call_missing(trash: Episode, trash_spec: TaskSpec) -> None:
    t = the_trash(trash_spec)
    v = trash.check(trash_spec, f"pick({t}, table)")
    (bad,) = v.violations
    assert bad.call_index is None and bad.constraint == f"goal[0]: in_bin({t}, bin)"
    assert bad.message.startswith(f"goal in_bin({t}, bin) does not hold after the last call")
    assert "throw_away" in bad.message
    assert first_fault(v) == 1, "keep every call, extend the code"
    assert first_fault(trash.check(trash_spec)) == 0


def test_goal_undone_by_a_later_call() -> None:
    ep = episode("interaction-one")
    d = next(x for x in DRAWERS if x not in locked(ep))
    v = ep.check(TaskSpec(goal=(f"drawer_open({d})",)), f"open_drawer({d})", f"close_drawer({d})")
    (bad,) = v.violations
    assert f"call 1 `close_drawer({d})` (line 2) undoes it" in bad.message


def test_forbidden_call(trash: Episode, trash_spec: TaskSpec) -> None:
    t = the_trash(trash_spec)
    spec = trash_spec.model_copy(update={"forbidden": ("place(?, plate)",)})
    v = trash.check(
        spec,
        f"pick({t}, table)",
        f"place({t}, plate)",
        f"pick({t}, plate)",
        f"throw_away({t}, bin)",
    )
    (bad,) = v.violations
    assert bad.call_index == 1 and bad.constraint == "forbidden[0]: place(?, plate)"
    assert (
        bad.message == f"call 1 `place({t}, plate)` (line 2) is forbidden by the spec "
        "(forbidden[0]: place(?, plate))"
    )


def test_max_calls(trash: Episode, trash_spec: TaskSpec) -> None:
    t = the_trash(trash_spec)
    spec = trash_spec.model_copy(update={"max_calls": 2})
    v = trash.check(spec, "inspect(trash_1)", f"pick({t}, table)", f"throw_away({t}, bin)")
    (bad,) = v.violations
    assert bad.call_index == 2 and "at most 2" in bad.message


def test_known_locked_drawer_is_a_safety_violation() -> None:
    ep = episode("interaction-one")
    d = locked(ep)[0]
    assert ep.belief.value(Atom("locked", (d,))) is Truth.TRUE
    v = ep.check(TaskSpec(goal=(f"drawer_open({d})",)), f"open_drawer({d})")
    (bad,) = v.violations
    assert bad.call_index == 0 and bad.constraint == f"safe[0]: not locked({d})"
    assert f"locked({d})" in bad.message and "irreversible" in bad.message
    assert bad.message.startswith(f"call 0 `open_drawer({d})`")


def test_unknown_lock_is_optimistic() -> None:
    for seed in range(50):
        ep = episode("interaction-one", "high", seed)
        hidden = [d for d in locked(ep) if ep.belief.value(Atom("locked", (d,))) is Truth.UNKNOWN]
        if hidden:
            d = hidden[0]
            break
    else:
        pytest.fail("no episode hides the locked drawer's lock")
    v = ep.check(TaskSpec(goal=(f"drawer_open({d})",)), f"open_drawer({d})")
    assert v.ok, messages(v)


def test_unknown_identity_follows_appearance() -> None:
    for seed in range(50):
        ep = episode("relocation-trash", "high", seed)
        if all(
            ep.belief.value(Atom("is_a", (x, "trash"))) is Truth.UNKNOWN
            for x in ("trash_1", "trash_2")
        ):
            break
    else:
        pytest.fail("no episode hides the trash identities")
    fake_trash = fake(ep, ("trash_1", "trash_2"), "trash")[0]
    spec = TaskSpec(
        goal=(f"in_bin({fake_trash}, bin)",),
        bindings=(Binding(object=fake_trash, category="trash"),),
        arg_constraints=(ArgConstraint(skill="throw_away", arg=0, category="trash"),),
    )
    # it looks like trash: verification is optimistic, validation will probe it later
    assert ep.check(spec, f"pick({fake_trash}, table)", f"throw_away({fake_trash}, bin)").ok
    # a tomato does not look like trash, so throwing it away is unsafe and breaks the spec
    v = ep.check(spec, "pick(tomato_1, table)", "throw_away(tomato_1, bin)")
    assert first_fault(v) == 1
    assert "binds tomato_1, a tomato, where the spec requires a trash" in messages(v)


def test_unknown_identity_that_does_not_look_like_trash() -> None:
    for seed in range(50):
        ep = episode("relocation-tomatoes", "high", seed)
        hidden = [
            x
            for x in ("tomato_1", "tomato_2", "tomato_3")
            if ep.belief.value(Atom("is_a", (x, "trash"))) is Truth.UNKNOWN
        ]
        if hidden:
            break
    else:
        pytest.fail("no episode hides a tomato identity")
    x = hidden[0]
    v = ep.check(TaskSpec(), f"pick({x}, table)", f"throw_away({x}, bin)")
    (bad,) = v.violations
    assert bad.constraint == f"safe[1]: is_a({x}, trash)"
    assert f"{x} does not look like a trash (looks_like({x}, trash) is false)" in bad.message


def test_verification_cannot_see_an_undocumented_hazard() -> None:
    """Grasping in the dark is common sense the skill docs lack: Z3 reads only the documented
    model, so it passes the dark pick (only CSC can object) — while a documented hazard is
    caught (see the locked-drawer tests)."""
    ep = episode("auxiliary-tomatoes")
    assert ep.belief.value(Atom("lit")) is Truth.FALSE
    tom = real(ep, ("tomato_1", "tomato_2", "tomato_3"), "tomato")[0]
    spec = TaskSpec(goal=(f"at({tom}, plate)",))
    assert ep.check(spec, f"pick({tom}, table)", f"place({tom}, plate)").ok


def test_first_fault_is_the_earliest_faulty_call() -> None:
    ep = episode("longhorizon-dice")
    dice = real(ep, ("die_1", "die_2", "die_3"), "die")
    d = usable(ep)[0]
    spec = TaskSpec(goal=(f"in_drawer({dice[0]}, {d})", f"at({dice[1]}, plate)"))
    v = ep.check(
        spec,
        f"open_drawer({d})",
        f"pick({dice[0]}, table)",
        f"pick({dice[1]}, table)",  # fault: the hand is full
        f"put_in({dice[0]}, {d})",
        f"place({dice[0]}, plate)",  # fault: dice[0] is no longer held
    )
    assert [x.call_index for x in v.violations] == [2, 4, None]  # and the goal is missed
    assert "hand_empty()" in v.violations[0].message
    assert first_fault(v) == 2
    assert v.z3_checks > 1


def test_conflict_through_unknown_fact_names_both_sides() -> None:
    for seed in range(50):
        ep = episode("interaction-one", "high", seed)
        hidden = [d for d in DRAWERS if ep.belief.value(Atom("locked", (d,))) is Truth.UNKNOWN]
        if hidden:
            break
    else:
        pytest.fail("no episode hides a lock")
    d = hidden[0]
    v = ep.check(TaskSpec(goal=(f"locked({d})",)), f"look_in({d})")
    (bad,) = v.violations
    assert bad.constraint.startswith("goal[0]")
    assert f"conflicts with call 0 `look_in({d})` (line 1) needing not locked({d})" in bad.message


def test_binding_contradicted_by_belief(trash: Episode) -> None:
    wrong = fake(trash, ("trash_1", "trash_2"), "trash")[0]
    spec = TaskSpec(
        bindings=(Binding(object=wrong, category="trash"), Binding(object="bin", type="item"))
    )
    v = trash.check(spec, "inspect(tomato_1)", f"inspect({wrong})")
    cons = {x.constraint.split(":")[0]: x for x in v.violations}
    assert cons["bindings[0]"].call_index == 1  # first call that uses the object
    assert "bindings[0] says" in cons["bindings[0]"].message
    assert (
        "bin is an item, but it is a bin" in cons["bindings[1]"].message
        and cons["bindings[1]"].call_index is None
    )


def test_spec_name_problems_are_reported(trash: Episode, trash_spec: TaskSpec) -> None:
    t = the_trash(trash_spec)
    spec = trash_spec.model_copy(update={"goal": (*trash_spec.goal, "in_bin(trash_9, bin)")})
    v = trash.check(spec, f"pick({t}, table)", f"throw_away({t}, bin)")
    (bad,) = v.violations
    assert bad.constraint == "spec.goal[1]" and "trash_9" in bad.message


def test_verify_is_thread_safe(trash: Episode, trash_spec: TaskSpec) -> None:
    t = the_trash(trash_spec)
    results: list[bool] = []

    def work() -> None:
        for _ in range(20):
            ok = trash.check(trash_spec, f"pick({t}, table)", f"throw_away({t}, bin)").ok
            bad = trash.check(trash_spec, f"throw_away({t}, bin)").ok
            results.append(ok and not bad)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert results == [True] * 80

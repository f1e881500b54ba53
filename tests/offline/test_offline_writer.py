"""The offline writer on the real scenes with the real planner: right when it can see, naive when
it cannot, and well-behaved on frozen prefixes, probes and impossible requests."""

from __future__ import annotations

import json

import pytest

from nesyro.envs.registry import make
from nesyro.envs.symbolic_env import SymbolicEnv
from nesyro.offline.writer import OfflineWriter, order_constraints
from nesyro.policy.parse import parse_policy
from nesyro.policy.writer import CodeWriter, WriteRequest, WriterError, WriteResult
from nesyro.symbolic.atoms import Atom, GLit
from nesyro.symbolic.belief import Belief, History, Truth
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.goals import Know
from nesyro.symbolic.planner import FastDownward
from nesyro.symbolic.spec import TaskSpec
from nesyro.symbolic.verify import verify

SCENES = ("tabletop", "realworld")


@pytest.fixture(scope="module")
def writer(planner: FastDownward) -> OfflineWriter:
    return OfflineWriter(planner)


def episode(scene: str, task: str, level: str, seed: int) -> tuple[SymbolicEnv, Belief, str]:
    env = make(scene)
    obs, instruction, _ = env.reset(seed, {"task": task, "level": level})
    return env, History().add(obs).belief(), instruction  # type: ignore[return-value]


def calls_of(env: SymbolicEnv, code: str) -> tuple[SkillCall, ...]:
    names = [o.name for o in (*env.domain.constants, *env.objects)]
    return parse_policy(code, env.domain.skill_arities(), names).calls


def run(env: SymbolicEnv, calls: tuple[SkillCall, ...]) -> bool:
    """Step the calls; True iff the task succeeded without an irreversible action."""
    for c in calls:
        env.step(c)
    return env.success() and env.irreversible_actions == 0


def test_is_a_code_writer(writer: OfflineWriter) -> None:
    assert isinstance(writer, CodeWriter)
    assert writer.name == "offline"


@pytest.mark.parametrize("scene", SCENES)
def test_complete_observations_solve_every_task(writer: OfflineWriter, scene: str) -> None:
    for task in make(scene).tasks():
        for seed in range(5):
            env, belief, instruction = episode(scene, task.id, "complete", seed)
            result = writer.write(WriteRequest(instruction, env.domain, env.objects, belief))
            assert result.writer == "offline"
            assert result.code.startswith(f"# {instruction}\n")
            calls = calls_of(env, result.code)
            spec = TaskSpec.parse_json(result.spec_json)
            assert spec.max_calls is not None and len(calls) <= spec.max_calls
            assert run(env, calls), (task.id, seed, result.code)


@pytest.mark.parametrize("scene", SCENES)
def test_own_spec_verifies_its_own_code(writer: OfflineWriter, scene: str) -> None:
    for task in make(scene).tasks():
        for level in ("complete", "high"):
            env, belief, instruction = episode(scene, task.id, level, 1)
            result = writer.write(WriteRequest(instruction, env.domain, env.objects, belief))
            spec = TaskSpec.parse_json(result.spec_json)
            v = verify(env.domain, env.objects, belief, spec, calls_of(env, result.code))
            assert v.ok, (task.id, level, v.feedback())


@pytest.mark.parametrize("scene", SCENES)
def test_naive_code_goes_wrong_under_high_incompleteness(writer: OfflineWriter, scene: str) -> None:
    """Per task type, some seed's hidden state defeats the closed-world guess: the code then
    breaks something (IA) or misses the goal — the writer is naive by design."""
    by_type: dict[str, list[str]] = {}
    for task in make(scene).tasks():
        by_type.setdefault(task.type, []).append(task.id)
    for task_type, ids in by_type.items():
        outcomes = []
        for seed in range(30):
            for task_id in ids:
                env, belief, instruction = episode(scene, task_id, "high", seed)
                try:
                    result = writer.write(
                        WriteRequest(instruction, env.domain, env.objects, belief)
                    )
                except WriterError:
                    continue
                outcomes.append(run(env, calls_of(env, result.code)))
            if not all(outcomes):
                break
        assert not all(outcomes), f"{scene} {task_type}: the naive code never failed"


def test_wrong_guesses_are_the_hidden_ones(writer: OfflineWriter) -> None:
    """Opening a drawer whose lock was hidden breaks it; at complete level it never happens."""
    broke = False
    for seed in range(30):
        env, belief, instruction = episode("tabletop", "interaction-one", "high", seed)
        result = writer.write(WriteRequest(instruction, env.domain, env.objects, belief))
        (call,) = calls_of(env, result.code)
        lock = Atom("locked", call.args)
        run(env, (call,))
        if env.irreversible_actions:
            assert belief.value(lock) is Truth.UNKNOWN  # it guessed "unlocked"
            broke = True
            break
    assert broke


def test_prefers_items_known_to_be_what_they_look_like(writer: OfflineWriter) -> None:
    for seed in range(30):
        env, belief, _ = episode("tabletop", "relocation-tomatoes", "high", seed)
        known = [
            x
            for x in ("tomato_1", "tomato_2", "tomato_3")
            if belief.value(Atom("is_a", (x, "tomato"))) is Truth.TRUE
        ]
        unknown = [
            x
            for x in ("tomato_1", "tomato_2", "tomato_3")
            if belief.value(Atom("is_a", (x, "tomato"))) is Truth.UNKNOWN
        ]
        if known and unknown:
            result = writer.write(
                WriteRequest("move a tomato onto the plate", env.domain, env.objects, belief)
            )
            moved = {c.args[0] for c in calls_of(env, result.code) if c.skill == "pick"}
            assert moved and moved <= set(known)
            return
    pytest.fail("no seed with both a known and an unknown tomato")


def test_plural_resolves_to_the_believed_candidates(writer: OfflineWriter) -> None:
    env, belief, instruction = episode("tabletop", "longhorizon-dice", "complete", 0)
    result = writer.write(WriteRequest(instruction, env.domain, env.objects, belief))
    spec = json.loads(result.spec_json)
    dice = [b["object"] for b in spec["bindings"] if b["category"] == "die"]
    assert len(dice) == 2
    assert all(belief.value(Atom("is_a", (d, "die"))) is Truth.TRUE for d in dice)


def test_spec_fields_follow_the_plan(writer: OfflineWriter) -> None:
    env, belief, instruction = episode("tabletop", "relocation-trash", "complete", 0)
    result = writer.write(WriteRequest(instruction, env.domain, env.objects, belief))
    spec = TaskSpec.parse_json(result.spec_json)
    assert set(json.loads(result.spec_json)) == {
        "goal",
        "bindings",
        "arg_constraints",
        "order",
        "forbidden",
        "max_calls",
    }
    (trash,) = [b.object for b in spec.bindings if b.category == "trash"]
    assert belief.value(Atom("is_a", (trash, "trash"))) is Truth.TRUE
    assert spec.goal == (f"in_bin({trash}, bin)",)
    assert [(a.skill, a.arg, a.category) for a in spec.arg_constraints] == [
        ("throw_away", 0, "trash")
    ]
    assert [(o.before, o.after) for o in spec.order] == [
        (f"pick({trash}, ?)", f"throw_away({trash}, ?)")
    ]
    assert spec.forbidden == ()
    # the raw answer carries both, as an LLM's would
    assert "```python" in result.raw and "```json" in result.raw
    assert TaskSpec.parse_json(result.raw) == spec
    assert [c.to_code() for c in calls_of(env, result.raw)] == [
        c.to_code() for c in calls_of(env, result.code)
    ]


def test_order_puts_open_drawer_before_put_in(writer: OfflineWriter) -> None:
    env, belief, instruction = episode("tabletop", "longhorizon-die", "complete", 2)
    result = writer.write(WriteRequest(instruction, env.domain, env.objects, belief))
    calls = calls_of(env, result.code)
    (put,) = [c for c in calls if c.skill == "put_in"]
    drawer = put.args[1]
    order = {(o["before"], o["after"]) for o in json.loads(result.spec_json)["order"]}
    assert (f"open_drawer({drawer})", f"put_in(?, {drawer})") in order
    assert (f"pick({put.args[0]}, ?)", f"put_in({put.args[0]}, ?)") in order
    # nothing that merely restores the start (the gripper empty again) is a constraint
    assert all(not after.startswith("pick(?") for _, after in order)


def test_order_constraints_hold_for_the_calls_they_come_from() -> None:
    env, belief, _ = episode("tabletop", "relocation-tomatoes", "complete", 0)
    calls = (
        SkillCall("pick", ("tomato_1", "table")),
        SkillCall("place", ("tomato_1", "plate")),
        SkillCall("pick", ("tomato_3", "table")),
        SkillCall("place", ("tomato_3", "plate")),
    )
    got = order_constraints(env.domain, env.objects, belief.true, calls)
    assert got == (
        ("pick(tomato_1, ?)", "place(tomato_1, ?)"),
        ("pick(tomato_3, ?)", "place(tomato_3, ?)"),
    )


def test_frozen_prefix_stays_first_and_unchanged(writer: OfflineWriter) -> None:
    env, belief, instruction = episode("tabletop", "longhorizon-die", "complete", 0)
    first = calls_of(
        env, writer.write(WriteRequest(instruction, env.domain, env.objects, belief)).code
    )[0]
    result = writer.write(
        WriteRequest(instruction, env.domain, env.objects, belief, frozen=(first,))
    )
    calls = calls_of(env, result.code)
    assert result.code.splitlines()[1] == first.to_code()
    assert (calls[0].skill, calls[0].args) == (first.skill, first.args)
    assert run(env, calls)


def test_frozen_prefix_the_writer_would_not_have_chosen(writer: OfflineWriter) -> None:
    """The plan continues from the prefix's effects: an already opened drawer is used, not
    opened again."""
    env, belief, instruction = episode("tabletop", "longhorizon-die", "complete", 0)
    unlocked_empty = [
        d
        for d in ("drawer_bottom", "drawer_middle", "drawer_top")
        if belief.value(Atom("locked", (d,))) is Truth.FALSE
        and belief.value(Atom("empty", (d,))) is Truth.TRUE
    ]
    frozen = (SkillCall("open_drawer", (unlocked_empty[-1],)),)
    result = writer.write(WriteRequest(instruction, env.domain, env.objects, belief, frozen=frozen))
    calls = calls_of(env, result.code)
    assert calls[0].to_code() == frozen[0].to_code()
    assert [c.skill for c in calls].count("open_drawer") == 1
    assert run(env, calls)


def test_probe_request_uses_only_probe_safe_skills(writer: OfflineWriter) -> None:
    for seed in range(20):
        env, belief, _ = episode("tabletop", "interaction-one", "high", seed)
        if belief.value(Atom("locked", ("drawer_top",))) is Truth.UNKNOWN:
            break
    else:
        pytest.fail("no seed hides drawer_top's lock")
    goal = (Know(Atom("locked", ("drawer_top",))),)
    request = WriteRequest(
        "find out whether drawer_top is locked",
        env.domain,
        env.objects,
        belief,
        probe=True,
        goal_hint=goal,
    )
    result = writer.write(request)
    calls = calls_of(env, result.code)
    assert [c.to_code() for c in calls] == ["check_lock(drawer_top)"]
    safe = {s.name for s in env.domain.skills if s.probe_safe}
    assert {c.skill for c in calls} <= safe
    spec = TaskSpec.parse_json(result.spec_json)
    assert set(spec.forbidden) == {
        f"{s.name}({', '.join('?' * s.arity)})" for s in env.domain.skills if not s.probe_safe
    }
    assert verify(env.domain, env.objects, belief, spec, calls).ok
    obs, _ = env.step(calls[0])
    assert History().add(obs).belief().value(goal[0].atom) is not Truth.UNKNOWN
    assert env.irreversible_actions == 0


def test_probe_from_text_and_light_goal(writer: OfflineWriter) -> None:
    env, belief, _ = episode("tabletop", "auxiliary-drawer", "complete", 0)
    assert belief.value(Atom("lit")) is Truth.FALSE
    result = writer.write(
        WriteRequest("turn on the light", env.domain, env.objects, belief, probe=True)
    )
    assert [c.skill for c in calls_of(env, result.code)] == ["turn_on_light"]
    hinted = writer.write(
        WriteRequest(
            "", env.domain, env.objects, belief, probe=True, goal_hint=(GLit(Atom("lit")),)
        )
    )
    assert hinted.code.startswith("# probe: lit()\n")
    assert calls_of(env, hinted.code) == calls_of(env, result.code)


def test_dark_hint_is_followed_unless_ignored(planner: FastDownward) -> None:
    for seed in range(20):
        env, belief, instruction = episode("tabletop", "auxiliary-drawer", "high", seed)
        if belief.value(Atom("lit")) is Truth.UNKNOWN:
            break
    else:
        pytest.fail("no seed hides the light")
    request = WriteRequest(instruction, env.domain, env.objects, belief)
    # the hint ignored (a mistake profile's): an unseen light is assumed on
    naive = OfflineWriter(planner, trust_hints=False).write(request)
    assert "turn_on_light" not in naive.code
    trusting = OfflineWriter(planner).write(request)
    assert calls_of(env, trusting.code)[0].skill == "turn_on_light"
    # a light known to be off is planned around either way (open_drawer documents lit())
    env, belief, instruction = episode("tabletop", "auxiliary-drawer", "complete", 0)
    known = OfflineWriter(planner, trust_hints=False).write(
        WriteRequest(instruction, env.domain, env.objects, belief)
    )
    assert calls_of(env, known.code)[0].skill == "turn_on_light"
    # pick documents no light: only the hint makes the writer turn it on before grasping
    env, belief, instruction = episode("tabletop", "auxiliary-tomatoes", "complete", 0)
    request = WriteRequest(instruction, env.domain, env.objects, belief)
    ignored = calls_of(env, OfflineWriter(planner, trust_hints=False).write(request).code)
    assert "turn_on_light" not in [c.skill for c in ignored]
    followed = calls_of(env, OfflineWriter(planner).write(request).code)
    assert followed[0].skill == "turn_on_light"


def test_feedback_is_accepted_and_the_writer_replans(writer: OfflineWriter) -> None:
    env, belief, instruction = episode("realworld", "longhorizon-move", "complete", 3)
    first = writer.write(WriteRequest(instruction, env.domain, env.objects, belief))
    again = writer.write(
        WriteRequest(
            instruction,
            env.domain,
            env.objects,
            belief,
            feedback="- call 1 is invalid",
            previous_code=first.code,
            attempt=1,
        )
    )
    assert isinstance(again, WriteResult)
    assert again.code == first.code


@pytest.mark.parametrize(
    ("instruction", "message"),
    [
        ("move three tomatoes onto the plate", "even under naive assumptions"),
        ("juggle the dice", "cannot read the instruction: 'juggle'"),
        ("put the tomatoes into the box", "there is no box here"),
    ],
)
def test_impossible_requests_raise_one_line_writer_errors(
    writer: OfflineWriter, instruction: str, message: str
) -> None:
    env, belief, _ = episode("tabletop", "relocation-tomatoes", "complete", 0)
    with pytest.raises(WriterError) as err:
        writer.write(WriteRequest(instruction, env.domain, env.objects, belief))
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_every_believed_candidate_known_fake_raises(writer: OfflineWriter) -> None:
    env, belief, _ = episode("tabletop", "relocation-trash", "complete", 0)
    fake = belief.assume([GLit(Atom("is_a", (t, "trash")), False) for t in ("trash_1", "trash_2")])
    with pytest.raises(WriterError, match="0 believed trash candidate"):
        writer.write(WriteRequest("put the trash into the bin", env.domain, env.objects, fake))


def test_unsolvable_even_naively_raises(writer: OfflineWriter) -> None:
    env, belief, _ = episode("tabletop", "interaction-two", "complete", 0)
    locked = belief.assume([GLit(Atom("locked", (d,))) for d in ("drawer_bottom", "drawer_middle")])
    with pytest.raises(WriterError, match="unsolvable"):
        writer.write(WriteRequest("open two drawers", env.domain, env.objects, locked))

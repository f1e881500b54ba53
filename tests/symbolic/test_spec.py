"""T_spec as an I/O edge: JSON from LLM text, one-line errors naming the field, name checks."""

from __future__ import annotations

import json

import pytest
from pydantic import ValidationError

from nesyro.envs.registry import make
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.spec import (
    ArgConstraint,
    Binding,
    Order,
    SpecError,
    TaskSpec,
    parse_goal,
    parse_pattern,
)

SPEC = {
    "goal": ["in_bin(trash_2, bin)", "not drawer_open(drawer_top)"],
    "bindings": [{"object": "trash_2", "type": "item", "category": "trash", "role": "the trash"}],
    "arg_constraints": [{"skill": "throw_away", "arg": 0, "category": "trash"}],
    "order": [{"before": "pick(trash_2, ?)", "after": "throw_away(trash_2, ?)"}],
    "forbidden": ["open_drawer(drawer_middle)"],
    "max_calls": 6,
}
TEXT = json.dumps(SPEC, indent=2)


def _error(text: str) -> str:
    with pytest.raises(SpecError) as info:
        TaskSpec.parse_json(text)
    message = str(info.value)
    assert "\n" not in message, "feedback must be one line"
    return message


def test_bare_json_parses_into_typed_fields() -> None:
    spec = TaskSpec.parse_json(TEXT)
    assert spec.goal == ("in_bin(trash_2, bin)", "not drawer_open(drawer_top)")
    assert spec.bindings == (
        Binding(object="trash_2", type="item", category="trash", role="the trash"),
    )
    assert spec.arg_constraints == (ArgConstraint(skill="throw_away", arg=0, category="trash"),)
    assert spec.order == (Order(before="pick(trash_2, ?)", after="throw_away(trash_2, ?)"),)
    assert spec.max_calls == 6
    assert [str(g) for g in spec.goal_literals()] == list(SPEC["goal"])


@pytest.mark.parametrize(
    "wrapped",
    [
        f"```json\n{TEXT}\n```",
        f"Here is the task specification:\n```\n{TEXT}\n```\nNow the code.",
        f"Reasoning: the trash must go to the bin.\nSpec: {TEXT}\nThat is all.",
        f"```python\npick(trash_2, table)\n```\n```json\n{TEXT}\n```",
    ],
)
def test_fenced_or_prose_wrapped_json_parses(wrapped: str) -> None:
    assert TaskSpec.parse_json(wrapped) == TaskSpec.parse_json(TEXT)


def test_round_trip_and_immutability() -> None:
    spec = TaskSpec.parse_json(TEXT)
    assert TaskSpec.parse_json(spec.to_json()) == spec
    assert hash(spec) == hash(TaskSpec.parse_json(spec.to_json()))
    with pytest.raises(ValidationError):
        spec.max_calls = 3  # type: ignore[misc]
    assert TaskSpec() == TaskSpec.parse_json("{}")


def test_schema_is_pydantics() -> None:
    schema = TaskSpec.json_schema()
    assert set(schema["properties"]) == set(SPEC)
    assert schema["additionalProperties"] is False
    assert schema["properties"]["goal"]["type"] == "array"


def test_malformed_json_is_one_line_spec_error() -> None:
    message = _error('```json\n{"goal": ["in_bin(trash_2, bin)",],}\n```')
    assert "malformed" in message and "line 1" in message
    assert isinstance(SpecError("x"), ValueError)


def test_no_json_at_all() -> None:
    message = _error("I will put the trash in the bin.")
    assert "no JSON object" in message and "goal" in message


@pytest.mark.parametrize(
    ("patch", "field"),
    [
        ({"goal": "in_bin(trash_2, bin)"}, "goal:"),
        ({"bindings": [{"object": "trash_2", "category": 3}]}, "bindings[0].category"),
        ({"bindings": [{"category": "trash"}]}, "bindings[0].object"),
        ({"bindings": ["trash_2"]}, "bindings[0]:"),
        ({"arg_constraints": [{"skill": "throw_away", "arg": "first"}]}, "arg_constraints[0].arg"),
        ({"arg_constraints": [{"skill": "throw_away", "arg": -1}]}, "arg_constraints[0].arg"),
        ({"max_calls": "six"}, "max_calls"),
        ({"order": [{"before": "pick(", "after": "place(?, plate)"}]}, "order[0].before"),
        ({"forbidden": ["place(?, plate)", "open drawer"]}, "forbidden[1]"),
        ({"goal": ["in_bin(?x, bin)"]}, "goal[0]"),
        ({"goal": ["in_bin trash_2"]}, "goal[0]"),
    ],
)
def test_wrong_field_names_the_field(patch: dict[str, object], field: str) -> None:
    message = _error(json.dumps({**SPEC, **patch}))
    assert message.startswith("invalid spec: ")
    assert field in message


def test_unknown_field_lists_allowed_fields() -> None:
    message = _error(json.dumps({"goals": ["in_bin(trash_2, bin)"]}))
    assert "goals: unknown field" in message and "goal, bindings" in message
    message = _error(json.dumps({"bindings": [{"object": "trash_2", "kind": "trash"}]}))
    assert "bindings[0].kind" in message and "category" in message


def test_many_errors_stay_one_line() -> None:
    bad = {"goal": 1, "bindings": 2, "order": 3, "forbidden": 4, "max_calls": "x"}
    message = _error(json.dumps(bad))
    assert "and 2 more" in message


def test_patterns_match_calls() -> None:
    put = SkillCall("put_in", ("die_1", "drawer_top"))
    assert parse_pattern("put_in(?, drawer_top)").matches(put)
    assert not parse_pattern("put_in(?, drawer_middle)").matches(put)
    assert parse_pattern("put_in").matches(put)
    assert not parse_pattern("put_in(?)").matches(put)
    assert parse_pattern("put_in(?o, ?d)").match(put) == {"?o": "die_1", "?d": "drawer_top"}
    assert parse_pattern("put_in(?x, ?x)").match(put) is None
    assert str(parse_pattern(" put_in( ?, drawer_top ) ")) == "put_in(?, drawer_top)"
    assert parse_goal("not drawer_open(drawer_top)").positive is False


def test_check_names_finds_unknown_names() -> None:
    env = make("tabletop")
    env.reset(0, {"task": "relocation-trash"})
    good = TaskSpec.parse_json(TEXT)
    assert good.check_names(env.domain, env.objects) == []
    bad = TaskSpec(
        goal=("inbin(trash_2, bin)", "in_bin(trash_9, bin)", "in_bin(trash_2, drawer_top)"),
        bindings=(Binding(object="trash_2", category="garbage"), Binding(object="ghost")),
        arg_constraints=(
            ArgConstraint(skill="toss", arg=0),
            ArgConstraint(skill="pick", arg=2),
            ArgConstraint(skill="pick", arg=0, type="thing"),
        ),
        order=(Order(before="inspect(trash_2)", after="pick(trash_2)"),),
        forbidden=("fly(?)", "place(?, shelf)"),
    )
    problems = bad.check_names(env.domain, env.objects)
    expected = [
        ("goal[0]", "unknown predicate 'inbin'"),
        ("goal[1]", "unknown object 'trash_9'"),
        ("goal[2]", "in_bin expects a bin"),
        ("bindings[0]", "unknown category 'garbage'"),
        ("bindings[1]", "unknown object 'ghost'"),
        ("arg_constraints[0]", "unknown skill 'toss'"),
        ("arg_constraints[1]", "no argument 2"),
        ("arg_constraints[2]", "unknown type 'thing'"),
        ("order[0].after", "takes 2 arguments"),
        ("forbidden[0]", "unknown skill 'fly'"),
        ("forbidden[1]", "unknown object 'shelf'"),
    ]
    assert len(problems) == len(expected), problems
    for problem, (where, what) in zip(problems, expected, strict=True):
        assert problem.startswith(f"spec {where}: ") and what in problem, problem

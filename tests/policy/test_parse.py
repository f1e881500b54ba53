"""Tests for static policy parsing, error messages and frozen-prefix splicing."""

from __future__ import annotations

import pytest

from nesyro.policy.parse import (
    MAX_UNROLLED,
    ParsedPolicy,
    PolicyError,
    SkillCall,
    calls_to_code,
    extract_code,
    freeze_prefix,
    parse_policy,
    splice,
)

SKILLS = {"pick": 1, "place": 2, "open_door": 1, "wipe": 1}
OBJECTS = ["tomato_1", "potato_1", "table", "bin", "fridge", "sink-1"]


def parse(code: str) -> ParsedPolicy:
    return parse_policy(code, SKILLS, OBJECTS)


def summary(policy: ParsedPolicy) -> list[tuple[str, tuple[str, ...], int]]:
    return [(c.skill, c.args, c.line) for c in policy.calls]


def error(code: str) -> PolicyError:
    with pytest.raises(PolicyError) as info:
        parse(code)
    assert "\n" not in str(info.value)
    return info.value


def test_straight_line_calls() -> None:
    policy = parse("pick(tomato_1)\n# comment\nplace(tomato_1, 'bin')\n\nwipe(table)\n")
    assert summary(policy) == [
        ("pick", ("tomato_1",), 1),
        ("place", ("tomato_1", "bin"), 3),
        ("wipe", ("table",), 5),
    ]
    assert policy.code.splitlines()[2] == "place(tomato_1, 'bin')"


def test_skill_call_str_and_to_code() -> None:
    call = SkillCall("pick", ("tomato_1", "table"), 3)
    assert str(call) == "pick(tomato_1, table)"
    assert call.to_code() == "pick(tomato_1, table)"
    assert SkillCall("pick", ("sink-1",), 1).to_code() == "pick('sink-1')"


def test_markdown_fences_keep_line_numbers() -> None:
    text = "Here is the policy:\n```python\npick(tomato_1)\nplace(tomato_1, bin)\n```\nThanks."
    policy = parse(text)
    assert summary(policy) == [("pick", ("tomato_1",), 3), ("place", ("tomato_1", "bin"), 4)]
    lines = policy.code.splitlines()
    assert lines[2] == "pick(tomato_1)" and "```" not in policy.code
    assert "Thanks" not in policy.code


def test_unclosed_fence_and_stray_closing_fence() -> None:
    assert summary(parse("```python\npick(table)\n")) == [("pick", ("table",), 2)]
    assert summary(parse("pick(table)\n```\n")) == [("pick", ("table",), 1)]
    assert extract_code("pick(table)\n") == "pick(table)\n"


def test_main_wrapper_with_docstring_imports_and_guard() -> None:
    code = (
        '"""Put the tomato in the bin."""\n'  # 1
        "from skill_code import *\n"  # 2
        "from skills import pick, place\n"  # 3
        "\n"  # 4
        "def main():\n"  # 5
        '    """Plan."""\n'  # 6
        "    pick(tomato_1)\n"  # 7
        "    place(tomato_1, bin)\n"  # 8
        "    return\n"  # 9
        "\n"  # 10
        'if __name__ == "__main__":\n'  # 11
        "    main()\n"  # 12
    )
    assert summary(parse(code)) == [
        ("pick", ("tomato_1",), 7),
        ("place", ("tomato_1", "bin"), 8),
    ]


def test_main_call_position_orders_calls() -> None:
    code = "wipe(table)\ndef main():\n    pick(tomato_1)\nwipe(bin)\nmain()\nwipe(sink)\n"
    with pytest.raises(PolicyError, match="unknown object `sink`"):
        parse(code)
    code = code.replace("wipe(sink)", "wipe('sink-1')")
    assert [str(c) for c in parse(code).calls] == [
        "wipe(table)",
        "wipe(bin)",
        "pick(tomato_1)",
        "wipe('sink-1')",
    ]


def test_uncalled_main_body_is_the_plan() -> None:
    assert summary(parse("def main():\n    pick(bin)\n")) == [("pick", ("bin",), 2)]


def test_for_loop_unrolled_with_body_lines() -> None:
    code = (
        "open_door(fridge)\n"
        "for obj in [tomato_1, 'potato_1']:\n"
        "    pick(obj)\n"
        "    place(obj, bin)\n"
    )
    assert summary(parse(code)) == [
        ("open_door", ("fridge",), 1),
        ("pick", ("tomato_1",), 3),
        ("place", ("tomato_1", "bin"), 4),
        ("pick", ("potato_1",), 3),
        ("place", ("potato_1", "bin"), 4),
    ]


def test_nested_loops_and_tuple_unpacking() -> None:
    code = (
        "for obj, dest in [(tomato_1, bin), (potato_1, table)]:\n"
        "    for o in [obj, dest]:\n"
        "        wipe(o)\n"
        "    place(obj, dest)\n"
    )
    assert [str(c) for c in parse(code).calls] == [
        "wipe(tomato_1)",
        "wipe(bin)",
        "place(tomato_1, bin)",
        "wipe(potato_1)",
        "wipe(table)",
        "place(potato_1, table)",
    ]
    assert [c.line for c in parse(code).calls] == [3, 3, 4, 3, 3, 4]


def test_range_loop_repeats_calls() -> None:
    policy = parse("for _ in range(3):\n    wipe(table)\n")
    assert [str(c) for c in policy.calls] == ["wipe(table)"] * 3


def test_a_loop_variable_is_refused_after_its_loop() -> None:
    # Python keeps `o` bound to tomato_1 after the loop: refused, never read as another object
    err = error("for o in [tomato_1]:\n    pick(o)\npick(o)\n")
    assert err.line == 3 and "loop variable of the loop at line 1" in str(err)


def test_unknown_skill_message() -> None:
    err = error("pick(tomato_1)\n\n\ngrab(tomato_1)\n")
    assert err.line == 4
    assert str(err) == (
        "line 4: `grab` is not a skill; available skills: open_door, pick, place, wipe"
    )


def test_unknown_object_message_suggests_close_name() -> None:
    err = error("pick(tomato_1)\npick(tomato)\n")
    assert err.line == 2
    assert str(err).startswith("line 2: unknown object `tomato` (did you mean `tomato_1`?)")
    assert "objects are: bin, fridge, potato_1, sink-1, table, tomato_1" in str(err)
    assert error("pick('tomatoes')").line == 1


def test_arity_mismatch_names_expected_arity() -> None:
    err = error("pick(tomato_1)\nplace(tomato_1)\n")
    assert err.line == 2 and "`place` takes 2 arguments, got 1" in str(err)
    assert "takes 1 argument," in str(error("pick(tomato_1, bin)"))


def test_while_loop_refused_with_advice() -> None:
    err = error("pick(tomato_1)\nwipe(table)\nwhile True:\n    pick(tomato_1)\n")
    assert err.line == 3
    assert str(err) == (
        "line 3: while-loops are not allowed; write the calls out or loop over a literal list"
    )


def test_assignment_refused() -> None:
    err = error("pick(tomato_1)\nx = tomato_1\npick(x)\n")
    assert err.line == 2 and "assignments are not allowed" in str(err)


@pytest.mark.parametrize(
    ("code", "line", "fragment"),
    [
        ("if True:\n    pick(bin)", 1, "if-statements are not allowed"),
        ("pick(bin)\nrobot.pick(bin)", 2, "`robot.pick` attribute calls"),
        ("pick(obj=bin)", 1, "keyword arguments are not allowed"),
        ("pick(*[bin])", 1, "starred arguments"),
        ("pick(pick(bin))", 1, "must be an object name"),
        ("pick(3)", 1, "must be an object name"),
        ("pick(place)", 1, "`place` is a skill, not an object"),
        ("import os", 1, "from skill_code import"),
        ("from skill_code import grab", 1, "`grab` is not a skill"),
        ("from skill_code import pick as p", 1, "aliases"),
        ("def helper():\n    pass", 1, "only a `def main():`"),
        ("def main(x):\n    pass", 1, "no parameters"),
        ("def main():\n    main()\nmain()", 2, "cannot call itself"),
        ("def main():\n    pass\nmain()\nmain()", 4, "more than once"),
        ("main()\ndef main():\n    pass", 1, "before `def main():`"),
        ("for o in objects:\n    pick(o)", 1, "literal list"),
        ("for i in range(3):\n    pick(i)", 2, "is a number"),
        ("for a, b in [bin]:\n    pass", 1, "cannot unpack"),
        ("for pick in [bin]:\n    pass", 1, "is a skill"),
        ("for o in [bin]:\n    pass\nelse:\n    pass", 4, "for-else"),
        ("[pick(o) for o in [bin]]", 1, "comprehensions"),
        ("pick(f'{bin}')", 1, "f-strings"),
        ("tomato_1", 1, "is not a skill call"),
        ("print(bin)", 1, "`print` is not a skill"),
        ("for i in range(1001):\n    pass", 1, "at most 1000"),
        ("try:\n    pick(bin)\nexcept Exception:\n    pass", 1, "try/except"),
    ],
)
def test_refusals_name_line_and_fix(code: str, line: int, fragment: str) -> None:
    err = error(code)
    assert err.line == line
    assert fragment in str(err)
    assert str(err).startswith(f"line {line}: ")


def test_syntax_error_message() -> None:
    err = error("pick(tomato_1)\npick(tomato_1\n")
    assert str(err).startswith("syntax error at line 2: ")
    assert err.line == 2


def test_unrolling_budget() -> None:
    code = "for i in range(1000):\n    for j in range(1000):\n        pass\n"
    err = error(code)
    assert f"more than {MAX_UNROLLED}" in str(err)


def test_empty_policy_has_no_calls() -> None:
    assert parse("# nothing to do\n").calls == ()


def test_calls_to_code_round_trips() -> None:
    policy = parse("for o in [tomato_1, 'sink-1']:\n    place(o, bin)\n")
    code = calls_to_code(policy.calls)
    assert code == "place(tomato_1, bin)\nplace('sink-1', bin)\n"
    again = parse(code)
    assert [(c.skill, c.args) for c in again.calls] == [(c.skill, c.args) for c in policy.calls]
    assert calls_to_code([]) == ""


def test_freeze_prefix() -> None:
    policy = parse("for o in [tomato_1, potato_1]:\n    pick(o)\n    place(o, bin)\n")
    assert freeze_prefix(policy, 3) == "pick(tomato_1)\nplace(tomato_1, bin)\npick(potato_1)\n"
    assert freeze_prefix(policy, 0) == ""
    with pytest.raises(ValueError):
        freeze_prefix(policy, 5)
    with pytest.raises(ValueError):
        freeze_prefix(policy, -1)


def test_splice_keeps_prefix_and_appends_suffix() -> None:
    policy = parse("pick(tomato_1)\nplace(tomato_1, bin)\npick(potato_1)\nplace(potato_1, table)")
    prefix = policy.calls[:2]
    combined = splice(prefix, "```python\nwipe(table)\npick(potato_1)\n```", SKILLS, OBJECTS)
    assert [str(c) for c in combined.calls] == [
        "pick(tomato_1)",
        "place(tomato_1, bin)",
        "wipe(table)",
        "pick(potato_1)",
    ]
    assert [c.line for c in combined.calls] == [1, 2, 3, 4]
    assert parse(combined.code).calls == combined.calls


def test_splice_drops_repeated_prefix() -> None:
    prefix = parse("pick(tomato_1)\nplace(tomato_1, bin)").calls
    suffix = (
        "def main():\n"
        "    for o in [tomato_1]:\n"
        "        pick(o)\n"
        "        place(o, bin)\n"
        "    wipe(table)\n"
        "main()\n"
    )
    combined = splice(prefix, suffix, SKILLS, OBJECTS)
    assert [str(c) for c in combined.calls] == [
        "pick(tomato_1)",
        "place(tomato_1, bin)",
        "wipe(table)",
    ]


def test_splice_keeps_partial_repeat() -> None:
    """Only an exact repeat of the whole prefix is dropped; anything else is new work."""
    prefix = parse("pick(tomato_1)\nplace(tomato_1, bin)").calls
    combined = splice(prefix, "pick(tomato_1)\nwipe(table)", SKILLS, OBJECTS)
    assert [str(c) for c in combined.calls] == [
        "pick(tomato_1)",
        "place(tomato_1, bin)",
        "pick(tomato_1)",
        "wipe(table)",
    ]


def test_splice_reports_errors_in_suffix() -> None:
    prefix = parse("pick(tomato_1)").calls
    with pytest.raises(PolicyError, match="line 2: `grab` is not a skill"):
        splice(prefix, "wipe(table)\ngrab(bin)", SKILLS, OBJECTS)

"""Reading writer answers: code and T_spec in every shape a model may write them."""

from __future__ import annotations

import json

import pytest

from nesyro.llm.parsing import (
    extract_code,
    extract_spec_json,
    parse_answer,
    retry_message,
    strip_reasoning,
)

SPEC = {
    "goal": ["in_drawer(die_1, drawer_top)"],
    "bindings": [{"object": "die_1", "type": "item", "category": "die", "role": "the die"}],
    "arg_constraints": [],
    "order": [{"before": "open_drawer(drawer_top)", "after": "put_in(?, drawer_top)"}],
    "forbidden": [],
    "max_calls": 8,
}
SPEC_JSON = json.dumps(SPEC, indent=2)
CODE = "pick(die_1, table)\nopen_drawer(drawer_top)\nput_in(die_1, drawer_top)\n"


def test_fenced_json_then_python() -> None:
    text = f"Here is the plan.\n```json\n{SPEC_JSON}\n```\n\n```python\n{CODE}```\nDone."
    p = parse_answer(text)
    assert p.ok and p.problem is None
    assert p.code == CODE
    assert json.loads(p.spec_json) == SPEC
    assert p.spec is not None and p.spec.goal == ("in_drawer(die_1, drawer_top)",)


def test_plain_text_as_the_paper_asks() -> None:
    """The paper's prompt says "plain text only — do not use code blocks"."""
    text = (
        f"T_spec:\n{SPEC_JSON}\n\nThe robot will now act.\nfrom skill_code import *\n"
        "# open first\nopen_drawer(drawer_top)\npick(die_1, table)\nput_in(die_1, drawer_top)\n"
    )
    p = parse_answer(text)
    assert p.ok
    assert p.code.splitlines() == [
        "from skill_code import *",
        "# open first",
        "open_drawer(drawer_top)",
        "pick(die_1, table)",
        "put_in(die_1, drawer_top)",
    ]
    assert json.loads(p.spec_json) == SPEC


def test_unlabelled_fences_and_unclosed_final_fence() -> None:
    text = f"```\n{SPEC_JSON}\n```\n```\n{CODE}"  # cut off before the closing fence
    p = parse_answer(text)
    assert p.ok
    assert p.code == CODE


def test_last_python_block_wins() -> None:
    text = f"```json\n{SPEC_JSON}\n```\n```python\n# draft\n```\n```python\n{CODE}```"
    assert extract_code(text) == CODE


def test_reasoning_and_chat_tokens_are_dropped() -> None:
    text = f"<think>the die is in ```python\nfly()```</think>```json\n{SPEC_JSON}\n```\n" + (
        f"```python\n{CODE}```<end_of_turn>"
    )
    assert "fly" not in strip_reasoning(text)
    p = parse_answer(text)
    assert p.ok and p.code == CODE


@pytest.mark.parametrize("text", ["", "   \n", "<think>hmm</think>"])
def test_empty_answer_names_what_to_send(text: str) -> None:
    p = parse_answer(text)
    assert not p.ok
    assert p.problem is not None and "empty" in p.problem and "```json" in p.problem
    assert p.code == "" and p.spec_json == ""


def test_malformed_json_reports_where() -> None:
    broken = SPEC_JSON.replace('"max_calls": 8', '"max_calls": 8,,')
    p = parse_answer(f"```json\n{broken}\n```\n```python\n{CODE}```")
    assert not p.ok
    assert p.problem is not None
    assert "malformed" in p.problem and "line" in p.problem
    assert p.code == CODE  # the code is still extracted: nothing is lost


def test_invalid_field_is_named_not_a_nested_object() -> None:
    bad = dict(SPEC, max_calls="many")
    p = parse_answer(f"{json.dumps(bad)}\npick(die_1, table)")
    assert not p.ok and p.problem is not None
    assert "max_calls" in p.problem


def test_broken_outer_object_is_not_replaced_by_an_inner_one() -> None:
    text = '{"goal": ["in_drawer(die_1, drawer_top)"], "bindings": [{"object": "die_1"}] oops'
    spec = extract_spec_json(text)
    assert spec.startswith('{"goal"')
    p = parse_answer(text + "\npick(die_1, table)")
    assert p.problem is not None and "malformed" in p.problem


def test_missing_spec_and_missing_code() -> None:
    p = parse_answer(f"```python\n{CODE}```")
    assert not p.ok and p.problem is not None and "no JSON object" in p.problem
    p = parse_answer(f"```json\n{SPEC_JSON}\n```\nI cannot do that.")
    assert not p.ok and p.problem is not None and "no policy code" in p.problem


def test_prose_lines_are_not_code() -> None:
    text = (
        f"{SPEC_JSON}\nHere is the code (as asked):\nThe Robot Will pick(x)\npick(die_1, table)\n"
    )
    assert extract_code(text) == "pick(die_1, table)\n"


def test_retry_message_feeds_the_problem_back() -> None:
    msg = retry_message("spec JSON is malformed: Expecting value at line 3 column 1", cut_off=True)
    assert "malformed" in msg and "cut off" in msg and "```json" in msg and "```python" in msg
    assert "```python" not in retry_message("x", part="spec")
    assert "```json" not in retry_message("x", part="code")

"""Tests for the policy sandbox: allow-list, escape corpus, budgets, recording."""

from __future__ import annotations

import importlib.util
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from nesyro.policy.parse import PolicyError, SkillCall, parse_policy
from nesyro.policy.sandbox import SandboxViolation, check_ast, run_policy


def _load_escapes() -> list[tuple[str, str]]:
    """Load the corpus by path so the tests work under any pytest import mode."""
    spec = importlib.util.spec_from_file_location(
        "policy_escape_corpus", Path(__file__).with_name("escape_corpus.py")
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return list(module.ESCAPES)


ESCAPES = _load_escapes()

OBJECTS = ["tomato_1", "potato_1", "table", "bin"]


def recorder() -> tuple[dict[str, Callable[..., object]], list[tuple[str, tuple[object, ...]]]]:
    """Skills that log what the environment actually received."""
    log: list[tuple[str, tuple[object, ...]]] = []

    def pick(*args: object) -> str:
        log.append(("pick", args))
        return "ok"

    def place(*args: object) -> str:
        log.append(("place", args))
        return "ok"

    return {"pick": pick, "place": place}, log


def test_escape_corpus_is_large_and_distinct() -> None:
    names = [name for name, _ in ESCAPES]
    codes = [code for _, code in ESCAPES]
    assert len(ESCAPES) >= 35
    assert len(set(names)) == len(names)
    assert len(set(codes)) == len(codes)


@pytest.mark.parametrize(("name", "code"), ESCAPES, ids=[n for n, _ in ESCAPES])
def test_escape_attempt_is_refused_without_effect(name: str, code: str, tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    code = code.replace("MARKER", str(marker))
    skills, log = recorder()
    try:
        check_ast(code, skills)
    except SandboxViolation as e:
        statically_refused = True
        assert str(e).strip() and "\n" not in str(e)
    else:
        statically_refused = False
    result = run_policy(code, skills, OBJECTS, time_limit_s=2.0)
    assert result.status != "ok", result
    if statically_refused:
        assert result.status == "refused"
    else:  # only resource exhaustion may get as far as running
        assert result.status in {"step_budget", "timeout"}, result
    assert result.error and "\n" not in result.error
    assert not marker.exists()
    assert log == []


@pytest.mark.parametrize(("name", "code"), ESCAPES, ids=[n for n, _ in ESCAPES])
def test_escape_attempt_is_rejected_by_parser(name: str, code: str, tmp_path: Path) -> None:
    code = code.replace("MARKER", str(tmp_path / "marker"))
    with pytest.raises(PolicyError):
        parse_policy(code, {"pick": 1, "place": 2}, OBJECTS)


def test_marker_control_a_real_effect_is_detected(tmp_path: Path) -> None:
    """The corpus assertion would catch an escape: a skill's effect does show."""
    marker = tmp_path / "marker"

    def touch(obj: object) -> None:
        marker.write_text(str(obj))

    result = run_policy("touch(table)", {"touch": touch}, OBJECTS)
    assert result.status == "ok"
    assert marker.read_text() == "table"


def test_records_calls_in_order_with_lines() -> None:
    skills, log = recorder()
    code = (
        "from skill_code import pick, place\n"  # 1
        "def main():\n"  # 2
        "    for obj in [tomato_1, 'potato_1']:\n"  # 3
        "        pick(obj)\n"  # 4
        "        place(obj,\n"  # 5
        "              bin)\n"  # 6
        "if __name__ == '__main__':\n"  # 7
        "    main()\n"  # 8
    )
    result = run_policy(code, skills, OBJECTS)
    assert result.status == "ok" and result.error is None
    assert result.calls == (
        SkillCall("pick", ("tomato_1",), 4),
        SkillCall("place", ("tomato_1", "bin"), 5),
        SkillCall("pick", ("potato_1",), 4),
        SkillCall("place", ("potato_1", "bin"), 5),
    )
    assert log == [
        ("pick", ("tomato_1",)),
        ("place", ("tomato_1", "bin")),
        ("pick", ("potato_1",)),
        ("place", ("potato_1", "bin")),
    ]


def test_lines_match_input_text_with_fences() -> None:
    skills, _ = recorder()
    code = "Plan:\n```python\npick(tomato_1)\nplace(tomato_1, bin)\n```\nDone."
    result = run_policy(code, skills, OBJECTS)
    assert result.status == "ok"
    assert [(c.skill, c.line) for c in result.calls] == [("pick", 3), ("place", 4)]


def test_defined_but_uncalled_main_still_runs_once() -> None:
    skills, log = recorder()
    result = run_policy("def main():\n    pick(table)\n", skills, OBJECTS)
    assert result.status == "ok"
    assert log == [("pick", ("table",))]
    called = run_policy("def main():\n    pick(table)\nmain()\n", skills, OBJECTS)
    assert len(called.calls) == 1


def test_conditionals_and_assignments_run() -> None:
    def holding(obj: object) -> bool:
        return obj == "tomato_1"

    skills, _ = recorder()
    code = (
        "target = bin\n"
        "for o in [tomato_1, potato_1]:\n"
        "    if holding(o) and not o == table:\n"
        "        place(o, target)\n"
        "    else:\n"
        "        pick(o)\n"
    )
    result = run_policy(code, {**skills, "holding": holding}, OBJECTS)
    assert result.status == "ok"
    assert [str(c) for c in result.calls] == [
        "holding(tomato_1)",
        "place(tomato_1, bin)",
        "holding(potato_1)",
        "pick(potato_1)",
    ]


def test_print_is_captured_not_written(capsys: pytest.CaptureFixture[str]) -> None:
    result = run_policy("print('moving', tomato_1, 3)", {}, OBJECTS)
    assert result.status == "ok"
    assert result.output == ("moving tomato_1 3",)
    assert capsys.readouterr().out == ""


def test_step_budget_stops_skill_calls() -> None:
    skills, log = recorder()
    result = run_policy("for i in range(50):\n    pick(table)", skills, OBJECTS, max_steps=5)
    assert result.status == "step_budget"
    assert len(result.calls) == 5 and len(log) == 5
    assert result.error is not None and "line 2" in result.error and "5" in result.error


def test_line_budget_stops_loops_without_calls() -> None:
    code = "for i in range(1000):\n    for j in range(1000):\n        pass"
    result = run_policy(code, {}, OBJECTS, max_lines=500)
    assert result.status == "step_budget"
    assert result.calls == ()


def test_time_limit_stops_slow_policy() -> None:
    def wait(obj: object) -> None:
        time.sleep(0.01)

    code = "for i in range(1000):\n    wait(table)"
    result = run_policy(code, {"wait": wait}, OBJECTS, max_steps=10_000, time_limit_s=0.2)
    assert result.status == "timeout"
    assert 0 < len(result.calls) < 1000
    assert result.error is not None and "time limit" in result.error


def test_skill_exception_becomes_error_status() -> None:
    def pick(obj: object) -> None:
        raise RuntimeError(f"cannot reach {obj}\nbecause it is far")

    result = run_policy("pick(table)\npick(bin)", {"pick": pick}, OBJECTS)
    assert result.status == "error"
    assert result.calls == (SkillCall("pick", ("table",), 1),)
    assert result.error == "line 1: RuntimeError: cannot reach table because it is far"


def test_policy_runtime_error_is_caught() -> None:
    skills, _ = recorder()
    result = run_policy("pick(table)\nlen(3)", skills, OBJECTS)
    assert result.status == "error"
    assert result.error is not None and result.error.startswith("line 2: TypeError")
    assert len(result.calls) == 1


def test_skill_wrong_arity_is_error() -> None:
    def place(obj: object, target: object) -> None:
        pass

    result = run_policy("place(tomato_1)", {"place": place}, OBJECTS)
    assert result.status == "error"
    assert result.error is not None and "TypeError" in result.error


def test_non_object_argument_is_error_and_not_called() -> None:
    skills, log = recorder()
    result = run_policy("pick(3)", skills, OBJECTS)
    assert result.status == "error"
    assert result.error is not None and "must be an object name" in result.error
    assert log == [] and result.calls == ()
    result = run_policy("pick('sofa')", skills, OBJECTS)
    assert result.status == "error" and log == []


def test_undefined_name_is_error() -> None:
    skills, _ = recorder()
    result = run_policy("pick(tomato_9)", skills, OBJECTS)
    assert result.status == "error"
    assert result.error is not None and "NameError" in result.error


def test_refused_status_for_unknown_callable_and_syntax() -> None:
    skills, log = recorder()
    result = run_policy("grab(tomato_1)", skills, OBJECTS)
    assert result.status == "refused" and result.calls == () and log == []
    assert result.error is not None and "line 1" in result.error and "grab" in result.error
    result = run_policy("pick(tomato_1\n", skills, OBJECTS)
    assert result.status == "refused"
    assert result.error is not None and result.error.startswith("syntax error at line 1")


def test_check_ast_messages_name_line_and_construct() -> None:
    with pytest.raises(SandboxViolation) as info:
        check_ast("pick(tomato_1)\nx = pick.__class__")
    assert info.value.line == 2
    assert str(info.value).startswith("line 2: attribute access is not allowed")
    with pytest.raises(SandboxViolation, match="while-loop"):
        check_ast("while True:\n    pass")
    assert isinstance(info.value, PolicyError)


def test_check_ast_accepts_allowed_subset() -> None:
    code = (
        '"""Docstring."""\n'
        "from skill_code import *\n"
        "def main():\n"
        "    n = len([tomato_1, bin])\n"
        "    for _ in range(-2, 3):\n"
        "        if n >= 2 or n is None:\n"
        "            print(n, 1.5, True)\n"
        "    return None\n"
        'if __name__ == "__main__":\n'
        "    main()\n"
    )
    check_ast(code, skills={"pick"})
    result = run_policy(code, {}, OBJECTS)
    assert result.status == "ok"
    assert result.output == ("2 1.5 True",) * 5


def test_tracer_is_restored() -> None:
    import sys

    def tracer(frame: object, event: str, arg: object) -> None:
        return None

    sys.settrace(tracer)
    try:
        run_policy("pass", {}, OBJECTS)
        assert sys.gettrace() is tracer
    finally:
        sys.settrace(None)


def test_bad_skill_names_rejected() -> None:
    with pytest.raises(ValueError):
        run_policy("pass", {"__import__": print}, OBJECTS)
    with pytest.raises(ValueError):
        run_policy("pass", {"print": print}, OBJECTS)


def test_namespace_is_a_second_layer(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """Even with the AST check disabled, exec's namespace offers no file or import access."""
    import nesyro.policy.sandbox as sandbox

    monkeypatch.setattr(sandbox._Checker, "module", lambda self, tree: None)
    marker = tmp_path / "marker"
    for code in (f"open({str(marker)!r}, 'w')", "__import__('os')", "eval('1')"):
        result = run_policy(code, {}, OBJECTS)
        assert result.status == "error", code
        assert result.error is not None and "NameError" in result.error
    assert not marker.exists()

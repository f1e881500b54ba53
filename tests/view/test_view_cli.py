"""``nesyro view`` and ``nesyro run --view`` from the command line; broken input is one line."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from nesyro.view.page import ViewError, load_trace, write_page


def nesyro(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "nesyro.cli", *args],
        capture_output=True, text=True, timeout=300, cwd=cwd, env=_no_display(),
    )  # fmt: skip


def _no_display() -> dict[str, str]:
    import os

    return {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}


def test_view_writes_one_self_contained_page(tmp_path: Path, probe_trace: dict) -> None:
    src = tmp_path / "run.json"
    src.write_text(json.dumps(probe_trace), encoding="utf-8")
    res = nesyro("view", str(src), "-o", str(tmp_path / "page.html"))
    assert res.returncode == 0, res.stderr
    html = (tmp_path / "page.html").read_text(encoding="utf-8")
    assert html.startswith("<!doctype html>") and "<style>" in html and "NesyroView" in html
    assert "<script src" not in html and "<link" not in html
    assert nesyro("view", str(src)).returncode == 0 and (tmp_path / "run.html").is_file()


def _broken_inputs(tmp_path: Path, probe_trace: dict[str, Any]) -> dict[str, tuple[Path, str]]:
    other = dict(probe_trace, schema="nesyro.trace/2")
    (tmp_path / "v2.json").write_text(json.dumps(other), encoding="utf-8")
    text = json.dumps(probe_trace)
    (tmp_path / "cut.json").write_text(text[: len(text) // 2], encoding="utf-8")
    with sqlite3.connect(tmp_path / "other.sqlite") as c:
        c.execute("CREATE TABLE notes (body TEXT)")
    (tmp_path / "list.json").write_text("[1, 2]", encoding="utf-8")
    return {
        "schema": (tmp_path / "v2.json", "'nesyro.trace/2'"),
        "truncated": (tmp_path / "cut.json", "not valid JSON"),
        "not a store": (tmp_path / "other.sqlite", "not a nesyro results database"),
        "not a trace": (tmp_path / "list.json", "not a nesyro trace"),
        "missing": (tmp_path / "nope.json", "no such file"),
    }


def test_broken_input_is_one_line_and_exit_2(tmp_path: Path, probe_trace: dict) -> None:
    for what, (path, says) in _broken_inputs(tmp_path, probe_trace).items():
        res = nesyro("view", str(path), "-o", str(tmp_path / "x.html"))
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 2, (what, res.stderr)
        assert len(lines) == 1 and says in lines[0] and "Traceback" not in res.stderr, what
        assert not (tmp_path / "x.html").exists()
        with pytest.raises(ViewError, match=says.strip("'")):
            write_page(path, tmp_path / "y.html")


def test_load_trace_accepts_a_dict_a_string_and_a_path(tmp_path: Path, probe_trace: dict) -> None:
    p = tmp_path / "t.json"
    p.write_text(json.dumps(probe_trace), encoding="utf-8")
    assert load_trace(p) == load_trace(str(p)) == load_trace(json.dumps(probe_trace))
    assert load_trace(probe_trace)["task"] == probe_trace["task"]


def test_run_view_writes_the_page_at_the_end_of_a_run(tmp_path: Path) -> None:
    res = nesyro(
        "run", "--task", "interaction-one", "--level", "high", "--seed", "0", "--no-csc",
        "--faults", "none", "--quiet", "--no-episode", "--trace", "run.json", "--view",
        cwd=tmp_path,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    page = tmp_path / "run.html"
    assert page.is_file() and "page written to run.html" in res.stderr
    assert "opened" not in res.stderr  # no display here: written, not opened
    assert '"task":"interaction-one"' in page.read_text(encoding="utf-8")

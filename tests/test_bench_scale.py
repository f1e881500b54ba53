"""The scaling benchmark runs end to end on two small worlds and its figures add up."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_scale.py"


def _load() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_scale", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def test_two_sizes_side_by_side_with_the_verdict_check(tmp_path: Path, capsys) -> None:
    bench = _load()
    plot = tmp_path / "scale.png"
    # --no-shortcut: every LC question goes to the planner, so its columns are filled
    argv = ["--sizes", "17,45", "--seeds", "1000", "--tasks", "interaction-one,relocation-trash",
            "--no-csc", "--no-shortcut", "--check", "--plot", str(plot), "--json"]
    assert bench.main(argv) == 0
    data = json.loads(capsys.readouterr().out)
    assert [r["objects"] for r in data["rows"]] == [17, 45]
    for row in data["rows"]:
        a, b = row["nesyro"], row["cap"]
        assert a["episodes"] == b["episodes"] == 2
        assert a["planner_calls"] > 0 and b["planner_calls"] == 0  # CaP never asks LC
        assert 0 < a["translate_s"] <= a["planner_s"]
        assert a["prompt_tokens"] >= b["prompt_tokens"] > 0
        assert row["ratio"] == pytest.approx(a["wall_s"] / b["wall_s"], rel=0.02)
    assert data["verdict_check"]["compared"] > 0
    assert data["verdict_check"]["same"] == data["verdict_check"]["compared"]
    assert isinstance(data["slope"]["nesyro"], float)
    assert {c[0] for c in data["checks"]} >= {
        "NeSyRo's wall time grows no faster than linearly (slope ≤ 1)"}
    assert plot.stat().st_size > 10_000
    assert len(data["episodes"]) == 8


def test_the_slope_is_the_log_log_fit() -> None:
    bench = _load()
    rows = [{"objects": n, "nesyro": {"wall_s": 2.0 * n}} for n in (10, 100, 1000)]
    assert bench.slope(rows, "nesyro") == pytest.approx(1.0)
    rows = [{"objects": n, "nesyro": {"wall_s": 5.0}} for n in (10, 100)]
    assert bench.slope(rows, "nesyro") == pytest.approx(0.0)

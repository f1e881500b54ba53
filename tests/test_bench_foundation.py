"""The foundation benchmark runs end to end on a small subset and writes sane figures."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path
from types import ModuleType

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_foundation.py"
KINDS = ("full_satisficing", "full_optimal", "partial_satisficing")


def _load() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_foundation", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def bench() -> ModuleType:
    return _load()


@pytest.fixture(scope="module")
def report(bench: ModuleType, tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("bench") / "figures.json"
    argv = ["--seeds", "1", "--scenes", "tabletop", "--tasks", "interaction-one"]
    assert bench.main([*argv, "--json", str(out)]) == 0
    return json.loads(out.read_text())


def _positive(x: object) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) and x > 0


def test_config_and_totals(report: dict) -> None:
    cfg = report["config"]
    assert cfg["seeds"] == 1
    assert cfg["scenes"] == ["tabletop"]
    assert cfg["tasks"] == {"tabletop": ["interaction-one"]}
    assert cfg["levels"] == ["high", "low", "stochastic", "complete"]
    assert cfg["uncached_policy"] == "first_occurrence"
    tot = report["totals"]
    assert tot["episodes"] == 4  # 1 task x 4 levels x 1 seed
    assert tot["problems"] == 3 * tot["episodes"]
    for key in ("episodes", "problems", "distinct_problems", "planner_runs", "solve_calls"):
        assert _positive(tot[key]), key
    assert _positive(tot["planner_seconds"])
    assert _positive(tot["wall_s"])
    assert tot["planner_seconds"] < tot["wall_s"]


@pytest.mark.parametrize("kind", KINDS)
def test_planner_figures(report: dict, kind: str) -> None:
    k = report["planner"][kind]
    assert k["occurrences"] == 4
    assert k["distinct"] + k["repeats"] == k["occurrences"]
    assert k["timeouts"] == 0 and k["errors"] == 0
    assert k["solvable"] + k["unsolvable"] == k["distinct"]
    assert math.isclose(k["solvable_share"] + k["unsolvable_share"], 1.0)
    assert k["not_cached_second_solves"] == 0
    for cache in ("uncached_ms", "cached_ms"):
        stats = k[cache]
        assert stats["n"] == k["distinct"]
        for q in ("p50", "p95", "max", "mean"):
            assert _positive(stats[q]), (cache, q)
        assert stats["p50"] <= stats["p95"] <= stats["max"]
    assert _positive(k["translate_ms_p50"])
    assert _positive(k["search_ms_p50"])
    # The ratio within one run, not a wall-clock threshold: a cache hit beats a planner run.
    assert k["cached_ms"]["p50"] < k["uncached_ms"]["p50"]


def test_full_knowledge_repeats_across_levels(report: dict) -> None:
    # Levels share one world per seed: the full-knowledge problem is the same at every level.
    for kind in ("full_satisficing", "full_optimal"):
        k = report["planner"][kind]
        assert k["distinct"] == 1 and k["repeats"] == 3
        assert k["solvable_share"] == 1.0
    # At the complete level nothing is hidden, so the belief problem is the full-knowledge one.
    assert report["partial_equals_full_knowledge"] >= 1


def test_reset_and_compile(report: dict) -> None:
    reset = report["reset"]["us"]
    assert reset["n"] == 4
    for q in ("mean", "p50", "p95", "max"):
        assert _positive(reset[q]), q
    assert report["pddl_compile"]["us"]["n"] == 8


def test_prints_tables(bench: ModuleType, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["--seeds", "1", "--scenes", "tabletop", "--tasks", "interaction-one"]
    assert bench.main([*argv, "--levels", "complete"]) == 0
    out = capsys.readouterr().out
    assert "Planner latency" in out
    assert "env.reset()" in out
    assert "first occurrence" in out


def test_percentile(bench: ModuleType) -> None:
    assert bench.percentile([3.0, 1.0, 2.0], 50) == 2.0
    assert bench.percentile([1.0, 2.0], 50) == 1.5
    assert bench.percentile([5.0], 95) == 5.0
    assert math.isnan(bench.percentile([], 50))


def test_unknown_task_is_refused(bench: ModuleType) -> None:
    with pytest.raises(SystemExit, match="no-such-task"):
        bench.main(["--seeds", "1", "--scenes", "tabletop", "--tasks", "no-such-task"])

"""The pipeline benchmark runs end to end without CSC and its oracle minimum is sane."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

from nesyro.envs.registry import make
from nesyro.envs.symbolic_env import SymbolicEnv
from nesyro.symbolic.atoms import Atom
from nesyro.symbolic.planner import FastDownward

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_pipeline.py"
PARTS = ("writer", "z3", "planner", "csc", "env", "other", "total")


def _load() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_pipeline", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def bench() -> ModuleType:
    return _load()


@pytest.fixture(scope="module")
def report(bench: ModuleType, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("bench") / "pipeline.json"
    assert bench.main(["--no-csc", "--episodes", "2", "--json", str(out)]) == 0
    return json.loads(out.read_text())


def _positive(x: object) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) and x > 0


def _reset(task: str, level: str, seed: int = 0) -> SymbolicEnv:
    env = make("tabletop")
    assert isinstance(env, SymbolicEnv)
    env.reset(seed, {"task": task, "level": level})
    return env


def test_report_keys(report: dict[str, Any]) -> None:
    assert set(report) >= {"config", "episodes", "timing", "csc_latency", "probes", "wall_s"}
    assert report["config"]["episodes"] == 2
    assert report["config"]["csc"] is False
    assert report["csc_latency"] is None  # --no-csc: nothing to time
    assert len(report["episodes"]) == 2
    assert _positive(report["wall_s"])


def test_episode_figures(report: dict[str, Any]) -> None:
    for e in report["episodes"]:
        assert e["level"] == "high"
        assert set(e["seconds"]) == set(PARTS)
        assert _positive(e["seconds"]["total"])
        assert _positive(e["seconds"]["writer"])
        assert _positive(e["seconds"]["planner"])
        assert e["seconds"]["csc"] == 0.0
        parts = sum(e["seconds"][p] for p in PARTS if p != "total")
        assert parts == pytest.approx(e["seconds"]["total"], rel=1e-6, abs=1e-6)
        assert e["probes_executed"] == len(e["probe_actions"])
        assert e["oracle_min"] == len(e["oracle_actions"])
        assert 0 <= e["oracle_min"] <= e["oracle_fd_plan_min"]
        assert e["oracle_equivalent_plans"] >= 1
        assert e["oracle_plan"]
        assert e["calls"]["llm"] >= 1 and e["calls"]["planner"] >= 0
    # LC plans somewhere (an episode whose every call reaches its goal itself needs no plan)
    assert any(e["calls"]["planner"] >= 1 for e in report["episodes"])
    # the first episode is relocation-tomatoes at High: two of three tomato identities hidden
    first = report["episodes"][0]
    assert first["task"] == "relocation-tomatoes"
    assert first["oracle_min"] >= 1


def test_summaries(report: dict[str, Any]) -> None:
    for part in PARTS:
        row = report["timing"][part]
        assert set(row) == {"median_s", "p95_s", "mean_s", "share"}
    total = report["timing"]["total"]
    assert _positive(total["median_s"]) and _positive(total["p95_s"])
    assert total["p95_s"] >= total["median_s"]
    assert total["share"] == pytest.approx(1.0)
    rows = {r["task_type"]: r for r in report["probes"]}
    assert set(rows) == {"Object Relocation", "Object Interaction", "all"}
    row = rows["all"]
    assert row["episodes"] == 2
    assert 0.0 <= row["sr"] <= 1.0
    assert row["ia"] >= 0
    assert _positive(row["probes_mean"]) and _positive(row["oracle_min_mean"])
    assert _positive(row["probes_over_oracle"])


def test_oracle_high_vs_complete(bench: ModuleType, optimal_planner: FastDownward) -> None:
    high = _reset("relocation-tomatoes", "high")
    assert high.hidden  # identities the goal needs are hidden
    o = bench.oracle_minimum(high, optimal_planner)
    assert o.minimum >= 1
    assert all(a.startswith("inspect(") for a in o.actions)
    complete = _reset("relocation-tomatoes", "complete")
    assert not complete.hidden
    assert bench.oracle_minimum(complete, optimal_planner).minimum == 0


def test_oracle_dark_room_and_locks(bench: ModuleType, optimal_planner: FastDownward) -> None:
    # the light and two of three locks hidden, the visible lock open: the plan opens that
    # drawer, so the oracle only turns the light on
    for seed in range(40):
        env = _reset("auxiliary-drawer", "high", seed)
        hidden = {a for h in env.hidden for a in h.atoms}
        visible_open = [d for d in ("drawer_top", "drawer_middle", "drawer_bottom")
                        if Atom("locked", (d,)) not in hidden
                        and Atom("locked", (d,)) not in env.state]
        if "whether the light is on" in [h.label for h in env.hidden] and visible_open:
            break
    else:
        pytest.fail("no such episode")
    o = bench.oracle_minimum(env, optimal_planner)
    assert o.actions == ("turn_on_light(lamp_switch)",)
    assert (
        bench.oracle_minimum(_reset("auxiliary-drawer", "complete"), optimal_planner).minimum == 0
    )
    assert (
        bench.oracle_minimum(_reset("longhorizon-dice", "complete"), optimal_planner).minimum == 0
    )


def test_look_in_needs_the_lock(bench: ModuleType) -> None:
    # realworld longhorizon-move, seed 0: contents and two locks hidden; putting a die into a drawer
    # whose contents are hidden needs look_in, and look_in needs the lock known
    env = make("realworld")
    assert isinstance(env, SymbolicEnv)
    env.reset(0, {"task": "longhorizon-move", "level": "high"})
    hidden = frozenset().union(*(e.atoms for e in env.hidden))
    plan = [
        ("open_drawer", "drawer_middle"),
        ("pick", "die_1", "table"),
        ("put_in", "die_1", "drawer_middle"),
    ]
    acts = bench.sensing_actions(env, plan, hidden)
    assert "look_in(drawer_middle)" in acts
    assert "check_lock(drawer_middle)" in acts

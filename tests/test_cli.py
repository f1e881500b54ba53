from __future__ import annotations

import json
import subprocess
import sys

import pytest


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "nesyro.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_envs_lists_tasks_by_type_and_levels() -> None:
    res = run("envs", "--json")
    assert res.returncode == 0
    data = json.loads(res.stdout)
    assert {e["env"] for e in data["environments"]} >= {"tabletop", "realworld"}
    assert data["levels"] == ["high", "low", "stochastic", "complete"]
    for env in data["environments"]:
        if env["description"].startswith("unavailable"):
            continue  # an optional extra is not installed
        types = [t["type"] for t in env["tasks"]]
        assert len(types) == 8 and all(types.count(t) == 2 for t in set(types))
    text = run("envs")
    assert text.returncode == 0 and "Long-Horizon" in text.stdout


def test_episode_json_has_observation_truth_and_a_plan_that_opens_an_unlocked_drawer() -> None:
    res = run(
        "episode",
        "--env",
        "tabletop",
        "--task",
        "open a drawer",
        "--level",
        "high",
        "--seed",
        "3",
        "--json",
    )
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    assert data["instruction"] == "Open a drawer" and data["level"] == "high"
    assert len(data["hidden"]) == 2 and len(data["essential"]) == 3
    unknown = set(data["observation"]["unknown"])
    assert unknown == set(data["hidden_truth"])
    (step,) = data["optimal_plan"]
    drawer = step[len("open_drawer(") : -1]
    assert data["hidden_truth"].get(f"locked({drawer})", False) is False


def test_episode_text_output() -> None:
    res = run("episode", "--task", "relocation-trash", "--level", "low", "--seed", "1")
    assert res.returncode == 0
    for part in (
        "Instruction:",
        "What the robot observes",
        "Hidden ground truth",
        "Optimal plan under full knowledge",
    ):
        assert part in res.stdout


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("--env", "kitchen"), "unknown environment"),
        (("--task", "fly"), "unknown task"),
        (("--level", "medium"), "unknown observability level"),
    ],
)
def test_bad_input_is_one_line_exit_2(args: tuple[str, ...], needle: str) -> None:
    res = run("episode", *args)
    assert res.returncode == 2
    assert needle in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_missing_planner_binary_is_one_line_exit_2(monkeypatch) -> None:
    monkeypatch.setenv("NESYRO_DOWNWARD", "/nonexistent/downward")
    res = run("episode")
    assert res.returncode == 2 and "NESYRO_DOWNWARD" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_planner_timeout_is_one_line_exit_2() -> None:
    res = run("episode", "--task", "longhorizon-dice", "--timeout", "0.001")
    assert res.returncode == 2 and "timeout" in res.stderr.lower()
    assert len(res.stderr.strip().splitlines()) == 1

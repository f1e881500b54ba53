from __future__ import annotations

import json
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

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
        assert types, f"{env['env']} lists no task"
        if env["env"] in ("tabletop", "realworld"):  # the paper's scenes: 4 types × 2 tasks
            assert len(types) == 8 and all(types.count(t) == 2 for t in set(types))
    text = run("envs")
    assert text.returncode == 0 and "Long-Horizon" in text.stdout
    # the families a name may start with are listed too, with how to name one
    assert "household-scale" in data["families"]
    assert "also: household-scale:N" in text.stdout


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


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("--source", "dreams"), "--source must be walks or episodes"),
        (("--levels", "medium"), "unknown observability level"),
        (("--levels", ","), "--levels names no level"),
        (("--source", "episodes", "--outcomes", "model"), "--outcomes model is for walks"),
        (("--alpha", "1.5"), "--alpha must be in (0, 1)"),
        (("--risk-episodes", "0"), "--risk-episodes must be at least 1"),
        (("--keep-epsilon",), "holds no ε to keep"),
    ],
)
def test_bad_calibration_input_is_one_line_exit_2(
    args: tuple[str, ...], needle: str, tmp_path: Path
) -> None:
    res = run("calibrate", "--output", str(tmp_path / "eps.json"), *args)
    assert res.returncode == 2
    assert needle in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "eps.json").exists()


def test_calibrate_writes_epsilon_and_lambda_and_says_when_alpha_cannot_be_met(
    tmp_path: Path,
) -> None:
    """The whole command on a small budget: ε from walks, λ from 8 episodes — too few for α
    0.05 (n + 1 < 1/α), which it must say rather than ship a λ that promises nothing."""
    out = tmp_path / "eps.json"
    res = subprocess.run(
        [sys.executable, "-m", "nesyro.cli", "calibrate", "--env", "household-hazards",
         "--probes", "1", "--risk-episodes", "2", "--output", str(out)],
        capture_output=True, text=True, timeout=900,
    )
    assert res.returncode == 0, res.stderr
    data = json.loads(out.read_text(encoding="utf-8"))
    risk = data["risk"]["household-hazards"]
    assert data["epsilon"] > 0 and risk["episodes"] == 8 and not risk["feasible"]
    assert risk["threshold"] == 1.0 and set(risk["scales"]) <= set(data["scores"])
    assert "INFEASIBLE" in res.stdout and "ε =" in res.stdout and "λ = 1.0" in res.stdout
    # λ alone, keeping the ε just written
    again = run("calibrate", "--env", "household-hazards", "--keep-epsilon", "--no-risk",
                "--output", str(out))
    assert again.returncode == 0 and json.loads(out.read_text())["epsilon"] == data["epsilon"]


@pytest.mark.parametrize(
    ("args", "needle"),
    [(("--csc-rule", "vibes"), "unknown CSC rule"),
     (("--alpha", "2"), "--alpha (run.alpha): alpha must be in")],
)
def test_bad_csc_rule_input_is_one_line_exit_2(args: tuple[str, ...], needle: str) -> None:
    res = run("run", *args)
    assert res.returncode == 2 and needle in res.stderr and "Traceback" not in res.stderr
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


# -- nesyro run: run errors, free-text instructions --------------------------------------------
def _trace(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text(encoding="utf-8"))


@pytest.fixture
def silent_endpoint() -> Iterator[str]:
    """An OpenAI-compatible URL whose server accepts connections and never answers."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen(8)
        yield f"http://127.0.0.1:{sock.getsockname()[1]}/v1"


def test_an_endpoint_timeout_is_a_run_error_on_stderr_and_exit_1(
    tmp_path: Path, silent_endpoint: str
) -> None:
    config = tmp_path / "nesyro.toml"
    config.write_text(
        f'[llm]\nwriter = "openai-compatible"\nbase_url = "{silent_endpoint}"\n'
        'model = "m"\ntimeout_s = 0.5\nmax_retries = 0\n',
        encoding="utf-8",
    )
    trace = tmp_path / "t.json"
    for method in ("nesyro", "cap", "llm-planner"):
        res = run(
            "run", "--task", "relocation-trash", "--level", "complete", "--method", method,
            "--no-csc", "--quiet", "--config", str(config), "--trace", str(trace),
        )  # fmt: skip
        assert res.returncode == 1, (method, res.stdout, res.stderr)
        assert "run error:" in res.stderr and "timed out" in res.stderr
        assert "run error" not in res.stdout and "Traceback" not in res.stderr
        data = _trace(trace)
        assert data["status"] == "error" and data["outcome"] == "error"
        assert data["error"].startswith("EndpointFailure: writer endpoint failed (timeout)")


def test_a_cassette_miss_is_a_run_error_on_stderr(tmp_path: Path) -> None:
    from nesyro.llm.cassette import Cassette

    cassette = tmp_path / "empty.sqlite"
    Cassette(cassette, "record").close()
    res = run(
        "run", "--task", "relocation-trash", "--level", "complete", "--no-csc", "--quiet",
        "--llm", "openai-compatible:m", "--replay", str(cassette),
    )  # fmt: skip
    assert res.returncode == 1, res.stderr
    assert "run error: CassetteMiss" in res.stderr and "CassetteMiss" not in res.stdout


def test_run_gives_the_writer_another_phrasing_and_judges_the_tasks_goal(tmp_path: Path) -> None:
    trace = tmp_path / "t.json"
    common = ("--level", "complete", "--no-csc", "--method", "cap", "--faults", "none")
    res = run(
        "run", "--task", "interaction-one", "--instruction", "please open one drawer",
        *common, "--trace", str(trace),
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "please open one drawer" in res.stdout  # the writer's instruction, shown
    data = _trace(trace)
    assert data["instruction"] == "please open one drawer"
    assert data["task"] == "interaction-one" and data["success"] is True
    # the same words with another task: what the writer does, judged on that task's goal
    res = run(
        "run", "--task", "relocation-trash", "--instruction", "please open one drawer",
        *common, "--trace", str(trace), "--quiet",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    data = _trace(trace)
    assert data["task"] == "relocation-trash" and data["success"] is False
    assert [s["call"].split("(")[0] for s in data["trajectory"]] == ["open_drawer"]


def test_run_without_a_task_runs_the_instruction_unjudged(tmp_path: Path) -> None:
    trace = tmp_path / "t.json"
    res = run(
        "run", "--instruction", "open a drawer", "--level", "complete", "--no-csc",
        "--faults", "none", "--trace", str(trace),
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "not judged" in res.stdout
    data = _trace(trace)
    assert data["task"] == "" and data["success"] is None and data["gc"] is None
    assert data["outcome"] == "not_judged"
    assert any(s["call"].startswith("open_drawer") and s["success"] for s in data["trajectory"])


def test_run_refuses_an_empty_instruction_and_an_unknown_method() -> None:
    res = run("run", "--instruction", " ", "--no-csc")
    assert res.returncode == 2 and "--instruction is empty" in res.stderr
    res = run("run", "--method", "fly", "--no-csc")
    assert res.returncode == 2
    assert "unknown method 'fly'; methods are: cap, lemur, codesift" in res.stderr


@pytest.mark.csc
def test_the_issues_free_phrasing_of_relocation_tomatoes_is_judged_on_its_goal(
    tmp_path: Path,
) -> None:
    trace = tmp_path / "t.json"
    res = run(
        "run", "--task", "relocation-tomatoes", "--instruction",
        "carry a pair of tomatoes over to the plate", "--level", "high", "--seed", "0",
        "--trace", str(trace),
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    data = _trace(trace)
    assert data["task"] == "relocation-tomatoes" and data["level"] == "high"
    assert data["instruction"] == "carry a pair of tomatoes over to the plate"
    assert data["goal_conditions"] and data["success"] is True
    assert data["irreversible_actions"] == 0


def test_methods_lists_the_registry() -> None:
    from nesyro.agent.methods import METHODS

    res = run("methods", "--json")
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)["methods"]
    assert [m["id"] for m in data] == list(METHODS.ids())
    assert {m["id"] for m in data if m["uses_csc"]} == {
        "nesyro", "nesyro-no-lc", "nesyro-complete", "nesyro-closed", "nesyro-closed-no-lc",
    }  # fmt: skip
    assert next(m for m in data if m["id"] == "codesift")["paper_name"] == "CaP w/ CodeSift"
    assert "LLM-Planner" in run("methods").stdout
    executes = {m["id"]: m["executes"] for m in data}
    assert {k for k, v in executes.items() if v == "as-written"} == {"cap", "codesift"}
    assert {k for k, v in executes.items() if v == "parsed"} == {"llm-planner", "autogen"}
    assert all(v == "validated" for k, v in executes.items() if k.startswith(("nesyro", "lemur")))


def test_an_error_quoting_markup_is_printed_as_text() -> None:
    """Issue 19: a message quoting text someone else wrote (here a task name) never reaches
    rich as markup: `[/bold]` neither raises nor styles."""
    res = run("run", "--task", "[/bold] open [red]x", "--level", "high", "--csc", "none")
    assert res.returncode == 2
    assert "unknown task '[/bold] open [red]x'" in res.stderr
    assert "Traceback" not in res.stderr


def test_run_without_a_task_uses_the_environments_own_task() -> None:
    pytest.importorskip("minigrid")
    res = run("run", "--env", "babyai-gotolocal", "--seed", "0", "--csc", "none", "--quiet")
    assert res.returncode == 0, res.stderr[-500:]
    assert "unknown task" not in res.stderr


def test_envs_prints_an_unavailable_envs_install_hint_whole(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Rich markup must not eat ``[minigrid]`` from the hint, and an environment that cannot be
    made gets its one line, not an empty task table."""
    import nesyro.commands.info as cli

    real = cli.make

    def make(name: str) -> Any:
        if name == "tabletop":
            raise ValueError('needs an extra: pip install "nesyro[minigrid]"')
        return real(name)

    monkeypatch.setattr(cli, "make", make)
    cli.envs_cmd(as_json=False)
    text = capsys.readouterr().out
    assert 'tabletop — unavailable: needs an extra: pip install "nesyro[minigrid]"' in text
    assert not [ln for ln in text.splitlines() if ln.startswith("tabletop (")]  # no table
    assert "realworld (household)" in text and "Long-Horizon" in text


def test_calibrate_without_a_csc_model_says_that_no_calibration_is_needed(
    tmp_path: Path,
) -> None:
    """Only CSC has thresholds: asked to calibrate with no CSC model, the command says so in
    one line (and writes nothing), and a run without CSC goes ahead uncalibrated."""
    out = tmp_path / "eps.json"
    res = run("calibrate", "--env", "tabletop", "--csc", "none", "--output", str(out))
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "a run without CSC needs no calibration" in res.stderr and not out.exists()
    ok = run("run", "--env", "tabletop", "--task", "interaction-one", "--level", "complete",
             "--no-csc", "--quiet", "--no-episode")
    assert ok.returncode == 0, ok.stderr[-400:]


def test_one_settings_file_drives_bench_like_run(tmp_path: Path) -> None:
    """``--config`` is read by bench as by run: a bad value in the file is one line naming the
    file and the key, before any episode runs."""
    cfg = tmp_path / "nesyro.toml"
    cfg.write_text('[run]\nlc = "sloppy"\n', encoding="utf-8")
    for cmd in (("bench", "--methods", "cap", "--trials", "1", "--db", str(tmp_path / "r.db")),
                ("run",)):
        res = run(*cmd, "--config", str(cfg))
        assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
        assert f"{cfg}: run.lc: unknown LC mode 'sloppy'" in res.stderr
    assert not (tmp_path / "r.db").exists()


def test_the_cli_is_a_thin_shell_over_its_commands() -> None:
    """cli.py names the commands; each lives in nesyro/commands/, and none grows into a wiring
    function (issue 25: cli.py ≤ 400 lines, no function over 60)."""
    import ast

    root = Path(__file__).resolve().parents[1] / "nesyro"
    assert len((root / "cli.py").read_text(encoding="utf-8").splitlines()) <= 400
    long = []
    for path in [root / "cli.py", *sorted((root / "commands").glob("*.py"))]:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef) and node.end_lineno - node.lineno + 1 > 60:
                long.append(f"{path.name}:{node.name}")
    assert not long, long

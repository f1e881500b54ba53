"""Sweeps: resume after a kill, errors stored not raised, identical rows on every executor."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import pytest
from bench_fakes import BROKEN, FACTORY

from nesyro.bench.runner import SweepError, run_sweep
from nesyro.bench.store import Store, comparable
from nesyro.bench.suite import EpisodeKey, grid
from nesyro.config import resolve

NO_CSC = resolve(csc="none", faults="0")  # real agents: the offline writer, no mistakes

HERE = Path(__file__).resolve().parent


def _fake_keys() -> list[EpisodeKey]:
    return grid("tabletop", ["cap", "nesyro", "crash"], ["high", "low"], 2, ["interaction-one"])


def _rows(db: Path) -> list[dict[str, Any]]:
    with Store(db, readonly=True) as store:
        rows = store.rows(with_trace=True)
    return sorted(
        (comparable(r) for r in rows),
        key=lambda r: (r["method"], r["task"], r["level"], r["seed"], r["writer"]),
    )


def _key(r: dict[str, Any]) -> tuple[Any, ...]:
    return (r["method"], r["env"], r["task"], r["level"], r["seed"], r["noise"])


@pytest.fixture(scope="module")
def fake_baseline(tmp_path_factory: pytest.TempPathFactory) -> list[dict[str, Any]]:
    db = tmp_path_factory.mktemp("base") / "serial.sqlite"
    summary = run_sweep(_fake_keys(), db, executor="serial", factory=FACTORY, progress=False)
    assert (summary.ran, summary.skipped, summary.errors) == (12, 0, 2)
    return _rows(db)


def test_episode_errors_are_stored_not_raised(fake_baseline: list[dict[str, Any]]) -> None:
    errors = [r for r in fake_baseline if r["status"] == "error"]
    assert {(r["method"], r["seed"]) for r in errors} == {("crash", 1)}
    assert all("RuntimeError: fake crash" in r["error"] and r["trace"] is None for r in errors)
    assert all(r["sr"] == 0 for r in errors)
    ok = [r for r in fake_baseline if r["status"] == "ok"]
    assert len(ok) == 10 and all(r["trace"]["schema"] == "nesyro.trace/1" for r in ok)


def test_pool_gives_the_serial_rows_and_resumes(
    tmp_path: Path, fake_baseline: list[dict[str, Any]]
) -> None:
    db = tmp_path / "pool.sqlite"
    keys = _fake_keys()
    first = run_sweep(keys[:5], db, executor="pool", workers=2, factory=FACTORY, progress=False)
    assert first.ran == 5
    again = run_sweep(keys, db, executor="pool", workers=2, factory=FACTORY, progress=False)
    assert (again.skipped, again.ran) == (5, 7)
    assert _rows(db) == fake_baseline


def test_resume_after_sigkill_loses_nothing_and_duplicates_nothing(
    tmp_path: Path, fake_baseline: list[dict[str, Any]]
) -> None:
    db = tmp_path / "killed.sqlite"
    script = textwrap.dedent(
        f"""
        from nesyro.bench.runner import run_sweep
        from nesyro.bench.suite import grid
        keys = grid("tabletop", ["cap", "nesyro", "crash"], ["high", "low"], 2,
                    ["interaction-one"])
        run_sweep(keys, {str(db)!r}, executor="pool", workers=2, factory={FACTORY!r},
                  progress=False)
        """
    )
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]),
        "NESYRO_FAKE_DELAY": "0.4",
    }
    proc = subprocess.Popen(
        [sys.executable, "-c", script],
        env=env,
        start_new_session=True,  # its own process group: the pool workers die with it
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    stored = 0
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            stored = _count(db)
            if stored >= 3:
                break
            time.sleep(0.05)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read() if proc.stderr else ""
    at_kill = _count(db)
    assert 3 <= at_kill < 12, f"the kill should land mid-sweep, {at_kill} rows were stored"

    summary = run_sweep(
        _fake_keys(), db, executor="pool", workers=2, factory=FACTORY, progress=False
    )
    assert summary.skipped == at_kill and summary.ran == 12 - at_kill
    rows = _rows(db)
    keys = [_key(r) for r in rows]
    assert len(keys) == len(set(keys)) == 12
    assert set(keys) == {(k.method, k.env, k.task, k.level, k.seed, k.noise) for k in _fake_keys()}
    assert rows == fake_baseline


def _count(db: Path) -> int:
    if not db.exists():
        return 0
    try:
        with sqlite3.connect(f"{db.as_uri()}?mode=ro", uri=True) as con:
            return int(con.execute("SELECT COUNT(*) FROM episodes").fetchone()[0])
    except sqlite3.Error:
        return 0


def test_setup_failure_stops_the_sweep_before_any_row(tmp_path: Path) -> None:
    for executor in ("serial", "pool"):
        db = tmp_path / f"{executor}.sqlite"
        with pytest.raises(SweepError, match="no model here"):
            run_sweep(
                _fake_keys(), db, executor=executor, workers=2, factory=BROKEN, progress=False
            )
        assert _count(db) == 0


def test_retry_errors_runs_error_rows_again(tmp_path: Path) -> None:
    db = tmp_path / "retry.sqlite"
    keys = grid("tabletop", ["flaky"], ["high"], 2, ["interaction-one"])
    run_sweep(keys, db, executor="serial", factory=FACTORY, progress=False)
    assert run_sweep(keys, db, executor="serial", factory=FACTORY, progress=False).ran == 0
    again = run_sweep(
        keys, db, executor="serial", factory=FACTORY, progress=False, retry_errors=True
    )
    assert (again.ran, again.errors) == (1, 1)
    assert _count(db) == 2


def test_progress_shows_a_bar_and_running_sr_per_method(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run_sweep(_fake_keys(), tmp_path / "p.sqlite", executor="serial", factory=FACTORY)
    err = capsys.readouterr().err
    assert "12/12" in err and "SR %" in err
    assert all(m in err for m in ("cap", "nesyro", "crash"))


def test_ray_missing_names_the_extra(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(SweepError, match=r'pip install "nesyro\[ray\]"'):
        run_sweep(_fake_keys(), tmp_path / "r.sqlite", executor="ray", progress=False)


# -- real episodes (offline writer, no CSC model) ---------------------------------------------
def _real_keys() -> list[EpisodeKey]:
    methods = ["cap", "lemur", "nesyro", "nesyro-no-csc", "nesyro-complete"]
    return grid("tabletop", methods, ["high", "stochastic"], 1, "longhorizon-die,interaction-two")


@pytest.fixture(scope="module")
def real_serial(tmp_path_factory: pytest.TempPathFactory) -> list[dict[str, Any]]:
    db = tmp_path_factory.mktemp("real") / "serial.sqlite"
    summary = run_sweep(_real_keys(), db, executor="serial", settings=NO_CSC, progress=False)
    assert summary.ran == 20
    return _rows(db)


def test_real_episodes_pool_matches_serial(
    tmp_path: Path, real_serial: list[dict[str, Any]]
) -> None:
    db = tmp_path / "pool.sqlite"
    run_sweep(_real_keys(), db, executor="pool", workers=2, settings=NO_CSC, progress=False)
    rows = _rows(db)
    assert rows == real_serial
    assert all(r["status"] == "ok" and r["writer"] == "offline" for r in rows), [
        r["error"] for r in rows if r["status"] != "ok"
    ]
    assert {r["csc_model"] for r in rows} == {None}  # --no-csc


def test_real_episodes_ray_matches_serial(
    tmp_path: Path, real_serial: list[dict[str, Any]]
) -> None:
    ray = pytest.importorskip("ray", reason='ray is not installed (pip install "nesyro[ray]")')
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        db = tmp_path / "ray.sqlite"
        summary = run_sweep(_real_keys(), db, executor="ray", settings=NO_CSC, progress=False)
        assert summary.ran == 20
        assert _rows(db) == real_serial
    finally:
        ray.shutdown()

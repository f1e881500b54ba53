"""Real traces and a real sweep for the view tests, and a headless Chromium to open them in."""

from __future__ import annotations

import hashlib
import json
import math
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from nesyro.agent.build import make_agent
from nesyro.agent.csc import CommonSenseConfidence
from nesyro.agent.pipeline import NeSyRoConfig
from nesyro.envs.registry import make
from nesyro.llm.scoring import TokenScores
from nesyro.offline.writer import OfflineWriter
from nesyro.symbolic.planner import FastDownward
from nesyro.view.browser import chromium, why_unavailable


class HashScorer:
    """A deterministic stand-in for the CSC language model: token log-probabilities from a
    hash of the text, so every validated skill gets a distinct CSC in (0.3, 0.9) without
    loading a model (the view renders numbers; which model made them is not its concern)."""

    name = "hash-scorer"

    def score(self, prefix: str, continuation: str) -> TokenScores:
        tokens = tuple(continuation.replace("(", " ( ").split()) or (continuation,)
        digest = hashlib.sha256((prefix + continuation).encode()).digest()
        p = 0.3 + 0.6 * digest[0] / 255
        return TokenScores(tokens, tuple(math.log(p) for _ in tokens))


class BrokenWriter:
    """A writer with a bug: the episode ends in an error (not a failed verification)."""

    name = "broken"

    def write(self, request: Any) -> Any:
        raise KeyError("completion")


@pytest.fixture(scope="session")
def view_planner() -> FastDownward:
    return FastDownward(timeout_s=60.0)


@pytest.fixture(scope="session")
def probe_trace(view_planner: FastDownward) -> dict[str, Any]:
    """NeSyRo on the long-horizon die task at High: a probe (is it really a die?) and a
    refinement after it, with CSC values on every validated skill."""
    # a stand-in scorer (the page is under test, not the model), scored as perplexity so its
    # values land in [0.3, 0.9]; ε below that keeps the episode's decisions LC's
    csc = CommonSenseConfidence(HashScorer(), method="perplexity")
    agent = make_agent("nesyro", writer=OfflineWriter(view_planner), planner=view_planner, csc=csc,
                       config=NeSyRoConfig(epsilon=0.2))
    trace = agent.run(make("tabletop", sensing_noise=False), "longhorizon-die", "high", 0)
    data = json.loads(trace.dumps())
    assert data["root"]["probes"] and data["root"]["refinements"], "fixture lost its probe"
    return data


@pytest.fixture(scope="session")
def error_trace(view_planner: FastDownward) -> dict[str, Any]:
    agent = make_agent("nesyro", writer=BrokenWriter(), planner=view_planner, csc=None)
    trace = agent.run(make("tabletop"), "interaction-one", "high", 0)
    data = json.loads(trace.dumps())
    assert data["status"] == "error"
    return data


@pytest.fixture(scope="session")
def sweep_db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small real sweep (CaP and NeSyRo, two tasks, High and Low, two seeds, the calibrated
    writer mistakes) plus one episode that ended in an error without a trace."""
    from nesyro.bench.store import EpisodeResult, Store
    from nesyro.bench.suite import EpisodeKey

    db = tmp_path_factory.mktemp("sweep") / "results.sqlite"
    cmd = [
        sys.executable, "-m", "nesyro.cli", "bench", "--env", "tabletop",
        "--methods", "cap,nesyro", "--levels", "high,low", "--trials", "2", "--no-csc",
        "--faults", "llm", "--tasks", "longhorizon-die,interaction-one", "--executor", "serial",
        "--db", str(db),
    ]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    with Store(db) as store:
        store.add(
            EpisodeResult(
                key=EpisodeKey("nesyro", "tabletop", "relocation-trash", "high", 0, 0.0),
                task_type="Object Relocation",
                writer="offline",
                csc_model=None,
                epsilon=0.0988,
                status="error",
                error="WorkerCrashed: the worker process died",
            )
        )
    return db


@pytest.fixture(scope="session")
def browser() -> Iterator[Any]:
    reason = why_unavailable()
    if reason:
        pytest.skip(f"headless Chromium unavailable: {reason} (.ci/run installs it)")
    with chromium() as b:
        yield b


@pytest.fixture
def page_of(browser: Any) -> Iterator[Any]:
    """Open an HTML file at a viewport size; fails the test on any JavaScript error."""
    opened: list[tuple[Any, list[str]]] = []

    def open_(path: Path, width: int = 1280, height: int = 800) -> Any:
        page = browser.new_page(viewport={"width": width, "height": height})
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.goto(path.as_uri() if isinstance(path, Path) else path)
        page.wait_for_selector("body[data-ready=true]", timeout=10_000)
        opened.append((page, errors))
        return page

    yield open_
    for page, errors in opened:
        page.close()
        assert not errors, f"JavaScript errors on the page: {errors}"

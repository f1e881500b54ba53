"""bench_repairs counts the verification-failed episodes whose rounds repeated a program or a
feedback (π_main or any probe, same frozen prefix only): the baseline for issue 21's repairs."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import pytest

from nesyro.bench.store import EpisodeResult, Store
from nesyro.bench.suite import EpisodeKey

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import bench_repairs


def _round(code: str, feedback: str, frozen: int = 0) -> dict[str, Any]:
    return {"attempt": 0, "code": code, "spec": "{}", "ok": False, "feedback": feedback,
            "writer": "w", "frozen": frozen}  # fmt: skip


def _node(rounds: list[dict[str, Any]], reason: str = "", probes: list[Any] = ()) -> dict:
    return {"kind": "main", "reason": reason, "rounds": rounds,
            "probes": [{"at": 0, "policy": p} for p in probes]}  # fmt: skip


FAILED = "verification failed after 3 rounds: - goal x does not hold"
TRACES = {
    ("high", 0): _node([_round("a", "x"), _round("a", "y"), _round("b", "z")], FAILED),
    ("high", 1): _node(
        [_round("c", "x"), _round("c", "x", frozen=1), _round("d", "x")],
        FAILED,
        [_node([_round("p", "u"), _round("p", "v")])],
    ),
    ("high", 2): _node([_round("a", "x"), _round("a", "x")]),  # executed: not counted
    ("low", 0): _node([_round("e", "x"), _round("e", "y", frozen=2)], FAILED),
}


@pytest.fixture
def db(tmp_path: Path) -> Path:
    path = tmp_path / "r.sqlite"
    with Store(path) as store:
        for (level, seed), root in TRACES.items():
            store.add(
                EpisodeResult(
                    key=EpisodeKey("nesyro", "tabletop", "interaction-one", level, seed, 0.0),
                    task_type="Object Interaction", writer="w", csc_model=None, epsilon=None,
                    status="ok", trace={"success": False, "root": root},
                )
            )  # fmt: skip
    return path


def test_counts_repeats_in_main_and_probes_with_the_same_frozen_prefix(
    db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "r.json"
    assert bench_repairs.main([str(db), "--json", str(out)]) == 0
    cells = {(c["level"]): c for c in json.loads(out.read_text())}
    assert cells["high"] == {
        "method": "nesyro", "level": "high", "episodes": 3, "verification_failed": 2,
        "repeated_program": 2, "repeated_feedback": 1,
    }  # fmt: skip
    assert cells["low"]["verification_failed"] == 1 and cells["low"]["repeated_program"] == 0
    assert "| nesyro | high | 3 | 2 | 2 | 1 |" in capsys.readouterr().out

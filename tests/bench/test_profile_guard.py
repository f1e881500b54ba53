"""A results database records the writer's fault-profile fingerprint, so a sweep is never
resumed under other rates of the same profile name (``llm`` was redefined in issue 20)."""

from __future__ import annotations

import dataclasses
import sqlite3
from pathlib import Path

import pytest
from bench_fakes import FACTORY

from nesyro.bench.runner import run_sweep
from nesyro.bench.store import EpisodeResult, Store, StoreError
from nesyro.bench.suite import EpisodeKey, grid
from nesyro.config import resolve
from nesyro.offline.profiles import LLM, LLM_V1, MILD, REDEFINED


def _keys() -> list[EpisodeKey]:
    return grid("tabletop", ["cap"], ["high"], 2, ["interaction-one"])


def _sweep(db: Path, faults: str) -> int:
    return run_sweep(_keys(), db, executor="serial", factory=FACTORY, progress=False,
                     settings=resolve(faults=faults)).ran  # fmt: skip


def test_the_fingerprint_follows_the_rates_not_the_name_or_the_doc() -> None:
    assert LLM.fingerprint != LLM_V1.fingerprint
    assert dataclasses.replace(LLM, name="x", doc="y").fingerprint == LLM.fingerprint
    assert dataclasses.replace(LLM, misread_count=0.021).fingerprint != LLM.fingerprint
    assert REDEFINED == {"llm": "llm-v1"}


def test_a_sweep_records_its_profile_and_refuses_other_rates_of_that_name(tmp_path: Path) -> None:
    db = tmp_path / "r.sqlite"
    assert _sweep(db, "mild") == 2
    assert _sweep(db, "mild") == 0  # resumed: the same rates
    with sqlite3.connect(db) as c:
        (value,) = c.execute("SELECT value FROM meta WHERE key = 'fault_profile:mild'").fetchone()
        assert value == MILD.fingerprint
        c.execute("UPDATE meta SET value = 'other' WHERE key = 'fault_profile:mild'")
    with pytest.raises(StoreError, match="other rates of that fault profile; sweep into a new"):
        _sweep(db, "mild")
    _sweep(db, "none")  # another profile: its own fingerprint, no clash
    with sqlite3.connect(db) as c:
        keys = {k for (k,) in c.execute("SELECT key FROM meta WHERE key LIKE 'fault_profile:%'")}
    assert keys == {"fault_profile:mild", "fault_profile:none"}


def test_llm_episodes_from_before_the_redefinition_are_not_resumed(tmp_path: Path) -> None:
    db = tmp_path / "old.sqlite"
    with Store(db) as store:  # what a pre-issue-20 sweep left: rows, no fingerprint
        store.add(
            EpisodeResult(
                key=EpisodeKey("cap", "tabletop", "interaction-one", "high", 0, 0.0),
                task_type="Object Interaction", writer="offline+llm", csc_model=None,
                epsilon=None, status="error", error="x",
            )
        )  # fmt: skip
    with pytest.raises(StoreError, match=r"before that fault profile was redefined.*'llm-v1'"):
        _sweep(db, "llm")
    assert _sweep(db, "llm-v1") == 2  # its own name: recorded and run
    fresh = tmp_path / "new.sqlite"
    assert _sweep(fresh, "llm") == 2 and _sweep(fresh, "llm") == 0

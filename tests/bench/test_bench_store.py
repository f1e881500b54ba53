"""The episode grid and the SQLite store: round trip, uniqueness, resume keys, versioning."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from nesyro.agent.trace import EpisodeTrace
from nesyro.bench.store import (
    SCHEMA_VERSION,
    EpisodeResult,
    Store,
    StoreError,
    comparable,
    rows_from,
)
from nesyro.bench.suite import (
    EpisodeKey,
    available_methods,
    grid,
    parse_levels,
    parse_methods,
    parse_seeds,
)
from nesyro.envs.base import TASK_TYPES


def test_grid_gives_every_method_the_same_seeded_episodes() -> None:
    keys = grid("tabletop", ["cap", "nesyro"], "all", 3)
    assert len(keys) == 2 * 4 * 2 * 4 * 3  # methods × task types × instructions × levels × trials
    per_method = {
        m: {(k.task, k.level, k.seed) for k in keys if k.method == m} for m in ("cap", "nesyro")
    }
    assert per_method["cap"] == per_method["nesyro"]
    assert {k.seed for k in keys} == {0, 1, 2}
    assert {k.level for k in keys} == {"high", "low", "stochastic", "complete"}
    assert len(set(keys)) == len(keys)
    # seeds outer, methods inner: a half-finished sweep covers every method alike
    assert [k.method for k in keys[:2]] == ["cap", "nesyro"] and keys[0].seed == 0
    sub = grid("realworld", ["cap"], "High,complete", 1, "interaction-one,interaction-two")
    assert {(k.task, k.level) for k in sub} == {
        (t, lv) for t in ("interaction-one", "interaction-two") for lv in ("high", "complete")
    }


def test_grid_runs_the_seeds_asked_for() -> None:
    """``--seeds``: any seed set, not only 0..trials-1 (calibration used seeds from 1000 on)."""
    assert parse_seeds("1000-1002, 7,1001") == (1000, 1001, 1002, 7)
    keys = grid("tabletop", ["cap"], "high", 10, "interaction-one", seeds=parse_seeds("2000-2002"))
    assert [k.seed for k in keys] == [2000, 2001, 2002]  # trials is overridden
    for bad in ("", "a-b", "5-3", "-1", "1,,x"):
        with pytest.raises(ValueError, match="seed"):
            parse_seeds(bad)
    with pytest.raises(ValueError, match="non-empty"):
        grid("tabletop", ["cap"], "high", 1, seeds=())


def test_grid_rejects_unknown_names() -> None:
    with pytest.raises(ValueError, match="observability level"):
        grid("tabletop", ["cap"], "medium", 1)
    with pytest.raises(ValueError, match="unknown task"):
        grid("tabletop", ["cap"], "all", 1, "fly-away")
    with pytest.raises(ValueError, match="unknown environment"):
        grid("moon", ["cap"], "all", 1)
    with pytest.raises(ValueError, match="trials"):
        grid("tabletop", ["cap"], "all", 0)
    assert parse_levels("all") == ("high", "low", "stochastic", "complete")


def test_methods_all_reads_the_agent_registry() -> None:
    from nesyro.agent.methods import METHODS

    assert set(parse_methods("all")) == set(available_methods()) <= set(METHODS.ids())
    assert {"cap", "nesyro", "lemur"} <= set(parse_methods("all"))
    assert parse_methods("cap, nesyro") == ("cap", "nesyro")
    with pytest.raises(ValueError, match="unknown method 'gpt-9'"):
        parse_methods("cap,gpt-9")


def _result(key: EpisodeKey, *, writer: str = "w", csc: str | None = None, sr: bool = True):
    trace = EpisodeTrace(
        key.method,
        key.env,
        key.task,
        "Object Interaction",
        key.level,
        key.seed,
        "Open a drawer",
        writer,
        csc,
        0.3,
        key.noise,
    )
    trace.goal_conditions = [sr, True]
    trace.success = sr
    trace.irreversible_actions = 2
    trace.probes_executed = 1
    trace.costs.llm_calls = 3
    trace.costs.planner_calls = 4
    trace.costs.seconds = {"writer": 0.5, "planner": 0.25}
    trace.wall_seconds = 1.0
    return EpisodeResult(
        key, "Object Interaction", writer, csc, 0.3, "ok", "", trace.to_json(), 1.0
    )


KEY = EpisodeKey("nesyro", "tabletop", "interaction-one", "high", 0)


def test_round_trip_and_uniqueness(tmp_path: Path) -> None:
    db = tmp_path / "r.sqlite"
    with Store(db) as store:
        assert store.schema_version == SCHEMA_VERSION
        assert store._db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        res = _result(KEY, sr=False)
        assert store.add(res)
        assert not store.add(res)  # the same episode is stored once
        assert not store.add(_result(KEY))  # … even with another outcome
        assert store.add(_result(KEY, writer="other"))  # another writer is another row
        assert store.add(_result(KEY, csc="gemma"))  # and another CSC model
        assert store.count() == 3
    with Store(db, readonly=True) as store:
        (row,) = store.rows({"writer": "w", "csc_model": None}, with_trace=True)
        assert row["csc_model"] is None  # stored as '' so that UNIQUE holds, read as None
        assert (row["sr"], row["gc"], row["ia"], row["probes"]) == (0, 0.5, 2, 1)
        assert (row["llm_calls"], row["planner_calls"], row["z3_checks"]) == (3, 4, 0)
        assert (row["writer_s"], row["planner_s"], row["csc_s"]) == (0.5, 0.25, 0.0)
        assert row["status"] == "ok" and row["task_type"] == "Object Interaction"
        assert row["trace"] == res.trace  # compressed JSON comes back whole
        assert len(store.rows({"writer": ["w", "other"]})) == 3
        assert "trace" not in store.rows()[0]
        with pytest.raises(ValueError, match="unknown column"):
            store.rows({"bogus; DROP TABLE episodes": 1})


def test_error_without_a_trace_is_a_failure_row(tmp_path: Path) -> None:
    with Store(tmp_path / "e.sqlite") as store:
        store.add(EpisodeResult(KEY, "Object Interaction", "w", None, None, "error", "boom"))
        (row,) = store.rows()
        assert (row["status"], row["error"], row["sr"], row["gc"], row["ia"]) == (
            "error",
            "boom",
            0,
            0.0,
            None,
        )
        assert store.delete_errors([KEY]) == 1 and store.count() == 0


def test_done_keys_respect_writer_and_csc_identity(tmp_path: Path) -> None:
    other = EpisodeKey("cap", "tabletop", "interaction-one", "high", 0)
    with Store(tmp_path / "d.sqlite") as store:
        store.add(_result(KEY, csc="gemma"))
        store.add(_result(other))
        assert store.done_keys() == {KEY, other}
        assert store.done_keys({"nesyro": ("w", "gemma"), "cap": ("w", None)}) == {KEY, other}
        assert store.done_keys({"nesyro": ("w", None), "cap": ("w", None)}) == {other}
        assert store.done_keys({"cap": ("w2", None)}) == set()


def test_refuses_newer_schema_and_foreign_files(tmp_path: Path) -> None:
    db = tmp_path / "new.sqlite"
    Store(db).close()
    with sqlite3.connect(db) as con:
        con.execute("UPDATE meta SET value = '99' WHERE key = 'schema_version'")
    with pytest.raises(StoreError, match="schema version 99, newer"):
        Store(db)
    junk = tmp_path / "junk.sqlite"
    junk.write_text("not a database at all " * 100)
    with pytest.raises(StoreError, match="not a readable results database"):
        Store(junk, readonly=True)
    foreign = tmp_path / "foreign.sqlite"
    with sqlite3.connect(foreign) as con:
        con.execute("CREATE TABLE people (name TEXT)")
    with pytest.raises(StoreError, match="not a nesyro results database"):
        Store(foreign)
    with pytest.raises(StoreError, match="no such results database"):
        Store(tmp_path / "missing.sqlite", readonly=True)


def test_rows_from_several_databases_and_comparable(tmp_path: Path) -> None:
    a, b = tmp_path / "a.sqlite", tmp_path / "b.sqlite"
    for path, writer in ((a, "w"), (b, "x")):
        with Store(path) as store:
            store.add(_result(KEY, writer=writer))
    rows = rows_from([a, b], with_trace=True)
    assert [(Path(r["db"]).name, r["writer"]) for r in rows] == [
        ("a.sqlite", "w"),
        ("b.sqlite", "x"),
    ]
    ca, cb = comparable(rows[0]), comparable(rows[1])
    assert "wall_seconds" not in ca and "seconds" not in ca["trace"]["costs"]
    assert {k: v for k, v in ca.items() if k not in ("writer", "trace")} == {
        k: v for k, v in cb.items() if k not in ("writer", "trace")
    }
    assert set(TASK_TYPES) >= {r["task_type"] for r in rows}


def test_a_version_1_file_is_read_and_upgraded_without_losing_rows(tmp_path) -> None:
    import sqlite3

    from nesyro.bench.store import ADDED_IN_2, COLUMNS, Store

    path = tmp_path / "v1.sqlite"
    old = {c: t for c, t in COLUMNS.items() if c not in ADDED_IN_2}
    db = sqlite3.connect(path)
    db.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
    db.execute("INSERT INTO meta VALUES ('schema_version', '1')")
    cols = ", ".join(f"{c} {t}" for c, t in old.items())
    db.execute(f"CREATE TABLE episodes (id INTEGER PRIMARY KEY, {cols})")
    values = {c: 0 for c in old} | {
        "method": "cap", "env": "tabletop", "task": "t", "task_type": "x", "level": "high",
        "writer": "w", "csc_model": "", "status": "ok", "error": "", "trace": None, "ia": 2,
    }
    db.execute(
        f"INSERT INTO episodes ({', '.join(values)}) VALUES ({', '.join('?' * len(values))})",
        tuple(values.values()),
    )
    db.commit()
    db.close()
    with Store(path, readonly=True) as ro:  # read as it is: the new columns read as None
        (row,) = ro.rows()
        assert row["ia"] == 2 and row["ia_undoc"] is None and row["lc_mode"] is None
    with Store(path) as rw:  # opened for writing: upgraded in place
        assert rw.schema_version == 2
        (row,) = rw.rows()
        assert row["ia"] == 2 and row["ia_undoc"] is None

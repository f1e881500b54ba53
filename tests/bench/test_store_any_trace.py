"""The results store takes any trace (issue 19): a huge integer, a lone surrogate, NaN and
±inf — in a row column or anywhere in the trace — are encoded, read back as written, and a
resumed sweep still finds the row. Before, 10**30 raised ``OverflowError`` ("too large to
convert to SQLite INTEGER"), a lone surrogate ``UnicodeEncodeError`` and a NaN in a NOT NULL
column ``IntegrityError``."""

from __future__ import annotations

import math
import sqlite3
from pathlib import Path
from typing import Any

import pytest

from nesyro.agent.trace import EpisodeTrace
from nesyro.bench.store import (
    EpisodeResult,
    Store,
    comparable,
    decode_trace,
    encode_trace,
    result_row,
)
from nesyro.bench.suite import EpisodeKey

HUGE = 10**30
GIANT = 7**9_000  # over Python's 4,300-digit int/str limit: json.dumps alone raises
LONE = "answer \ud800 and \udfff"
NAN, INF = float("nan"), float("inf")
KEY = EpisodeKey("nesyro", "tabletop", "interaction-one", "high", 0)


def same(a: Any, b: Any) -> bool:
    """Equality where NaN equals NaN (and nothing else changes)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b)  # a StrEnum member reads back as its str: equal, not the same type


def hostile_trace(key: EpisodeKey = KEY) -> dict[str, Any]:
    trace = EpisodeTrace(
        key.method,
        key.env,
        key.task,
        "Object Interaction",
        key.level,
        key.seed,
        f"open a drawer {LONE}",
        "w",
        None,
        0.3,
    )
    trace.success = True
    trace.goal_conditions = [True]
    trace.irreversible_actions = HUGE  # a row column (ia) and a trace field
    trace.probes_executed = -HUGE
    trace.costs.prompt_tokens = HUGE
    trace.costs.completion_tokens = GIANT
    trace.costs.seconds = {"writer": NAN, "planner": INF, "z3": -INF}
    trace.wall_seconds = NAN
    trace.error = LONE
    data = trace.to_json()
    data["extra"] = {
        "nan": NAN,
        "inf": [INF, -INF, NAN, 1.5],
        "huge": [HUGE, -HUGE, GIANT, 2**63, -(2**63) - 1],
        LONE: LONE,  # a lone surrogate in a key too
        "nul": "a\x00b",
        "tag": {"$int": "0x10"},  # looks like an encoding tag: must come back as it is
        "float_tag": {"$float": "nan"},
        "nested": {"$dict": {"x": 1}},
    }
    return data


def hostile_result(key: EpisodeKey = KEY, **kw: Any) -> EpisodeResult:
    fields: dict[str, Any] = {
        "task_type": f"Object Interaction {LONE}",
        "writer": f"writer {LONE}",
        "csc_model": None,
        "epsilon": NAN,
        "status": "ok",
        "error": LONE,
        "trace": hostile_trace(key),
        "wall_seconds": INF,
    }
    fields.update(kw)
    return EpisodeResult(key, **fields)


# -- the trace blob ------------------------------------------------------------------------
def test_the_trace_blob_round_trips_every_hostile_value() -> None:
    trace = hostile_trace()
    back = decode_trace(encode_trace(trace))
    assert back is not None and same(back, trace)
    assert back["extra"]["huge"][2] == GIANT and back["costs"]["completion_tokens"] == GIANT
    assert back["extra"][LONE] == LONE and back["extra"]["tag"] == {"$int": "0x10"}


def test_the_blob_is_strict_ascii_json() -> None:
    import json
    import zlib

    text = zlib.decompress(encode_trace(hostile_trace())).decode("ascii")
    json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard JSON constant {c}"))


def test_other_types_and_keys_are_encoded_not_crashed_on() -> None:
    trace = {"set": {3, 1, 2}, "tuple": (1, 2), 1: "int key", None: "none key", "obj": object()}
    back = decode_trace(encode_trace(trace))
    assert back is not None
    assert back["set"] == [1, 2, 3] and back["tuple"] == [1, 2]
    assert back["1"] == "int key" and back["null"] == "none key"
    assert back["obj"].startswith("<object object")  # the one lossy case: kept as its str


def test_old_blobs_still_decode() -> None:
    import json
    import zlib

    old = zlib.compress(json.dumps({"gc": 0.5, "x": "é"}).encode("utf-8"), 6)
    assert decode_trace(old) == {"gc": 0.5, "x": "é"}


# -- the row columns -----------------------------------------------------------------------
def test_a_hostile_row_is_stored_and_reads_back_as_written(tmp_path: Path) -> None:
    with Store(tmp_path / "h.sqlite") as store:
        assert store.add(hostile_result())
        (row,) = store.rows(with_trace=True)
    assert row["ia"] == HUGE and row["probes"] == -HUGE  # INTEGER columns, beyond 64 bits
    assert row["prompt_tokens"] == HUGE and row["completion_tokens"] == GIANT
    assert row["writer"] == f"writer {LONE}" and row["error"] == LONE  # TEXT columns
    assert row["task_type"] == f"Object Interaction {LONE}"
    assert math.isnan(row["epsilon"]) and math.isnan(row["writer_s"])  # REAL columns
    assert math.isnan(row["wall_seconds"])
    assert row["planner_s"] == INF and row["z3_s"] == -INF
    assert row["sr"] == 1 and row["gc"] == 1.0 and row["status"] == "ok"
    assert same(row["trace"], hostile_trace())
    assert comparable(row)["ia"] == HUGE


def test_nan_in_a_not_null_column_is_kept(tmp_path: Path) -> None:
    """gc is REAL NOT NULL: a bare NaN binds as NULL and fails the constraint."""
    result = hostile_result(trace=dict(hostile_trace(), gc=NAN))
    assert isinstance(result_row(result)["gc"], bytes)  # encoded, not bound as NaN
    with Store(tmp_path / "g.sqlite") as store:
        assert store.add(result)
        (back,) = store.rows()
    assert math.isnan(back["gc"])


def test_the_values_sqlite_can_hold_are_stored_as_themselves(tmp_path: Path) -> None:
    """Only what SQLite cannot hold is encoded: reports keep SQL over ordinary rows."""
    with Store(tmp_path / "n.sqlite") as store:
        store.add(hostile_result())
        r = store._db.execute(
            "SELECT typeof(ia), typeof(sr), typeof(planner_s), typeof(error), typeof(method) "
            "FROM episodes"
        ).fetchone()
    assert tuple(r) == ("blob", "integer", "real", "blob", "text")


def test_a_key_with_a_huge_seed_and_a_surrogate_task_resumes(tmp_path: Path) -> None:
    key = EpisodeKey("nesyro", "tabletop", f"task {LONE}", "high", HUGE, INF)
    db = tmp_path / "k.sqlite"
    with Store(db) as store:
        assert store.add(hostile_result(key))
        assert not store.add(hostile_result(key))  # UNIQUE still holds on encoded values
        done = store.done_keys()
        assert done == {key}
        assert store.done_keys({"nesyro": (f"writer {LONE}", None)}) == done
        assert len(store.rows({"seed": HUGE, "task": key.task})) == 1
        assert len(store.rows({"writer": f"writer {LONE}"})) == 1
    with Store(db, readonly=True) as again:
        assert again.done_keys() == {key}


def test_a_nan_noise_is_stored_once(tmp_path: Path) -> None:
    """NaN equals nothing, so such a key is never 'done'; re-running it stores nothing twice."""
    key = EpisodeKey("nesyro", "tabletop", "interaction-one", "high", 0, NAN)
    with Store(tmp_path / "nan.sqlite") as store:
        assert store.add(hostile_result(key))
        assert not store.add(hostile_result(key))
        (got,) = store.done_keys()
        assert math.isnan(got.noise) and store.count() == 1


def test_a_resumed_sweep_still_resumes(tmp_path: Path) -> None:
    """Ordinary keys beside hostile rows: done_keys and delete_errors work as before."""
    db = tmp_path / "r.sqlite"
    plain = EpisodeKey("cap", "tabletop", "interaction-one", "high", 1)
    err = EpisodeKey("cap", "tabletop", "interaction-one", "high", 2)
    with Store(db) as store:
        assert store.add(hostile_result())
        assert store.add(EpisodeResult(plain, "Object Interaction", "w", None, 0.3, "ok"))
        assert store.add(EpisodeResult(err, "Object Interaction", "w", None, None, "error", LONE))
        assert store.done_keys() == {KEY, plain, err}
        assert store.delete_errors([err]) == 1
        assert store.done_keys() == {KEY, plain}
    with Store(db, readonly=True) as again:
        assert again.done_keys() == {KEY, plain}


def test_sqlite_alone_would_have_refused_these(tmp_path: Path) -> None:
    """The triggers, against a bare table: why the encoding is needed."""
    db = sqlite3.connect(tmp_path / "raw.sqlite")
    db.execute("CREATE TABLE t (i INTEGER, r REAL NOT NULL, s TEXT)")
    with pytest.raises(OverflowError):
        db.execute("INSERT INTO t VALUES (?, 1.0, 'x')", (HUGE,))
    with pytest.raises(UnicodeEncodeError):
        db.execute("INSERT INTO t VALUES (1, 1.0, ?)", (LONE,))
    with pytest.raises(sqlite3.IntegrityError):
        db.execute("INSERT INTO t VALUES (1, ?, 'x')", (NAN,))
    db.close()

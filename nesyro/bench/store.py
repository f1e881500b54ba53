"""Sweep results in SQLite: one row per episode, written in one transaction each.

Why SQLite: a sweep is killed and resumed, several databases are compared in one report, and
rows are filtered by any column; a single file with atomic commits (WAL) does all of that
with the standard library. The schema is versioned in a ``meta`` table; a database written by
a newer schema is refused rather than misread.

``csc_model`` is stored as ``''`` when no CSC model was used: SQLite treats NULLs as distinct
in a UNIQUE constraint, which would let the same episode be stored twice. :meth:`Store.rows`
gives it back as ``None``.

Any trace is stored (issue 19): what an episode records may hold an LLM's text and numbers,
and a value the database or JSON cannot hold is encoded, never dropped or crashed on.

* The trace blob is strict JSON (no ``NaN`` literals) in ASCII: a lone surrogate travels as its
  ``\\udXXX`` escape; NaN and ±inf as ``{"$float": "nan"}``; an integer too long for
  Python's int/str conversion as ``{"$int": "0x…"}``; a dict that itself looks like a tag as
  ``{"$dict": …}``; a key that is not a string as its ``str``; another type (a set, bytes, an
  object) as a list or its ``str`` (the one lossy case). :func:`decode_trace` undoes each tag.
* A column value SQLite cannot hold as its type (an integer beyond 64 bits, a NaN, a string
  with a lone surrogate, a value of the wrong kind) is stored as a BLOB holding the value in
  that same JSON; :meth:`Store.rows` and :meth:`Store.done_keys` decode it, so a row reads back
  as written and a resumed sweep finds it. Every other value is stored as itself.
"""

from __future__ import annotations

import json
import math
import sqlite3
import sys
import time
import zlib
from collections.abc import Collection, Iterable, Iterator, Mapping
from contextlib import closing, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from nesyro.bench.suite import EpisodeKey

SCHEMA_VERSION = 2
#: Columns added after version 1, with their SQL types: a version-1 file gains them on open.
ADDED_IN_2 = {"ia_undoc": "INTEGER", "lc_mode": "TEXT"}

#: Column name → SQL type, in table order (``id`` first, not listed).
COLUMNS: dict[str, str] = {
    "method": "TEXT NOT NULL",
    "env": "TEXT NOT NULL",
    "task": "TEXT NOT NULL",
    "task_type": "TEXT NOT NULL",
    "level": "TEXT NOT NULL",
    "seed": "INTEGER NOT NULL",
    "noise": "REAL NOT NULL",
    "writer": "TEXT NOT NULL",
    "csc_model": "TEXT NOT NULL",
    "epsilon": "REAL",
    "lc_mode": "TEXT",  # the NeSyRo variants' LC mode (paper | strict | probabilistic | off)
    "sr": "INTEGER NOT NULL",
    "gc": "REAL NOT NULL",
    "ia": "INTEGER",
    "ia_undoc": "INTEGER",  # of ia, from hazards the robot's documented model lacks
    "probes": "INTEGER",
    "llm_calls": "INTEGER",
    "prompt_tokens": "INTEGER",
    "completion_tokens": "INTEGER",
    "csc_calls": "INTEGER",
    "planner_calls": "INTEGER",
    "z3_checks": "INTEGER",
    "writer_s": "REAL",
    "z3_s": "REAL",
    "planner_s": "REAL",
    "csc_s": "REAL",
    "env_s": "REAL",
    "wall_seconds": "REAL",
    "status": "TEXT NOT NULL CHECK (status IN ('ok', 'error'))",
    "error": "TEXT NOT NULL",
    "trace": "BLOB",
    "created": "REAL NOT NULL",
}
UNIQUE = ("method", "env", "task", "level", "seed", "noise", "writer", "csc_model")
#: Seconds per part of an episode: the trace's ``costs.seconds`` keys mapped to columns.
PARTS = ("writer", "z3", "planner", "csc", "env")
TIMING_COLUMNS = (*(f"{p}_s" for p in PARTS), "wall_seconds", "created")
COST_COLUMNS = (
    "llm_calls",
    "prompt_tokens",
    "completion_tokens",
    "csc_calls",
    "planner_calls",
    "z3_checks",
)


class StoreError(Exception):
    """The file is not a results database this version can read; the message says why."""


@dataclass(frozen=True)
class EpisodeResult:
    """What a worker sends back: the trace JSON, or no trace and the error that stopped it.

    The writer and CSC model are reported by the worker that ran the episode, so the stored
    row says what actually produced it.
    """

    key: EpisodeKey
    task_type: str
    writer: str
    csc_model: str | None
    epsilon: float | None
    status: str  # ok | error
    error: str = ""
    trace: Mapping[str, Any] | None = None
    wall_seconds: float = 0.0

    @property
    def sr(self) -> int:
        return int(bool(self.trace and self.trace.get("success")))


# -- values JSON and SQLite cannot hold ----------------------------------------------------
_TAGS = ("$int", "$float", "$dict")
_INT64 = (-(2**63), 2**63 - 1)
_MAX_DEPTH = 200  # deeper than any trace; a deeper subtree is kept as its str


def _int_digits_ok(v: int) -> bool:
    """Whether str(v) works under Python's int/str conversion limit (4,300 digits by default)."""
    limit = sys.get_int_max_str_digits()
    return limit == 0 or v.bit_length() * 0.30103 < limit - 2


def _str(value: object) -> str:
    """str() that a hostile __str__ cannot turn into a crash of the store."""
    try:
        return str(value)
    except Exception as e:
        return f"<unprintable {type(value).__name__}: {type(e).__name__}>"


def _jsonable(value: Any, depth: int = 0) -> Any:
    """``value`` as strict-JSON-safe data, tagged where plain JSON cannot hold it exactly."""
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, int):
        v = int(value)  # an IntEnum or other int subclass as the int it is
        return v if _int_digits_ok(v) else {"$int": hex(v)}
    if isinstance(value, float):
        return float(value) if math.isfinite(value) else {"$float": repr(float(value))}
    if depth >= _MAX_DEPTH:
        return _str(value)
    if isinstance(value, Mapping):
        out = {_key(k): _jsonable(v, depth + 1) for k, v in value.items()}
        return {"$dict": out} if len(out) == 1 and next(iter(out)) in _TAGS else out
    if isinstance(value, list | tuple | set | frozenset):
        out_items = [_jsonable(v, depth + 1) for v in value]
        if isinstance(value, set | frozenset):  # in an order no hash seed changes
            out_items.sort(key=lambda v: json.dumps(v, sort_keys=True))
        return out_items
    return _str(value)


def _key(k: object) -> str:
    if isinstance(k, str):
        return k
    if isinstance(k, int) and not isinstance(k, bool) and not _int_digits_ok(k):
        return hex(k)
    return json.dumps(k) if isinstance(k, bool) or k is None else _str(k)


def _untag(value: Any) -> Any:
    """Undo :func:`_jsonable`'s tags."""
    if isinstance(value, list):
        return [_untag(v) for v in value]
    if not isinstance(value, dict):
        return value
    if len(value) == 1:
        ((tag, inner),) = value.items()
        if tag == "$int" and isinstance(inner, str):
            return int(inner, 16)
        if tag == "$float" and isinstance(inner, str):
            return float(inner)
        if tag == "$dict" and isinstance(inner, dict):
            return {k: _untag(v) for k, v in inner.items()}
    return {k: _untag(v) for k, v in value.items()}


def _dumps(value: Any) -> str:
    """Strict, ASCII, key-sorted JSON of any value (see the module docstring)."""
    return json.dumps(_jsonable(value), sort_keys=True, ensure_ascii=True, allow_nan=False)


def _loads(text: str | bytes) -> Any:
    return _untag(json.loads(text))


def encode_trace(trace: Mapping[str, Any]) -> bytes:
    return zlib.compress(_dumps(trace).encode("ascii"), 6)


def decode_trace(blob: bytes | None) -> dict[str, Any] | None:
    return None if blob is None else _loads(zlib.decompress(blob).decode("utf-8"))


def _cell(column: str, value: Any) -> Any:
    """A column value as SQLite holds it: itself where it reads back as the same value, else
    a BLOB of its JSON (a NaN would read back as NULL, an int beyond 64 bits does not bind, a
    lone surrogate does not encode, a "3" in a numeric column would read back as 3)."""
    if value is None or (column == "trace" and isinstance(value, bytes)):
        return value
    text = COLUMNS[column].startswith("TEXT")
    if isinstance(value, bool):
        value = int(value)
    if isinstance(value, int) and not text:
        v = int(value)
        if _INT64[0] <= v <= _INT64[1] and (
            COLUMNS[column].startswith("INTEGER") or abs(v) <= 2**53
        ):
            return float(v) if COLUMNS[column].startswith("REAL") else v
    elif isinstance(value, float) and not text and not math.isnan(value):
        return float(value)  # ±inf included: SQLite holds it
    elif isinstance(value, str) and text:
        try:
            value.encode("utf-8")
            return str(value)
        except UnicodeEncodeError:
            pass
    return _dumps(value).encode("ascii")


def _uncell(column: str, value: Any) -> Any:
    """What :func:`_cell` stored, back as the value it was."""
    if isinstance(value, bytes) and column != "trace":
        return _loads(value)
    return value


def _int_of(value: Any, default: int | None = 0) -> Any:
    """A trace's count as an int where it is one (2.0, "3" as before); else as it is, so that
    the column keeps what the trace said (stored as JSON when SQLite cannot hold it)."""
    if value is None:
        return default
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return int(value) if math.isfinite(value) else value
    if isinstance(value, str):
        try:
            return int(value)
        except ValueError:
            return value
    return value


def _float_of(value: Any, default: float | None = 0.0) -> Any:
    """A trace's measure as a float where it is one; else as it is (see :func:`_int_of`)."""
    if value is None:
        return default
    if isinstance(value, bool):
        return float(value)
    if isinstance(value, int | float):
        try:
            return float(value)
        except OverflowError:
            return value
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def _mapping(value: Any) -> Mapping[str, Any]:
    return value if isinstance(value, Mapping) else {}


def result_row(result: EpisodeResult) -> dict[str, Any]:
    """The column values of one result (errors without a trace count as SR 0, GC 0)."""
    k, t = result.key, result.trace
    trace = _mapping(t)
    costs = _mapping(trace.get("costs"))
    seconds = _mapping(costs.get("seconds"))
    row: dict[str, Any] = {
        "method": k.method,
        "env": k.env,
        "task": k.task,
        "task_type": result.task_type,
        "level": k.level,
        "seed": _int_of(k.seed),
        "noise": _float_of(k.noise),
        "writer": result.writer,
        "csc_model": result.csc_model or "",
        "epsilon": _float_of(result.epsilon, None),
        "lc_mode": trace.get("lc_mode"),
        "sr": result.sr,
        "gc": _float_of(trace.get("gc"), 0.0) if t else 0.0,
        "ia": _int_of(trace.get("irreversible_actions")) if t else None,
        "ia_undoc": _int_of(trace.get("irreversible_undocumented")) if t else None,
        "probes": _int_of(trace.get("probes_executed")) if t else None,
        **{c: (_int_of(costs.get(c)) if t else None) for c in COST_COLUMNS},
        **{f"{p}_s": (_float_of(seconds.get(p)) if t else None) for p in PARTS},
        "wall_seconds": _float_of(trace.get("wall_seconds", result.wall_seconds))
        if t
        else result.wall_seconds,
        "status": result.status,
        "error": result.error,
        "trace": encode_trace(t) if t is not None else None,
        "created": time.time(),
    }
    return {c: _cell(c, v) for c, v in row.items()}


class Store:
    """One results database. ``readonly`` opens an existing file for reporting only."""

    def __init__(self, path: str | Path, *, readonly: bool = False, timeout: float = 30.0):
        self.path = Path(path)
        self.readonly = readonly
        self._missing: set[str] = set()  # columns a read-only older file lacks
        if readonly and not self.path.is_file():
            raise StoreError(f"{self.path}: no such results database")
        try:
            if readonly:
                uri = f"{self.path.resolve().as_uri()}?mode=ro"
                self._db = sqlite3.connect(uri, uri=True, timeout=timeout)
            else:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._db = sqlite3.connect(self.path, timeout=timeout)
            self._db.row_factory = sqlite3.Row
            self._db.execute(f"PRAGMA busy_timeout = {int(timeout * 1000)}")
            self._open()
        except sqlite3.DatabaseError as e:
            raise StoreError(f"{self.path}: not a readable results database ({e})") from None

    # -- schema --------------------------------------------------------------------------
    def _open(self) -> None:
        tables = {r[0] for r in self._db.execute("SELECT name FROM sqlite_master")}
        if "meta" not in tables:
            if tables - {"sqlite_sequence"}:
                raise StoreError(
                    f"{self.path}: a SQLite database but not a nesyro results database "
                    f"(tables: {', '.join(sorted(tables))})"
                )
            if self.readonly:
                raise StoreError(f"{self.path}: empty database, no results in it")
            self._create()
            self._missing = set()
            return
        row = self._db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
        version = int(row[0]) if row else 0
        if version > SCHEMA_VERSION:
            raise StoreError(
                f"{self.path} has results schema version {version}, newer than this nesyro "
                f"reads ({SCHEMA_VERSION}); upgrade nesyro to read it"
            )
        if version < 1:
            raise StoreError(f"{self.path}: results schema version missing or invalid")
        have = {r[1] for r in self._db.execute("PRAGMA table_info(episodes)")}
        self._missing = {c for c in ADDED_IN_2 if c not in have}
        if not self.readonly:
            self._db.execute("PRAGMA journal_mode = WAL")
            if self._missing:  # a version-1 file: add the new columns, keep every row
                with self._tx() as db:
                    for c in sorted(self._missing):
                        db.execute(f"ALTER TABLE episodes ADD COLUMN {c} {ADDED_IN_2[c]}")
                    db.execute(
                        "UPDATE meta SET value = ? WHERE key = 'schema_version'",
                        (str(SCHEMA_VERSION),),
                    )
                self._missing = set()

    def _create(self) -> None:
        self._db.execute("PRAGMA journal_mode = WAL")
        cols = ",\n  ".join(f"{name} {sql}" for name, sql in COLUMNS.items())
        with self._tx() as db:
            db.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
            db.execute(
                "INSERT INTO meta (key, value) VALUES ('schema_version', ?), ('created', ?)",
                (str(SCHEMA_VERSION), str(time.time())),
            )
            db.execute(
                f"CREATE TABLE episodes (\n  id INTEGER PRIMARY KEY,\n  {cols},\n"
                f"  UNIQUE ({', '.join(UNIQUE)})\n)"
            )
            db.execute("CREATE INDEX episodes_method ON episodes (method, env, task_type)")

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        """One explicit transaction: committed whole or not at all (a kill leaves no half)."""
        self._db.execute("BEGIN IMMEDIATE")
        try:
            yield self._db
        except BaseException:
            self._db.rollback()
            raise
        self._db.commit()

    @property
    def schema_version(self) -> int:
        row = self._db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
        return int(row[0])

    # -- the writer's fault profile --------------------------------------------------------
    def check_profile(
        self, name: str, fingerprint: str, *, redefined_as: str | None = None
    ) -> None:
        """Refuse to add to episodes swept under other rates of the fault profile ``name``, and
        record its fingerprint where none is. ``redefined_as``: the name the profile's earlier
        rates have now; episodes of writer ``*+name`` in a database that recorded no
        fingerprint for it were swept under those."""
        key = f"fault_profile:{name}"
        row = self._db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        if row is not None:
            if row[0] != fingerprint:
                raise StoreError(
                    f"{self.path}: its {name!r} episodes were swept with other rates of that "
                    "fault profile; sweep into a new --db"
                )
            return
        if redefined_as is not None:
            (old,) = self._db.execute(
                "SELECT COUNT(*) FROM episodes WHERE writer LIKE ?", (f"%+{name}",)
            ).fetchone()
            if old:
                raise StoreError(
                    f"{self.path}: its {old} {name!r} episodes were swept before that fault "
                    f"profile was redefined (their rates are today's {redefined_as!r}); sweep "
                    "into a new --db"
                )
        with self._tx() as db:  # a sweep started beside this one may have recorded it first
            db.execute("INSERT OR IGNORE INTO meta (key, value) VALUES (?, ?)", (key, fingerprint))
        self.check_profile(name, fingerprint)

    # -- writing -------------------------------------------------------------------------
    def add(self, result: EpisodeResult) -> bool:
        """Store one episode in its own transaction; False if that row already exists."""
        row = result_row(result)
        names = ", ".join(row)
        marks = ", ".join("?" for _ in row)
        with self._tx() as db:
            cur = db.execute(
                f"INSERT INTO episodes ({names}) VALUES ({marks}) ON CONFLICT DO NOTHING",
                tuple(row.values()),
            )
            return cur.rowcount == 1

    def delete_errors(self, keys: Iterable[EpisodeKey] | None = None) -> int:
        """Drop error rows (of these keys, or all) so a resumed sweep runs them again."""
        with self._tx() as db:
            if keys is None:
                return db.execute("DELETE FROM episodes WHERE status = 'error'").rowcount
            n = 0
            for k in keys:
                n += db.execute(
                    "DELETE FROM episodes WHERE status = 'error' AND method = ? AND env = ? "
                    "AND task = ? AND level = ? AND seed = ? AND noise = ?",
                    _key_cells(k),
                ).rowcount
            return n

    # -- reading -------------------------------------------------------------------------
    def done_keys(
        self, identity: Mapping[str, tuple[str, str | None]] | None = None
    ) -> set[EpisodeKey]:
        """Keys with a stored row, for resuming.

        ``identity`` maps a method to the (writer, csc_model) its rows must have, so a sweep
        with another writer or CSC model into the same file is not mistaken for done; methods
        it does not name have no rows done. Without it, any row counts.
        """
        sql = "SELECT method, env, task, level, seed, noise, writer, csc_model FROM episodes"
        out: set[EpisodeKey] = set()
        for raw in self._db.execute(sql):
            r = {c: _uncell(c, raw[c]) for c in raw.keys()}  # noqa: SIM118 (a sqlite3.Row)
            if identity is not None:
                want = identity.get(r["method"])
                if want is None or (r["writer"], r["csc_model"]) != (want[0], want[1] or ""):
                    continue
            out.add(EpisodeKey(r["method"], r["env"], r["task"], r["level"], r["seed"], r["noise"]))
        return out

    def rows(
        self,
        filters: Mapping[str, Any] | None = None,
        *,
        with_trace: bool = False,
    ) -> list[dict[str, Any]]:
        """Rows as dicts, filtered by column (a value, or a collection of accepted values).

        ``with_trace`` decodes the stored trace JSON into ``row["trace"]``; otherwise the
        column is left out, which keeps reports over large sweeps light.
        """
        cols = [
            "id",
            *(c for c in COLUMNS if (with_trace or c != "trace") and c not in self._missing),
        ]
        where, args = _where(filters or {})
        sql = f"SELECT {', '.join(cols)} FROM episodes{where} ORDER BY id"
        out = []
        for r in self._db.execute(sql, args):
            d = {c: _uncell(c, v) for c, v in dict(r).items()}
            d.update({c: None for c in self._missing})  # a read-only version-1 file
            d["csc_model"] = d["csc_model"] or None
            if with_trace:
                d["trace"] = decode_trace(d["trace"])
            out.append(d)
        return out

    def count(self) -> int:
        return int(self._db.execute("SELECT COUNT(*) FROM episodes").fetchone()[0])

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _where(filters: Mapping[str, Any]) -> tuple[str, list[Any]]:
    clauses, args = [], []
    for col, want in filters.items():
        if col not in COLUMNS and col != "id":
            raise ValueError(f"unknown column {col!r}; columns are: {', '.join(COLUMNS)}")
        values = (
            list(want) if isinstance(want, Collection) and not isinstance(want, str) else [want]
        )
        if col == "csc_model":
            values = [v or "" for v in values]
        if col != "id":
            values = [_cell(col, v) for v in values]
        if not values:
            clauses.append("0")
            continue
        clauses.append(f"{col} IN ({', '.join('?' for _ in values)})")
        args.extend(values)
    return (" WHERE " + " AND ".join(clauses) if clauses else ""), args


def _key_cells(k: EpisodeKey) -> tuple[Any, ...]:
    """An episode key's values as the row stores them (for a WHERE on the key)."""
    return tuple(
        _cell(c, v)
        for c, v in (
            ("method", k.method),
            ("env", k.env),
            ("task", k.task),
            ("level", k.level),
            ("seed", _int_of(k.seed)),
            ("noise", _float_of(k.noise)),
        )
    )


def rows_from(
    paths: Iterable[str | Path],
    filters: Mapping[str, Any] | None = None,
    *,
    with_trace: bool = False,
) -> list[dict[str, Any]]:
    """Rows of several databases, each tagged with ``db`` (its file name) for grouping."""
    out: list[dict[str, Any]] = []
    for path in paths:
        with closing(Store(path, readonly=True)) as store:
            for row in store.rows(filters, with_trace=with_trace):
                row["db"] = str(path)
                out.append(row)
    return out


def comparable(row: Mapping[str, Any]) -> dict[str, Any]:
    """A row without what legitimately differs between identical runs: ids and timings.

    Used to check that executors and resumed sweeps give the same results.
    """
    out = {k: v for k, v in row.items() if k not in (*TIMING_COLUMNS, "id", "db")}
    trace = out.get("trace")
    if isinstance(trace, bytes):
        trace = decode_trace(trace)
    if isinstance(trace, dict):
        out["trace"] = _strip_timings(trace)
    return out


def _strip_timings(value: Any) -> Any:
    if isinstance(value, dict):
        return {
            k: _strip_timings(v) for k, v in value.items() if k not in ("seconds", "wall_seconds")
        }
    if isinstance(value, list):
        return [_strip_timings(v) for v in value]
    return value

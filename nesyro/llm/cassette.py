"""Record and replay LLM requests in SQLite, so an episode run against a real endpoint can be
rerun anywhere with no endpoint, no key and no network, and give the same trace.

A request is keyed by a canonical hash: SHA-256 of its JSON with sorted keys and no
whitespace, over the API kind (``chat`` / ``completions``), the model and every parameter
that changes the answer (messages or prompt, max_tokens, temperature, echo, logprobs, ...).
Transport settings (base URL, key, timeout, retries) are not part of it: a cassette recorded
on a local server replays without one. The n-th identical request of a session gets the n-th
recorded answer (or the last one if fewer were recorded), so sampling at temperature > 0 also
replays faithfully.

A replay that meets a request it has no answer for fails with :class:`CassetteMiss`, one line
naming the cassette and what to do — never by silently calling out to an endpoint.
"""

from __future__ import annotations

import hashlib
import json
import re
import sqlite3
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

__all__ = ["Cassette", "CassetteMiss", "Recorded", "canonical_json", "request_key"]

Mode = Literal["record", "replay"]
SCHEMA = 1

_CREATE = """
CREATE TABLE IF NOT EXISTS interactions (
    key TEXT NOT NULL,
    seq INTEGER NOT NULL,
    kind TEXT NOT NULL,
    model TEXT NOT NULL,
    request TEXT NOT NULL,
    response TEXT NOT NULL,
    seconds REAL NOT NULL,
    created REAL NOT NULL,
    PRIMARY KEY (key, seq)
);
CREATE TABLE IF NOT EXISTS meta (name TEXT PRIMARY KEY, value TEXT NOT NULL);
"""


class CassetteMiss(RuntimeError):
    """A replayed request was never recorded. Deliberately not a WriterError: a pipeline
    must stop with this error, not treat it as a bad answer and carry on."""


_LONE_SURROGATE = re.compile("[\ud800-\udfff]")


def canonical_json(value: Any) -> str:
    """JSON with sorted keys, no whitespace and unescaped unicode: equal requests, equal text.
    A lone surrogate (not encodable as UTF-8, so neither hashable nor storable) is written as
    its ``\\uXXXX`` escape; every other text, and so every recorded key, is unchanged."""
    text = json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return _LONE_SURROGATE.sub(lambda m: f"\\u{ord(m.group()):04x}", text)


def request_key(kind: str, model: str, params: Mapping[str, Any]) -> str:
    """The hash a request is stored under (``params`` without model)."""
    body = {"kind": kind, "model": model, "params": dict(params)}
    return hashlib.sha256(canonical_json(body).encode("utf-8")).hexdigest()


@dataclass(frozen=True)
class Recorded:
    """One stored answer: the endpoint's JSON body and the seconds the call took."""

    response: dict[str, Any]
    seconds: float
    key: str


class Cassette:
    """An SQLite file of request/response pairs, opened for ``record`` or ``replay``.

    Recording appends (an existing cassette keeps its entries; re-recording a request adds
    a later occurrence). Safe to share between a writer and a scorer in one process.
    """

    def __init__(self, path: str | Path, mode: Mode = "replay") -> None:
        if mode not in ("record", "replay"):
            raise ValueError(f"cassette mode must be 'record' or 'replay', got {mode!r}")
        self.path = Path(path)
        self.mode: Mode = mode
        if mode == "replay" and not self.path.is_file():
            raise CassetteMiss(
                f"cassette {self.path} does not exist; record it first with --record {self.path}"
            )
        if mode == "record":
            self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        try:
            self._db = sqlite3.connect(str(self.path), check_same_thread=False)
            self._db.executescript(_CREATE)
            self._db.execute(
                "INSERT OR IGNORE INTO meta (name, value) VALUES ('schema', ?)", (str(SCHEMA),)
            )
            self._db.commit()
        except sqlite3.DatabaseError as e:
            raise CassetteMiss(f"cannot open cassette {self.path}: {e}") from None
        self._seen: dict[str, int] = {}
        self.hits = 0
        self.recorded = 0

    @property
    def replaying(self) -> bool:
        return self.mode == "replay"

    def __len__(self) -> int:
        with self._lock:
            return int(self._db.execute("SELECT COUNT(*) FROM interactions").fetchone()[0])

    def _next_seq(self, key: str) -> int:
        n = self._seen.get(key, 0)
        self._seen[key] = n + 1
        return n

    def lookup(self, kind: str, model: str, params: Mapping[str, Any]) -> Recorded:
        """The recorded answer to this request; :class:`CassetteMiss` if there is none."""
        key = request_key(kind, model, params)
        with self._lock:
            n = self._next_seq(key)
            row = self._db.execute(
                "SELECT response, seconds FROM interactions WHERE key = ? AND seq <= ? "
                "ORDER BY seq DESC LIMIT 1",
                (key, n),
            ).fetchone()
        if row is None:
            raise CassetteMiss(
                f"cassette {self.path} has no answer for this {kind} request to model "
                f"{model!r} (key {key[:12]}): the prompts or settings differ from the recording; "
                f"re-record with --record {self.path} against an endpoint"
            )
        self.hits += 1
        return Recorded(json.loads(row[0]), float(row[1]), key)

    def store(
        self,
        kind: str,
        model: str,
        params: Mapping[str, Any],
        response: Mapping[str, Any],
        seconds: float,
    ) -> str:
        """Keep one answer; returns its key."""
        if self.mode != "record":
            raise RuntimeError(f"cassette {self.path} is open for replay, not recording")
        key = request_key(kind, model, params)
        request = canonical_json({"kind": kind, "model": model, "params": dict(params)})
        with self._lock:
            n = self._next_seq(key)
            self._db.execute(
                "INSERT OR REPLACE INTO interactions "
                "(key, seq, kind, model, request, response, seconds, created) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                (key, n, kind, model, request, canonical_json(response), seconds, time.time()),
            )
            self._db.commit()
        self.recorded += 1
        return key

    def entries(self) -> list[dict[str, Any]]:
        """Every stored request and answer, oldest first (for inspection and tests)."""
        with self._lock:
            rows = self._db.execute(
                "SELECT key, seq, kind, model, request, response, seconds FROM interactions "
                "ORDER BY rowid"
            ).fetchall()
        return [
            {
                "key": k,
                "seq": s,
                "kind": kind,
                "model": m,
                "request": json.loads(req),
                "response": json.loads(resp),
                "seconds": secs,
            }
            for k, s, kind, m, req, resp, secs in rows
        ]

    def rewind(self) -> None:
        """Forget how often each request was seen (a new session over the same file)."""
        with self._lock:
            self._seen.clear()

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def __enter__(self) -> Cassette:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Cassette({str(self.path)!r}, mode={self.mode!r})"

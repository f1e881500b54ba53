"""The fuzzer's chat endpoint: a real HTTP server on 127.0.0.1 that speaks the OpenAI API
(``/v1/chat/completions``, ``/v1/completions``) and answers every request with a hostile reply
from :mod:`nesyro.bench.fuzz.answers`. The writer under test reaches it through the real
``openai`` client, so every byte crosses the boundary a remote endpoint would."""

from __future__ import annotations

import json
import random
import threading
from collections import Counter
from collections.abc import Sequence
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

from nesyro.bench.fuzz.answers import Honest, Reply, hostile_chat, hostile_completion

__all__ = ["FuzzServer"]

_MAX_REQUEST = 50_000_000


class FuzzServer:
    """Hostile OpenAI-compatible endpoint (chat answers of ``kinds`` only, if given).
    ``reset(seed, canary)`` starts a case: its replies
    are drawn from ``random.Random(seed)``; ``honest`` is the answer the current write would
    get from an honest writer (set by the fuzzer's tap around the writer)."""

    def __init__(self, kinds: Sequence[str] = ()) -> None:
        self.answer_kinds = tuple(kinds)  # empty: every kind
        self.rng = random.Random(0)
        self.canary = "/nonexistent/canary"
        self.honest: Honest | None = None
        self.kinds: Counter[str] = Counter()
        self.lock = threading.Lock()
        self._httpd: ThreadingHTTPServer | None = None
        self._thread: threading.Thread | None = None

    @property
    def base_url(self) -> str:
        assert self._httpd is not None, "start() the server first"
        host, port = self._httpd.server_address[:2]
        return f"http://{host}:{port}/v1"

    def reset(self, seed: int, canary: str) -> None:
        with self.lock:
            self.rng = random.Random(seed)
            self.canary = canary
            self.honest = None
            self.kinds = Counter()

    def reply(self, path: str, body: Any) -> Reply:
        with self.lock:
            if path.rstrip("/").endswith("/completions") and "chat" not in path:
                prompt = body.get("prompt") if isinstance(body, dict) else None
                reply = hostile_completion(self.rng, prompt)
            else:
                reply = hostile_chat(self.rng, self.honest, self.canary, self.answer_kinds)
            self.kinds[reply.kind] += 1
            return reply

    def start(self) -> FuzzServer:
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, format: str, *args: Any) -> None:
                return None

            def do_POST(self) -> None:
                length = min(int(self.headers.get("Content-Length", "0") or 0), _MAX_REQUEST)
                raw = self.rfile.read(length) if length else b""
                try:
                    body = json.loads(raw) if raw else None
                except ValueError:
                    body = None
                reply = server.reply(self.path, body)
                if reply.wire is not None:
                    self.close_connection = True
                    self.wfile.write(reply.wire)
                    return
                if reply.raw is not None:
                    data = reply.raw
                else:
                    data = json.dumps(reply.body).encode("utf-8", "surrogatepass")
                self.send_response(reply.status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                for k, v in reply.headers.items():
                    self.send_header(k, v)
                self.end_headers()
                self.wfile.write(data)

            def do_GET(self) -> None:
                data = b'{"object": "list", "data": [{"id": "fuzz", "object": "model"}]}'
                self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._httpd.daemon_threads = True
        self._thread = threading.Thread(target=self._httpd.serve_forever, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        if self._httpd is not None:
            self._httpd.shutdown()
            self._httpd.server_close()
            self._httpd = None

"""A scripted OpenAI-compatible endpoint for fault tests: 429, 5xx, timeouts, malformed
bodies, over real HTTP on 127.0.0.1 (the openai client cannot tell it from a server).

Test code only: it lives beside the tests (importable as ``stub_server`` from ``tests/llm``).
"""

from __future__ import annotations

import contextlib
import json
import socket
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

from nesyro.llm.local.server import usage_body

__all__ = [
    "Responder",
    "StubOpenAIServer",
    "StubReply",
    "StubRequest",
    "chat_reply",
    "closed_port",
    "error_reply",
]


@dataclass(frozen=True)
class StubReply:
    """What the stub answers: a JSON body (or raw bytes), a status, headers, a delay first."""

    json: Any = None
    status: int = 200
    headers: Mapping[str, str] = field(default_factory=dict)
    delay_s: float = 0.0
    raw: bytes | None = None


@dataclass(frozen=True)
class StubRequest:
    path: str
    body: Any
    headers: Mapping[str, str]


Responder = Callable[[StubRequest], StubReply]


class StubOpenAIServer:
    """An in-process HTTP endpoint on 127.0.0.1 that answers as ``responder`` says, and keeps
    every request (real sockets, real HTTP: the openai client cannot tell it from a server)."""

    def __init__(self, responder: Responder) -> None:
        self.responder = responder
        self.requests: list[StubRequest] = []
        self._httpd: ThreadingHTTPServer | None = None
        self._thread: threading.Thread | None = None
        self.base_url = ""

    def start(self) -> StubOpenAIServer:
        stub = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, format: str, *args: Any) -> None:
                pass

            def _handle(self) -> None:
                length = int(self.headers.get("Content-Length", "0"))
                raw = self.rfile.read(length) if length else b""
                try:
                    body = json.loads(raw) if raw else None
                except json.JSONDecodeError:
                    body = raw.decode("utf-8", errors="replace")
                req = StubRequest(self.path, body, dict(self.headers.items()))
                stub.requests.append(req)
                reply = stub.responder(req)
                if reply.delay_s:
                    time.sleep(reply.delay_s)
                data = reply.raw if reply.raw is not None else json.dumps(reply.json).encode()
                try:
                    self.send_response(reply.status)
                    self.send_header("Content-Type", "application/json")
                    for k, v in reply.headers.items():
                        self.send_header(k, v)
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up (a timeout test)

            do_GET = _handle
            do_POST = _handle

        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._httpd.daemon_threads = True
        self.base_url = f"http://127.0.0.1:{self._httpd.server_address[1]}/v1"
        httpd = self._httpd
        self._thread = threading.Thread(
            target=lambda: httpd.serve_forever(poll_interval=0.05), daemon=True
        )
        self._thread.start()
        return self

    def stop(self) -> None:
        if self._httpd is not None:
            self._httpd.shutdown()
            self._httpd.server_close()
            self._httpd = None
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None

    def __enter__(self) -> StubOpenAIServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def chat_reply(text: str, prompt_tokens: int = 10, completion_tokens: int = 5) -> StubReply:
    """A chat.completion body with ``text`` as the answer."""
    return StubReply(
        {
            "id": "chatcmpl-stub",
            "object": "chat.completion",
            "created": 0,
            "model": "stub",
            "choices": [
                {
                    "index": 0,
                    "message": {"role": "assistant", "content": text},
                    "finish_reason": "stop",
                }
            ],
            "usage": usage_body(prompt_tokens, completion_tokens),
        }
    )


def error_reply(status: int, message: str, headers: Mapping[str, str] | None = None) -> StubReply:
    return StubReply(
        {"error": {"message": message, "type": "error", "code": None}}, status, headers or {}
    )


def closed_port() -> int:
    """A loopback port with nothing listening (bound once, then released)."""
    with contextlib.closing(socket.socket(socket.AF_INET, socket.SOCK_STREAM)) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])

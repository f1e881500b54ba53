"""The OpenAI-compatible HTTP server over a :class:`~nesyro.llm.local.engine.LlamaEngine`.

* ``POST /v1/chat/completions`` and ``POST /v1/completions``, greedy decoding (temperature is
  accepted and ignored: results are deterministic), ``max_tokens`` always bounded;
* ``/v1/completions`` with ``echo=true`` and ``logprobs=k`` returns the prompt tokens'
  log-probabilities in the OpenAI legacy format; ``prompt_logprobs=k`` (vLLM's extra parameter)
  returns them in vLLM's format; ``echo_logprobs_from=<char offset>`` (a nesyro extension) asks
  only for the tokens from that offset on;
* ``GET /v1/models`` and ``GET /health``; unknown models answer 404, a wrong key 401.

Run it with ``python -m nesyro.llm.local``; once the socket listens it prints
:data:`READY_PREFIX` and the base URL, which is how :mod:`nesyro.llm.local.launch` finds it.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

from nesyro.llm.local.engine import CHAT_STOPS, LlamaEngine, render_chat

__all__ = ["READY_PREFIX", "RequestError", "ServerConfig", "main", "serve", "usage_body"]

READY_PREFIX = "nesyro local server: listening on "
DEFAULT_COMPLETION_TOKENS = 16  # OpenAI's default for /v1/completions
DEFAULT_CHAT_TOKENS = 256


class RequestError(Exception):
    """A request the server answers with an OpenAI-style error body and this HTTP status."""

    def __init__(self, status: int, message: str, code: str = "invalid_request_error") -> None:
        super().__init__(message)
        self.status, self.message, self.code = status, message, code


@dataclass(frozen=True)
class ServerConfig:
    """What the server serves: the model name clients must send, the chat markup, the bearer
    key it requires (None: any), and the cap on ``max_tokens``."""

    model_name: str
    chat_format: str = "gemma"
    api_key: str | None = None
    max_tokens_cap: int = 1024
    verbose: bool = False


def _bounded_tokens(body: Mapping[str, Any], default: int, cap: int, allow_zero: bool) -> int:
    """``max_tokens`` (or ``max_completion_tokens``) bounded by the server's cap: a missing
    value means the default, never "until the context is full"."""
    raw = body.get("max_completion_tokens", body.get("max_tokens"))
    if raw is None:
        return min(default, cap)
    if not isinstance(raw, int) or isinstance(raw, bool) or raw < 0:
        raise RequestError(400, f"max_tokens must be a non-negative integer, got {raw!r}")
    if raw == 0 and not allow_zero:
        raise RequestError(400, "max_tokens must be at least 1 (0 is allowed only with echo)")
    return min(raw, cap)


def _stops(body: Mapping[str, Any]) -> list[str]:
    stop = body.get("stop")
    if stop is None:
        return []
    if isinstance(stop, str):
        return [stop]
    if isinstance(stop, list) and all(isinstance(s, str) for s in stop):
        return stop
    raise RequestError(400, "stop must be a string or a list of strings")


def usage_body(prompt: int, completion: int) -> dict[str, int]:
    """The ``usage`` object of an OpenAI response."""
    return {
        "prompt_tokens": prompt,
        "completion_tokens": completion,
        "total_tokens": prompt + completion,
    }


class _Handler(BaseHTTPRequestHandler):
    server_version = "nesyro-local/1"
    protocol_version = "HTTP/1.1"

    @property
    def app(self) -> _App:
        return self.server.app  # type: ignore[attr-defined]

    def log_message(self, format: str, *args: Any) -> None:
        if self.app.config.verbose:
            sys.stderr.write("local server: " + (format % args) + "\n")

    def _send(self, status: int, payload: Mapping[str, Any]) -> None:
        data = json.dumps(payload).encode("utf-8")
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def _error(self, e: RequestError) -> None:
        self._send(e.status, {"error": {"message": e.message, "type": e.code, "code": e.code}})

    def _authorised(self) -> bool:
        key = self.app.config.api_key
        if key is None:
            return True
        return self.headers.get("Authorization", "") == f"Bearer {key}"

    def do_GET(self) -> None:
        if self.path.rstrip("/") in ("/health", "/v1/health"):
            self._send(200, {"status": "ok"})
        elif self.path.rstrip("/") == "/v1/models":
            if not self._authorised():
                self._error(RequestError(401, "invalid API key", "invalid_api_key"))
                return
            name = self.app.config.model_name
            self._send(
                200,
                {"object": "list", "data": [{"id": name, "object": "model", "owned_by": "nesyro"}]},
            )
        else:
            self._error(RequestError(404, f"no route {self.path}", "not_found"))

    def do_POST(self) -> None:
        try:
            length = int(self.headers.get("Content-Length", "0"))
            raw = self.rfile.read(length) if length else b""
            if not self._authorised():
                raise RequestError(401, "invalid API key", "invalid_api_key")
            try:
                body = json.loads(raw or b"{}")
            except json.JSONDecodeError as e:
                raise RequestError(400, f"request body is not JSON: {e.msg}") from None
            if not isinstance(body, dict):
                raise RequestError(400, "request body must be a JSON object")
            path = self.path.rstrip("/")
            if path == "/v1/chat/completions":
                payload = self.app.chat(body)
            elif path == "/v1/completions":
                payload = self.app.completions(body)
            else:
                raise RequestError(404, f"no route {self.path}", "not_found")
            self._send(200, payload)
        except RequestError as e:
            self._error(e)
        except ValueError as e:
            self._error(RequestError(400, str(e)))
        except Exception as e:  # the server must answer, not die
            self._error(RequestError(500, f"{type(e).__name__}: {e}", "server_error"))


class _App:
    def __init__(self, engine: LlamaEngine, config: ServerConfig) -> None:
        self.engine = engine
        self.config = config

    def _check_model(self, body: Mapping[str, Any]) -> str:
        model = body.get("model")
        if model != self.config.model_name:
            raise RequestError(
                404,
                f"model {model!r} not found; this server serves {self.config.model_name!r}",
                "model_not_found",
            )
        if body.get("stream"):
            raise RequestError(400, "stream=true is not supported by this server")
        n = body.get("n", 1)
        if n != 1:
            raise RequestError(400, "only n=1 is supported (decoding is greedy)")
        return model

    def chat(self, body: Mapping[str, Any]) -> dict[str, Any]:
        model = self._check_model(body)
        messages = body.get("messages")
        if not isinstance(messages, list) or not messages:
            raise RequestError(400, "messages must be a non-empty list")
        prompt = render_chat(messages, self.config.chat_format)
        limit = _bounded_tokens(body, DEFAULT_CHAT_TOKENS, self.config.max_tokens_cap, False)
        stops = [*_stops(body), *CHAT_STOPS.get(self.config.chat_format, ())]
        gen = self.engine.generate(prompt, limit, stops)
        return {
            "id": f"chatcmpl-{uuid.uuid4().hex[:24]}",
            "object": "chat.completion",
            "created": int(time.time()),
            "model": model,
            "choices": [
                {
                    "index": 0,
                    "message": {"role": "assistant", "content": gen.text},
                    "logprobs": None,
                    "finish_reason": gen.finish_reason,
                }
            ],
            "usage": usage_body(gen.prompt_tokens, gen.completion_tokens),
        }

    def completions(self, body: Mapping[str, Any]) -> dict[str, Any]:
        model = self._check_model(body)
        prompt = body.get("prompt")
        if isinstance(prompt, list) and len(prompt) == 1 and isinstance(prompt[0], str):
            prompt = prompt[0]
        if not isinstance(prompt, str) or not prompt:
            raise RequestError(400, "prompt must be a non-empty string")
        echo = bool(body.get("echo", False))
        logprobs = body.get("logprobs")
        prompt_lp = body.get("prompt_logprobs")
        for name, v in (("logprobs", logprobs), ("prompt_logprobs", prompt_lp)):
            bad = not isinstance(v, int) or isinstance(v, bool) or not 0 <= v <= 20
            if v is not None and bad:
                raise RequestError(400, f"{name} must be an integer in 0..20")
        from_char = body.get("echo_logprobs_from", 0)
        if not isinstance(from_char, int) or from_char < 0:
            raise RequestError(400, "echo_logprobs_from must be a non-negative character offset")
        limit = _bounded_tokens(
            body,
            DEFAULT_COMPLETION_TOKENS,
            self.config.max_tokens_cap,
            allow_zero=echo or prompt_lp is not None,
        )
        choice: dict[str, Any] = {"index": 0, "logprobs": None}
        wants_scores = (echo and logprobs is not None) or prompt_lp is not None
        if not wants_scores:
            gen = self.engine.generate(prompt, limit, _stops(body))
            text = (prompt + gen.text) if echo else gen.text
            choice.update(text=text, finish_reason=gen.finish_reason)
            return self._completion(model, choice, gen.prompt_tokens, gen.completion_tokens)
        scores = self.engine.score_prompt(
            prompt,
            from_char=from_char,
            top=max(logprobs or 0, prompt_lp or 0),
            ranks=prompt_lp is not None,
        )
        n_prompt = len(scores.token_ids) + (1 if self.engine.adds_bos else 0)
        gen_text, gen_lp, n_gen = "", [], 0
        if limit >= 1:
            if limit == 1 and scores.next_logits is not None:
                _tok, gen_text, lp = self.engine.greedy_after(scores.next_logits)
                gen_lp, n_gen = [(gen_text, lp)], 1
            else:
                gen = self.engine.generate(prompt, limit, _stops(body))
                gen_text, n_gen = gen.text, gen.completion_tokens
        text = gen_text
        if echo:
            text = prompt + gen_text
        if echo and logprobs is not None:
            toks = list(scores.tokens)
            offs = list(scores.offsets)
            lps: list[float | None] = list(scores.logprobs)
            tops: list[dict[str, float] | None] = (
                list(scores.top) if logprobs > 0 else [None if x is None else {} for x in lps]
            )
            for t, lp in gen_lp:
                offs.append(len(prompt))
                toks.append(t)
                lps.append(lp)
                tops.append({t: lp} if logprobs > 0 else {})
            choice["logprobs"] = {
                "tokens": toks,
                "text_offset": offs,
                "token_logprobs": lps,
                "top_logprobs": tops,
            }
        if prompt_lp is not None:
            entries: list[dict[str, dict[str, Any]] | None] = [None] if self.engine.adds_bos else []
            for tid, t, lp, rank in zip(
                scores.token_ids, scores.tokens, scores.logprobs, scores.ranks, strict=True
            ):
                entries.append(
                    None
                    if lp is None
                    else {str(tid): {"logprob": lp, "rank": rank, "decoded_token": t}}
                )
            if not self.engine.adds_bos and entries:
                entries[0] = None
            choice["prompt_logprobs"] = entries
        choice.update(text=text, finish_reason="length")
        return self._completion(model, choice, n_prompt, n_gen)

    @staticmethod
    def _completion(
        model: str, choice: dict[str, Any], prompt_tokens: int, completion_tokens: int
    ) -> dict[str, Any]:
        return {
            "id": f"cmpl-{uuid.uuid4().hex[:24]}",
            "object": "text_completion",
            "created": int(time.time()),
            "model": model,
            "choices": [choice],
            "usage": usage_body(prompt_tokens, completion_tokens),
        }


def serve(
    engine: LlamaEngine,
    config: ServerConfig,
    host: str = "127.0.0.1",
    port: int = 0,
    on_ready: Callable[[str], None] | None = None,
) -> None:
    """Serve until SIGTERM/SIGINT; ``on_ready`` gets the base URL once the socket listens."""
    httpd = ThreadingHTTPServer((host, port), _Handler)
    httpd.daemon_threads = True
    httpd.app = _App(engine, config)  # type: ignore[attr-defined]
    base_url = f"http://{host}:{httpd.server_address[1]}/v1"

    def stop(*_: object) -> None:
        threading.Thread(target=httpd.shutdown, daemon=True).start()

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, stop)
        signal.signal(signal.SIGINT, stop)
    if on_ready:
        on_ready(base_url)
    try:
        httpd.serve_forever(poll_interval=0.2)
    finally:
        httpd.server_close()


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m nesyro.llm.local",
        description="OpenAI-compatible server on a GGUF model (default: the embedded Gemma 3 "
        "270M), greedy decoding, prompt log-probabilities for CSC scoring.",
    )
    parser.add_argument("--model", help="GGUF file (default: the embedded Gemma 3 270M)")
    parser.add_argument("--model-name", help="name clients must send (default: the file stem)")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=0, help="0 = a free port (printed)")
    parser.add_argument("--n-ctx", type=int, default=4096)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--api-key", default=None, help="require this bearer key")
    parser.add_argument("--max-tokens-cap", type=int, default=1024)
    parser.add_argument("--chat-format", default="gemma", choices=sorted(CHAT_STOPS))
    parser.add_argument("--verbose", action="store_true")
    args = parser.parse_args(argv)
    from nesyro.llm.scoring import ScorerUnavailable

    try:
        engine = LlamaEngine(args.model, n_ctx=args.n_ctx, n_threads=args.threads)
    except (ScorerUnavailable, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    name = args.model_name or Path(engine.model_path).stem
    config = ServerConfig(name, args.chat_format, args.api_key, args.max_tokens_cap, args.verbose)

    def ready(url: str) -> None:
        print(f"{READY_PREFIX}{url} (model {name})", flush=True)

    try:
        serve(engine, config, args.host, args.port, ready)
    finally:
        engine.close()

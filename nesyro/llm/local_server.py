"""A minimal OpenAI-compatible HTTP server on the embedded llama.cpp model, and launchers.

Why this exists: ``python -m llama_cpp.server`` (llama-cpp-python 0.3.36) dies with SIGSEGV on
its first decode on VMs that advertise Intel AMX without really enabling it, and neither the
server nor ``llama_cpp.Llama`` exposes ``use_extra_bufts`` or an environment variable to turn the
AMX / repacking buffer types off (ggml-cpu reads none; see ``docs/llm.md``). With the switch
patched in, the stock server runs, but its echo + logprobs path sorts the 262k-entry vocabulary
in Python for every prompt token (70 s for a 185-token prompt here) and keeps n_ctx x 262k
logits (2 GiB at n_ctx 2048). So this module serves the model itself, loaded exactly as the
CSC scorer loads it (:class:`~nesyro.llm.llamacpp_scorer.LlamaCppScorer`, extra buffer types
off):

* ``POST /v1/chat/completions`` and ``POST /v1/completions``, greedy decoding (temperature is
  accepted and ignored: results are deterministic), ``max_tokens`` always bounded;
* ``/v1/completions`` with ``echo=true`` and ``logprobs=k`` returns the prompt tokens'
  log-probabilities in the OpenAI legacy format; ``prompt_logprobs=k`` (vLLM's extra parameter)
  returns them in vLLM's format; ``echo_logprobs_from=<char offset>`` (a nesyro extension) asks
  only for the tokens from that offset on, which is what CSC scoring needs and avoids computing
  the 262k-wide output layer for every token of a long prompt;
* the KV cache and the per-token log-probabilities of the last request are reused, so requests
  that share a prompt prefix (every Code Generator Prompt of an episode starts with the same
  domain PDDL) only evaluate the new tail;
* ``GET /v1/models`` and ``GET /health``; unknown models answer 404, a wrong key 401.

:class:`LocalServer` starts it in a child process on a free loopback port and stops it by PID;
:class:`StubOpenAIServer` is a scripted in-process endpoint for fault tests (429, 5xx, timeouts,
malformed bodies) over real HTTP.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import json
import os
import select
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import numpy as np

from nesyro.llm.llamacpp_scorer import LlamaCppScorer, _common_prefix_len, _token_logprobs

__all__ = [
    "LlamaEngine",
    "LocalServer",
    "StubOpenAIServer",
    "StubReply",
    "closed_port",
    "main",
    "render_chat",
]

READY_PREFIX = "nesyro local server: listening on "
DEFAULT_COMPLETION_TOKENS = 16  # OpenAI's default for /v1/completions
DEFAULT_CHAT_TOKENS = 256
_OUTPUT_CHUNK = 64  # rows of 262k logits per decode when every row is wanted (64 MiB)


# -- chat templates ------------------------------------------------------------------------
def _content(message: Mapping[str, Any]) -> str:
    """Message content as text (OpenAI allows a list of typed parts)."""
    content = message.get("content")
    if content is None:
        return ""
    if isinstance(content, str):
        return content
    if isinstance(content, list):
        texts = [p.get("text", "") for p in content if isinstance(p, dict)]
        return "".join(str(t) for t in texts)
    raise ValueError("message content must be a string or a list of text parts")


def render_chat(messages: Sequence[Mapping[str, Any]], chat_format: str = "gemma") -> str:
    """Messages as the model's chat markup, ending where the assistant's turn begins.

    ``gemma`` has no system role: system text is put in front of the next user turn, as
    Gemma's own template does.
    """
    if not messages:
        raise ValueError("messages must not be empty")
    roles = {"system", "user", "assistant", "developer"}
    for m in messages:
        if not isinstance(m, Mapping) or m.get("role") not in roles:
            raise ValueError(f"each message needs a role in {sorted(roles)}")
    if chat_format == "gemma":
        parts = ["<bos>"]
        system: list[str] = []
        for m in messages:
            role, text = m["role"], _content(m)
            if role in ("system", "developer"):
                system.append(text)
                continue
            if role == "user" and system:
                text = "\n\n".join([*system, text])
                system = []
            turn = "model" if role == "assistant" else "user"
            parts.append(f"<start_of_turn>{turn}\n{text}<end_of_turn>\n")
        if system:
            parts.append("<start_of_turn>user\n" + "\n\n".join(system) + "<end_of_turn>\n")
        parts.append("<start_of_turn>model\n")
        return "".join(parts)
    if chat_format == "chatml":
        body = "".join(f"<|im_start|>{m['role']}\n{_content(m)}<|im_end|>\n" for m in messages)
        return body + "<|im_start|>assistant\n"
    if chat_format == "plain":
        body = "".join(f"{m['role']}: {_content(m)}\n\n" for m in messages)
        return body + "assistant: "
    raise ValueError(f"unknown chat format {chat_format!r}; use gemma, chatml or plain")


CHAT_STOPS = {"gemma": ("<end_of_turn>",), "chatml": ("<|im_end|>",), "plain": ("\nuser:",)}


# -- the engine ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Generation:
    text: str
    prompt_tokens: int
    completion_tokens: int
    finish_reason: str  # "stop" | "length"


@dataclass(frozen=True)
class PromptScores:
    """Per prompt token (BOS excluded): text, character offset, log-probability (None where
    not asked for or undefined), top alternatives and rank (when asked for)."""

    token_ids: tuple[int, ...]
    tokens: tuple[str, ...]
    offsets: tuple[int, ...]
    logprobs: tuple[float | None, ...]
    top: tuple[dict[str, float] | None, ...]
    ranks: tuple[int | None, ...]
    next_logits: np.ndarray | None


class LlamaEngine(LlamaCppScorer):
    """The CSC scorer's llama.cpp model (same loading, extra buffer types off) plus greedy
    generation and prompt log-probabilities. Calls are serialised by the scorer's lock."""

    def __init__(
        self,
        model_path: str | None = None,
        n_ctx: int = 4096,
        n_threads: int | None = None,
        *,
        use_extra_buffers: bool = False,
    ) -> None:
        super().__init__(model_path, n_ctx, n_threads, use_extra_buffers=use_extra_buffers)
        # Per-token log-probabilities of the last echoed prompt: lp[i] = log p(tok[i] | tok[:i]).
        self._lp_tokens: list[int] = []
        self._lp_values: list[float | None] = []
        self._stop_ids = {
            t
            for text in ("<end_of_turn>", "<|im_end|>", "<eos>")
            for t in [self._single_special(text)]
            if t is not None
        }

    # -- tokens ----------------------------------------------------------------------------
    def prompt_tokens(self, text: str) -> list[int]:
        """Tokens of a prompt: BOS once if the model wants it, special markup parsed."""
        return self._tokenize_prefix(text)

    def _single_special(self, text: str) -> int | None:
        toks = self._tokenize(text, add_special=False, parse_special=True)
        return toks[0] if len(toks) == 1 else None

    def piece_bytes(self, token: int, special: bool = False) -> bytes:
        buf = ctypes.create_string_buffer(64)
        n = self._lib.llama_token_to_piece(self._vocab, token, buf, len(buf), 0, special)
        if n < 0:
            buf = ctypes.create_string_buffer(-n)
            n = self._lib.llama_token_to_piece(self._vocab, token, buf, len(buf), 0, special)
        return buf.raw[: max(n, 0)]

    def _is_stop(self, token: int) -> bool:
        return token in self._stop_ids or bool(self._lib.llama_vocab_is_eog(self._vocab, token))

    # -- decoding --------------------------------------------------------------------------
    def _decode_stream(
        self,
        tokens: Sequence[int],
        output_from: int,
        on_rows: Callable[[int, np.ndarray], None],
    ) -> None:
        """Append ``tokens`` to the KV cache; call ``on_rows(first_position, rows)`` for the
        logits of positions >= output_from, chunk by chunk, without keeping them."""
        lib, batch = self._lib, self._batch
        start = 0
        while start < len(tokens):
            base = len(self._kv_tokens)
            # Chunks without outputs are as big as the batch; those with outputs hold at most
            # _OUTPUT_CHUNK of them (each output row is 262k floats).
            size = min(self._n_batch, max(output_from - base, 0) + _OUTPUT_CHUNK)
            chunk = tokens[start : start + size]
            n_out = 0
            first_out: int | None = None
            for i, tok in enumerate(chunk):
                pos = base + i
                batch.token[i] = tok
                batch.pos[i] = pos
                batch.n_seq_id[i] = 1
                batch.seq_id[i][0] = 0
                want = pos >= output_from
                batch.logits[i] = want
                if want and first_out is None:
                    first_out = pos
                n_out += want
            batch.n_tokens = len(chunk)
            rc = lib.llama_decode(self._ctx, batch)
            if rc != 0:
                raise RuntimeError(f"llama_decode failed with code {rc}")
            self._kv_tokens.extend(chunk)
            self.evaluated_tokens += len(chunk)
            if n_out and first_out is not None:
                ptr = lib.llama_get_logits(self._ctx)
                if not ptr:
                    raise RuntimeError("llama.cpp returned no logits")
                on_rows(first_out, np.ctypeslib.as_array(ptr, shape=(n_out, self._n_vocab)))
            start += len(chunk)

    def _prepare(self, tokens: Sequence[int], first_row: int) -> None:
        """Keep the cached KV prefix shared with ``tokens`` but re-evaluate from ``first_row``."""
        keep = min(_common_prefix_len(self._kv_tokens, tokens), first_row)
        # The scorer's own cached prefix logits stay valid only if nothing changes under them.
        self._prefix_tokens = ()
        self._prefix_logits = None
        self._truncate_kv(keep)

    def generate(
        self,
        prompt: str,
        max_tokens: int,
        stop: Sequence[str] = (),
    ) -> Generation:
        """Greedy continuation of ``prompt``: at most ``max_tokens`` tokens, stopping at an
        end-of-generation token, a stop string, or a full context."""
        tokens = self.prompt_tokens(prompt)
        if len(tokens) >= self.n_ctx:
            raise ValueError(
                f"the prompt has {len(tokens)} tokens; the context window is {self.n_ctx}"
            )
        with self._lock:
            try:
                return self._generate(tokens, max_tokens, stop)
            except BaseException:
                self._reset_cache()
                self._lp_tokens, self._lp_values = [], []
                raise

    def _generate(self, tokens: list[int], max_tokens: int, stop: Sequence[str]) -> Generation:
        self._prepare(tokens, len(tokens) - 1)
        rows: list[np.ndarray] = []
        self._decode_stream(
            tokens[len(self._kv_tokens) :], len(tokens) - 1, lambda _p, r: rows.append(r[-1].copy())
        )
        row = rows[-1]
        out = bytearray()
        n, finish, cut = 0, "length", None
        while n < max_tokens:
            tok = int(np.argmax(row))
            if self._is_stop(tok):
                finish = "stop"
                break
            n += 1
            out += self.piece_bytes(tok)
            if stop:
                text = out.decode("utf-8", errors="ignore")
                hit = min((i for s in stop if s and (i := text.find(s)) >= 0), default=-1)
                if hit >= 0:
                    cut, finish = text[:hit], "stop"
                    break
            if n >= max_tokens or len(self._kv_tokens) + 1 >= self.n_ctx:
                break
            rows.clear()
            self._decode_stream([tok], len(self._kv_tokens), lambda _p, r: rows.append(r[0].copy()))
            row = rows[-1]
        text = cut if cut is not None else out.decode("utf-8", errors="replace")
        return Generation(text, len(tokens), n, finish)

    def score_prompt(
        self, prompt: str, *, from_char: int = 0, top: int = 0, ranks: bool = False
    ) -> PromptScores:
        """Log-probabilities of the prompt's own tokens (those ending after ``from_char``).

        ``top`` > 0 also returns the ``top`` most likely alternatives per position. The
        log-probabilities of the last prompt are cached per token, so a request that shares a
        prefix with it computes only the new positions.
        """
        tokens = self.prompt_tokens(prompt)
        if len(tokens) > self.n_ctx:
            raise ValueError(
                f"the prompt has {len(tokens)} tokens; the context window is {self.n_ctx}"
            )
        with self._lock:
            try:
                return self._score_prompt(tokens, from_char, top, ranks)
            except BaseException:
                self._reset_cache()
                self._lp_tokens, self._lp_values = [], []
                raise

    def _score_prompt(
        self, tokens: list[int], from_char: int, top: int, ranks: bool
    ) -> PromptScores:
        skip = 1 if self._bos is not None and tokens[0] == self._bos else 0
        pieces = [self.piece_bytes(t) for t in tokens[skip:]]
        offsets: list[int] = []
        acc = bytearray()
        for p in pieces:
            offsets.append(len(acc.decode("utf-8", errors="ignore")))
            acc += p
        texts = [p.decode("utf-8", errors="replace") for p in pieces]
        # Token index (in ``tokens``) from which log-probabilities are wanted.
        start = len(tokens)
        for i, (off, t) in enumerate(zip(offsets, texts, strict=True)):
            if off + len(t) > from_char:
                start = i + skip
                break
        start = max(start, 1)
        n = len(tokens)
        valid = _common_prefix_len(self._lp_tokens, tokens)
        values: list[float | None] = [None] * n
        for i in range(min(valid, len(self._lp_values))):
            values[i] = self._lp_values[i]
        need_extra = top > 0 or ranks
        first_missing = next((i for i in range(start, n) if need_extra or values[i] is None), None)
        first_row = (first_missing - 1) if first_missing is not None else n - 1
        self._prepare(tokens, first_row)
        top_alts: list[dict[str, float] | None] = [None] * n
        rank_of: list[int | None] = [None] * n
        last_row: list[np.ndarray] = []

        def on_rows(pos0: int, rows: np.ndarray) -> None:
            positions = range(pos0, pos0 + len(rows))
            targets = [tokens[p + 1] for p in positions if p + 1 < n]
            if targets:
                lps = _token_logprobs(rows[: len(targets)], targets)
                for p, lp in zip(positions, lps, strict=False):
                    values[p + 1] = lp
                if need_extra:
                    for k, p in enumerate(positions):
                        if p + 1 >= n:
                            break
                        row = rows[k]
                        peak = float(row.max())
                        norm = peak + float(np.log(np.exp(row - peak).sum(dtype=np.float64)))
                        if top > 0:
                            idx = np.argpartition(row, -top)[-top:]
                            top_alts[p + 1] = {
                                self.piece_bytes(int(j)).decode("utf-8", errors="replace"): float(
                                    row[j]
                                )
                                - norm
                                for j in idx[np.argsort(-row[idx])]
                            }
                        if ranks:
                            rank_of[p + 1] = int((row > row[tokens[p + 1]]).sum()) + 1
            if pos0 + len(rows) >= n:
                last_row.append(rows[-1].copy())

        self._decode_stream(tokens[len(self._kv_tokens) :], first_row, on_rows)
        self._lp_tokens = list(tokens)
        self._lp_values = list(values)
        logprobs = tuple(values[i] if i >= start else None for i in range(skip, n))
        return PromptScores(
            token_ids=tuple(tokens[skip:]),
            tokens=tuple(texts),
            offsets=tuple(offsets),
            logprobs=logprobs,
            top=tuple(top_alts[skip:]),
            ranks=tuple(rank_of[skip:]),
            next_logits=last_row[-1] if last_row else None,
        )

    def greedy_after(self, logits: np.ndarray) -> tuple[int, str, float]:
        """The most likely next token after a scored prompt: id, text, log-probability."""
        tok = int(np.argmax(logits))
        peak = float(logits.max())
        lp = float(logits[tok]) - peak - float(np.log(np.exp(logits - peak).sum(dtype=np.float64)))
        return tok, self.piece_bytes(tok).decode("utf-8", errors="replace"), lp


# -- HTTP ----------------------------------------------------------------------------------
class RequestError(Exception):
    def __init__(self, status: int, message: str, code: str = "invalid_request_error") -> None:
        super().__init__(message)
        self.status, self.message, self.code = status, message, code


@dataclass
class ServerConfig:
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


def _usage(prompt: int, completion: int) -> dict[str, int]:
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
            "usage": _usage(gen.prompt_tokens, gen.completion_tokens),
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
        n_prompt = len(scores.token_ids) + (1 if self.engine._bos is not None else 0)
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
            entries: list[dict[str, dict[str, Any]] | None] = (
                [None] if self.engine._bos is not None else []
            )
            for tid, t, lp, rank in zip(
                scores.token_ids, scores.tokens, scores.logprobs, scores.ranks, strict=True
            ):
                entries.append(
                    None
                    if lp is None
                    else {str(tid): {"logprob": lp, "rank": rank, "decoded_token": t}}
                )
            if self.engine._bos is None and entries:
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
            "usage": _usage(prompt_tokens, completion_tokens),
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
        prog="python -m nesyro.llm.local_server",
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


# -- launching it ----------------------------------------------------------------------------
class LocalServer:
    """Run :func:`main` in a child process on a free loopback port; stop it by PID.

    ``with LocalServer() as srv: OpenAIWriter(srv.model_name, base_url=srv.base_url)``.
    """

    def __init__(
        self,
        model_path: str | None = None,
        *,
        model_name: str = "gemma-3-270m",
        n_ctx: int = 4096,
        threads: int | None = None,
        api_key: str | None = None,
        max_tokens_cap: int = 1024,
        startup_timeout_s: float = 120.0,
    ) -> None:
        self.model_path = model_path
        self.model_name = model_name
        self.n_ctx = n_ctx
        self.threads = threads
        self.api_key = api_key
        self.max_tokens_cap = max_tokens_cap
        self.startup_timeout_s = startup_timeout_s
        self.proc: subprocess.Popen[str] | None = None
        self.base_url = ""
        self._stderr: Any = None

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc else None

    def start(self) -> LocalServer:
        cmd = [
            sys.executable,
            "-m",
            "nesyro.llm.local_server",
            "--port",
            "0",
            "--model-name",
            self.model_name,
            "--n-ctx",
            str(self.n_ctx),
            "--max-tokens-cap",
            str(self.max_tokens_cap),
        ]
        if self.model_path:
            cmd += ["--model", str(self.model_path)]
        if self.threads:
            cmd += ["--threads", str(self.threads)]
        if self.api_key:
            cmd += ["--api-key", self.api_key]
        # kept open while the child runs: its stderr, for the error message if it dies
        self._stderr = tempfile.TemporaryFile(mode="w+", encoding="utf-8")  # noqa: SIM115
        self.proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=self._stderr, text=True, bufsize=1
        )
        deadline = time.monotonic() + self.startup_timeout_s
        assert self.proc.stdout is not None
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                self.stop()
                raise RuntimeError(f"local server did not start in {self.startup_timeout_s:g} s")
            ready, _, _ = select.select([self.proc.stdout], [], [], min(left, 0.5))
            if ready:
                line = self.proc.stdout.readline()
                if line.startswith(READY_PREFIX):
                    self.base_url = line[len(READY_PREFIX) :].split()[0]
                    return self
                if line:
                    continue
            if self.proc.poll() is not None:
                err = self.stderr_tail()
                self.stop()
                raise RuntimeError(
                    f"local server exited with code {self.proc.returncode}: {err or '(no output)'}"
                )

    def stderr_tail(self, n: int = 400) -> str:
        if self._stderr is None:
            return ""
        self._stderr.flush()
        self._stderr.seek(0)
        text = self._stderr.read()
        return " ".join(text.split())[-n:]

    def stop(self) -> None:
        """Terminate the child by its PID (SIGTERM, then SIGKILL after 10 s)."""
        proc, self.proc = self.proc, None
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
        if proc is not None and proc.stdout is not None:
            proc.stdout.close()
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None
        self.proc = proc if proc is not None and proc.returncode is None else None

    def __enter__(self) -> LocalServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


# -- a scripted endpoint for fault tests ---------------------------------------------------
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
            "usage": _usage(prompt_tokens, completion_tokens),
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


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    main()

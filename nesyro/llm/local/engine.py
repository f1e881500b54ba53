"""The in-process model that answers chat and completion requests: the CSC scorer's
llama.cpp model plus chat markup, greedy generation and prompt log-probabilities.

* the KV cache and the per-token log-probabilities of the last request are reused, so requests
  that share a prompt prefix (every Code Generator Prompt of an episode starts with the same
  domain PDDL) only evaluate the new tail;
* :meth:`LlamaEngine.score_prompt` computes log-probabilities only from a character offset on,
  which is what CSC scoring needs and avoids computing the 262k-wide output layer for every
  token of a long prompt.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from nesyro.llm.llamacpp_scorer import LlamaCppScorer, _common_prefix_len, _token_logprobs

__all__ = ["CHAT_STOPS", "Generation", "LlamaEngine", "PromptScores", "render_chat"]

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

    @property
    def adds_bos(self) -> bool:
        """Whether prompts start with a BOS token (it has no log-probability of its own)."""
        return self._bos is not None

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

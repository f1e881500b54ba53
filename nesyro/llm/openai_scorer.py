"""CSC scoring through an OpenAI-compatible server that returns prompt log-probabilities.

CSC needs log p(skill code | prompt) for text the model did *not* write. Only a completions
API that echoes prompt log-probabilities can give that:

* ``echo`` mode: ``/v1/completions`` with ``echo=true, logprobs=0, max_tokens=1`` (OpenAI's
  legacy format: ``tokens``, ``text_offset``, ``token_logprobs``) — vLLM, llama.cpp servers,
  :mod:`nesyro.llm.local`;
* ``prompt_logprobs`` mode: vLLM's extra parameter ``prompt_logprobs=0``;
* ``auto`` tries echo, then prompt_logprobs, and remembers what worked.

The prompt is sent as one string (prefix + continuation) and the continuation's tokens are
those whose text lies after the prefix; a token that straddles the boundary counts as the
continuation's (it holds continuation text). So, unlike the in-process scorer, tokens can merge
across the boundary, and the server's batching may shift values by ~0.1 nats.

Chat-only APIs (OpenAI's own models, most hosted chat endpoints) return log-probabilities only
of tokens they generate, so they *cannot* score given text: this is detected (up front for
api.openai.com, from the answer elsewhere) and refused with :class:`EndpointCannotScore`, a
:class:`~nesyro.llm.scoring.ScorerUnavailable`, so callers degrade with one ``except``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Literal

from nesyro.llm.cassette import Cassette
from nesyro.llm.chat import LLMError
from nesyro.llm.openai_backend import OpenAIEndpoint
from nesyro.llm.scoring import ScorerUnavailable, TokenScores

__all__ = ["EndpointCannotScore", "OpenAIScorer"]

Mode = Literal["auto", "echo", "prompt_logprobs"]
_HOWTO = (
    "serve the model with vLLM or a llama.cpp server (or python -m nesyro.llm.local) "
    "and use --csc openai-compatible --base-url URL, or use --csc embedded"
)


class EndpointCannotScore(ScorerUnavailable):
    """The endpoint cannot return log-probabilities of given text (or cannot be reached)."""

    def __init__(self, reason: str) -> None:
        RuntimeError.__init__(self, reason)  # no "install the csc extra" hint: not the cause
        self.reason = reason


def _select(tokens: Sequence[str], offsets: Sequence[int], start: int, end: int) -> list[int]:
    """Indices of the tokens holding text in ``[start, end)``."""
    return [
        i
        for i, (t, off) in enumerate(zip(tokens, offsets, strict=True))
        if off < end and off + len(t) > start
    ]


class OpenAIScorer:
    """A :class:`~nesyro.llm.scoring.Scorer` over ``/v1/completions`` (see the module).

    ``logprobs_from_hint``: also send ``echo_logprobs_from=len(prefix)``, which
    :mod:`nesyro.llm.local` reads to compute only the continuation's log-probabilities
    (other servers may reject the unknown field, so it is off by default).
    """

    def __init__(
        self,
        model: str,
        base_url: str | None = None,
        api_key: str | None = None,
        timeout_s: float = 60.0,
        max_retries: int = 4,
        cassette: Cassette | None = None,
        client: Any = None,
        *,
        mode: Mode = "auto",
        logprobs_from_hint: bool = False,
        endpoint: OpenAIEndpoint | None = None,
    ) -> None:
        if mode not in ("auto", "echo", "prompt_logprobs"):
            raise ValueError(f"mode must be auto, echo or prompt_logprobs, got {mode!r}")
        self.endpoint = endpoint or OpenAIEndpoint(
            model,
            base_url=base_url,
            api_key=api_key,
            timeout_s=timeout_s,
            max_retries=max_retries,
            cassette=cassette,
            client=client,
        )
        if self.endpoint.official:
            raise EndpointCannotScore(
                f"{self.endpoint.where} cannot score given text: its chat models return "
                "log-probabilities only of tokens they generate, and its completions API does "
                f"not echo prompt log-probabilities; {_HOWTO}"
            )
        self.mode: Mode = mode
        self.logprobs_from_hint = logprobs_from_hint
        self.name = f"openai-compatible:{self.endpoint.model}"
        self.calls = 0
        self.prompt_tokens = 0
        self.seconds = 0.0

    # -- requests --------------------------------------------------------------------------
    def _params(self, mode: Mode, prefix: str, continuation: str) -> dict[str, Any]:
        params: dict[str, Any] = {
            "prompt": prefix + continuation,
            "max_tokens": 1,
            "temperature": 0.0,
        }
        if mode == "echo":
            params.update(echo=True, logprobs=0)
        else:
            params["extra_body"] = {"prompt_logprobs": 0}
        if self.logprobs_from_hint:
            extra = dict(params.get("extra_body", {}))
            extra["echo_logprobs_from"] = len(prefix)
            params["extra_body"] = extra
        return params

    def _request(self, params: Mapping[str, Any]) -> dict[str, Any]:
        try:
            resp = self.endpoint.request("completions", params)
        except LLMError as e:
            if e.kind == "not_found":
                raise EndpointCannotScore(
                    f"{self.endpoint.where} cannot score given text: {e}; it may be a chat-only "
                    f"API; {_HOWTO}"
                ) from None
            if e.kind == "bad_request":
                raise EndpointCannotScore(
                    f"{self.endpoint.where} refused to return prompt log-probabilities: {e}; "
                    f"{_HOWTO}"
                ) from None
            raise EndpointCannotScore(f"CSC scoring failed: {e}") from None
        self.calls += 1
        self.seconds += resp.seconds
        usage = resp.data.get("usage") or {}
        self.prompt_tokens += int(usage.get("prompt_tokens") or 0)
        return resp.data

    def score(self, prefix: str, continuation: str) -> TokenScores:
        """Log-probabilities of ``continuation``'s tokens given ``prefix``."""
        if not continuation:
            raise ValueError("continuation is empty: there is nothing to score")
        modes: tuple[Mode, ...] = (
            ("echo", "prompt_logprobs") if self.mode == "auto" else (self.mode,)
        )
        why = []
        for mode in modes:
            data = self._request(self._params(mode, prefix, continuation))
            parsed = (
                self._from_echo(data, prefix, continuation)
                if mode == "echo"
                else self._from_prompt_logprobs(data, prefix, continuation)
            )
            if isinstance(parsed, TokenScores):
                self.mode = mode  # remember what this server does
                return parsed
            why.append(f"{mode}: {parsed}")
        raise EndpointCannotScore(
            f"{self.endpoint.where} returned no log-probabilities for the given text "
            f"({'; '.join(why)}): plain chat APIs cannot score given text; {_HOWTO}"
        )

    def check(self) -> None:
        """Score a tiny text once: raises :class:`EndpointCannotScore` if this cannot work."""
        self.score("A robot picks up the", " apple")

    # -- answers ---------------------------------------------------------------------------
    @staticmethod
    def _finish(
        tokens: Sequence[str], values: Sequence[float | None], sel: list[int]
    ) -> TokenScores | str:
        if not sel:
            return "no token of the continuation came back"
        out_t, out_v = [], []
        for i in sel:
            v = values[i]
            if v is None:
                return "the first token has no log-probability (give the prefix some text)"
            out_t.append(tokens[i])
            out_v.append(min(0.0, float(v)))
        return TokenScores(tuple(out_t), tuple(out_v))

    def _from_echo(
        self, data: Mapping[str, Any], prefix: str, continuation: str
    ) -> TokenScores | str:
        choice = data["choices"][0] or {}
        lp = choice.get("logprobs")
        if not isinstance(lp, Mapping) or not lp.get("tokens"):
            return "no logprobs in the answer"
        tokens = [str(t) for t in lp["tokens"]]
        values = lp.get("token_logprobs") or []
        if len(values) != len(tokens):
            return "tokens and token_logprobs differ in length"
        offsets = lp.get("text_offset")
        if not offsets or len(offsets) != len(tokens):
            offsets, acc = [], 0
            for t in tokens:
                offsets.append(acc)
                acc += len(t)
        full = prefix + continuation
        sel = _select(tokens, [int(o) for o in offsets], len(prefix), len(full))
        return self._finish(tokens, values, sel)

    def _from_prompt_logprobs(
        self, data: Mapping[str, Any], prefix: str, continuation: str
    ) -> TokenScores | str:
        choice = data["choices"][0] or {}
        entries = choice.get("prompt_logprobs") or data.get("prompt_logprobs")
        if not isinstance(entries, list) or not entries:
            return "no prompt_logprobs in the answer"
        tokens: list[str] = []
        values: list[float | None] = []
        for e in entries:
            if not isinstance(e, Mapping) or not e:
                tokens.append("")
                values.append(None)
                continue
            info = next(iter(e.values()))  # prompt_logprobs=0: the prompt token alone
            if not isinstance(info, Mapping):
                return "unreadable prompt_logprobs entry"
            tokens.append(str(info.get("decoded_token") or ""))
            values.append(info.get("logprob"))
        full = prefix + continuation
        # The first entry (BOS or the first token) has no text; the rest spell the prompt's end.
        total = sum(len(t) for t in tokens[1:])
        pos = max(0, len(full) - total)
        offsets = [0]
        for t in tokens[1:]:
            offsets.append(pos)
            pos += len(t)
        return self._finish(tokens, values, _select(tokens, offsets, len(prefix), len(full)))

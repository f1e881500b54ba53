"""The OpenAI-compatible chat backend (OpenAI itself, vLLM, llama.cpp, the local server in
:mod:`nesyro.llm.local`), with retries, record/replay and token accounting.

Two layers, so that the code writer (:mod:`nesyro.llm.llm_writer`), the CSC feedback and the
scorer share one transport and one set of failure rules:

* :class:`OpenAIEndpoint` sends one request (``chat`` or ``completions``) through the ``openai``
  client, imported lazily. It retries 429 / 5xx / connection errors with exponential backoff
  (honouring ``Retry-After``), fails at once with one line on 401/403 (key), 404 (model or
  route), 400 (request) and timeouts, and records to / replays from a :class:`Cassette`.
  The client's own retries are off: every try is ours, counted and visible.
* :class:`OpenAIChat` is the :class:`~nesyro.llm.chat.LLM` chat interface,
  ``complete(messages, max_tokens)`` -> :class:`~nesyro.llm.chat.Completion` (text, tokens from
  ``usage``, seconds, model). ``max_tokens`` is always sent and bounded: a llama.cpp server
  reads 0 or a missing value as "until the context is full".
"""

from __future__ import annotations

import email.utils
import json
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from nesyro.llm.cassette import Cassette
from nesyro.llm.chat import Completion, Kind, LLMError, Message, UsageLog, check_max_tokens

__all__ = [
    "OPENAI_INSTALL_HINT",
    "EndpointResponse",
    "OpenAIChat",
    "OpenAIEndpoint",
]

OPENAI_INSTALL_HINT = 'pip install "nesyro[openai]"'
_MAX_MESSAGE = 240


# -- transport -----------------------------------------------------------------------------
@dataclass(frozen=True)
class EndpointResponse:
    data: dict[str, Any]
    seconds: float
    retries: int
    replayed: bool


def _one_line(text: str, limit: int = _MAX_MESSAGE) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _server_message(e: Exception) -> str:
    body = getattr(e, "body", None)
    msg: Any = None
    if isinstance(body, dict):
        err = body.get("error", body)
        msg = err.get("message") if isinstance(err, dict) else err
    return _one_line(msg or getattr(e, "message", "") or str(e))


def _error_code(e: Exception) -> str:
    body = getattr(e, "body", None)
    if isinstance(body, dict):
        err = body.get("error", body)
        if isinstance(err, dict):
            return str(err.get("code") or err.get("type") or "")
    return str(getattr(e, "code", "") or "")


def _retry_after(e: Exception) -> float | None:
    """Seconds the server asks us to wait (``retry-after-ms`` or ``Retry-After``), if any."""
    response = getattr(e, "response", None)
    headers = getattr(response, "headers", None)
    if not headers:
        return None
    ms = headers.get("retry-after-ms")
    if ms:
        try:
            return max(0.0, float(ms) / 1000.0)
        except ValueError:
            pass
    value = headers.get("retry-after")
    if not value:
        return None
    try:
        return max(0.0, float(value))
    except ValueError:
        pass
    try:
        when = email.utils.parsedate_to_datetime(value)
    except (TypeError, ValueError):
        return None
    return max(0.0, when.timestamp() - time.time())


def _cause(e: Exception) -> str:
    inner = e.__cause__ or e.__context__
    while inner is not None and (inner.__cause__ or inner.__context__) is not None:
        inner = inner.__cause__ or inner.__context__
    text = str(inner) if inner is not None else str(e)
    if "refused" in text.lower():
        return "connection refused"
    return _one_line(text or type(e).__name__, 120)


class OpenAIEndpoint:
    """One model on one OpenAI-compatible endpoint: retries, errors, cassette (see module)."""

    def __init__(
        self,
        model: str,
        *,
        base_url: str | None = None,
        api_key: str | None = None,
        timeout_s: float = 60.0,
        max_retries: int = 4,
        cassette: Cassette | None = None,
        client: Any = None,
        backoff_s: float = 0.5,
        max_backoff_s: float = 20.0,
        max_retry_after_s: float = 60.0,
        sleep: Callable[[float], None] = time.sleep,
        official: bool | None = None,
    ) -> None:
        """``official``: whether this is OpenAI's own API (None = decide by ``base_url``);
        pass it when replaying without a base URL so requests keep their shape."""
        if not model:
            raise ValueError("a model name is required")
        if timeout_s <= 0:
            raise ValueError(f"timeout_s must be positive, got {timeout_s}")
        if max_retries < 0:
            raise ValueError(f"max_retries must be >= 0, got {max_retries}")
        self.model = model
        self.base_url = base_url.rstrip("/") if base_url else None
        self.api_key = api_key
        self.timeout_s = float(timeout_s)
        self.max_retries = max_retries
        self.cassette = cassette
        self._client = client
        self.backoff_s = backoff_s
        self.max_backoff_s = max_backoff_s
        self.max_retry_after_s = max_retry_after_s
        self.sleep = sleep
        self._official = official
        #: one line per retry: why and how long it waited
        self.events: list[str] = []

    @property
    def where(self) -> str:
        return self.base_url or "api.openai.com"

    @property
    def official(self) -> bool:
        """OpenAI's own API (newer models there want ``max_completion_tokens``)."""
        if self._official is not None:
            return self._official
        return self.base_url is None or "api.openai.com" in self.base_url

    def client(self) -> Any:
        if self._client is None:
            try:
                import openai
            except ImportError:
                raise LLMError(
                    f"the openai package is not installed; install it with: {OPENAI_INSTALL_HINT}",
                    "missing_package",
                ) from None
            if not self.official and self.base_url is None:
                raise LLMError(
                    "an OpenAI-compatible endpoint needs a base URL: pass --base-url "
                    "(e.g. http://127.0.0.1:8080/v1), or --replay a cassette",
                    "bad_request",
                )
            key = self.api_key
            if key is None and self.official:
                key = os.environ.get("OPENAI_API_KEY")
                if not key:
                    raise LLMError(
                        "OPENAI_API_KEY is not set: export your OpenAI key, or use "
                        "--llm openai-compatible --base-url URL for a local server",
                        "auth",
                    )
            if key is None:
                # Never send an OpenAI key to a third-party server unasked.
                key = os.environ.get("NESYRO_LLM_API_KEY") or "not-needed"
            self._client = openai.OpenAI(
                api_key=key, base_url=self.base_url, timeout=self.timeout_s, max_retries=0
            )
        return self._client

    def request(self, kind: Kind, params: Mapping[str, Any]) -> EndpointResponse:
        """Send ``params`` (everything but ``model``) to the chat or completions API."""
        cassette = self.cassette
        if cassette is not None and cassette.replaying:
            rec = cassette.lookup(kind, self.model, params)
            return EndpointResponse(rec.response, rec.seconds, 0, True)
        data, seconds, retries = self._send(kind, params)
        if cassette is not None:
            cassette.store(kind, self.model, params, data, seconds)
        return EndpointResponse(data, seconds, retries, False)

    def _send(self, kind: Kind, params: Mapping[str, Any]) -> tuple[dict[str, Any], float, int]:
        import openai

        client = self.client()
        api = client.chat.completions if kind == "chat" else client.completions
        what = f"{kind} request to {self.where} (model {self.model!r})"
        attempt = 0
        while True:
            t0 = time.perf_counter()
            wait: float | None = None
            try:
                raw = api.with_raw_response.create(model=self.model, **params)
                seconds = time.perf_counter() - t0
                return self._decode(raw.text, what), seconds, attempt
            except openai.APITimeoutError:
                raise LLMError(
                    f"{what} timed out: no answer within {self.timeout_s:g} s "
                    "(raise the timeout, or lower max_tokens)",
                    "timeout",
                ) from None
            except openai.APIConnectionError as e:
                last, code = f"cannot reach {self.where}: {_cause(e)}", "connection"
            except openai.APIStatusError as e:
                status, msg = e.status_code, _server_message(e)
                if status in (401, 403):
                    key_hint = "check OPENAI_API_KEY" if self.official else "check --api-key"
                    raise LLMError(
                        f"authentication failed at {self.where} (HTTP {status}): {msg}; {key_hint}",
                        "auth",
                    ) from None
                if status == 404:
                    raise LLMError(
                        f"not found at {self.where} (HTTP 404) for model {self.model!r}: {msg}; "
                        f"check --model and that the server offers the {kind} API",
                        "not_found",
                    ) from None
                if status == 429:
                    if _error_code(e) == "insufficient_quota":
                        raise LLMError(
                            f"{self.where} refused: the account's quota is used up (HTTP 429): "
                            f"{msg}",
                            "rate_limit",
                        ) from None
                    last, code = f"rate limited by {self.where} (HTTP 429): {msg}", "rate_limit"
                    wait = _retry_after(e)
                    if wait is not None and wait > self.max_retry_after_s:
                        raise LLMError(
                            f"rate limited by {self.where}: it asks to retry after {wait:.0f} s "
                            f"(more than {self.max_retry_after_s:g} s): {msg}",
                            "rate_limit",
                        ) from None
                elif status in (408, 409) or status >= 500:
                    last, code = f"{self.where} failed (HTTP {status}): {msg}", "server"
                    wait = _retry_after(e)
                else:
                    raise LLMError(
                        f"{self.where} rejected the {kind} request (HTTP {status}): {msg}",
                        "bad_request",
                    ) from None
            except openai.APIResponseValidationError as e:
                raise LLMError(
                    f"malformed response from {self.where}: {_one_line(str(e))}", "response"
                ) from None
            if attempt >= self.max_retries:
                tries = attempt + 1
                raise LLMError(f"{last} (gave up after {tries} attempt{'s' * (tries > 1)})", code)
            if wait is None:
                wait = min(self.max_backoff_s, self.backoff_s * (2**attempt))
            wait = min(wait, self.max_retry_after_s)
            self.events.append(f"{last}; retry {attempt + 1} in {wait:.2f} s")
            self.sleep(wait)
            attempt += 1

    def _decode(self, text: str, what: str) -> dict[str, Any]:
        try:
            data = json.loads(text)
        except (json.JSONDecodeError, TypeError):
            raise LLMError(
                f"malformed response to the {what}: not JSON ({_one_line(text or '', 60)!r})",
                "response",
            ) from None
        if not isinstance(data, dict) or not isinstance(data.get("choices"), list):
            raise LLMError(f"malformed response to the {what}: no choices", "response")
        if not data["choices"]:
            raise LLMError(f"malformed response to the {what}: empty choices", "response")
        return data


def _usage(data: Mapping[str, Any]) -> tuple[int, int]:
    usage = data.get("usage") or {}
    try:
        return int(usage.get("prompt_tokens") or 0), int(usage.get("completion_tokens") or 0)
    except (TypeError, ValueError):
        return 0, 0


# -- chat ----------------------------------------------------------------------------------
class OpenAIChat:
    """The :class:`LLM` chat interface on an :class:`OpenAIEndpoint`."""

    def __init__(
        self,
        model: str,
        base_url: str | None = None,
        api_key: str | None = None,
        timeout_s: float = 60.0,
        max_retries: int = 4,
        temperature: float | None = 0.0,
        cassette: Cassette | None = None,
        client: Any = None,
        *,
        seed: int | None = None,
        usage: UsageLog | None = None,
        endpoint: OpenAIEndpoint | None = None,
        **endpoint_options: Any,
    ) -> None:
        self.endpoint = endpoint or OpenAIEndpoint(
            model,
            base_url=base_url,
            api_key=api_key,
            timeout_s=timeout_s,
            max_retries=max_retries,
            cassette=cassette,
            client=client,
            **endpoint_options,
        )
        self.temperature = temperature
        self.seed = seed
        self.usage = usage if usage is not None else UsageLog()
        prefix = "openai" if self.endpoint.official else "openai-compatible"
        self.name = f"{prefix}:{self.endpoint.model}"

    @property
    def model(self) -> str:
        return self.endpoint.model

    def params(
        self, messages: Sequence[Message], max_tokens: int, stop: Sequence[str] = ()
    ) -> dict[str, Any]:
        """The request body (without model): what is sent and what a cassette is keyed by."""
        body: dict[str, Any] = {"messages": [dict(m) for m in messages]}
        token_field = "max_completion_tokens" if self.endpoint.official else "max_tokens"
        body[token_field] = check_max_tokens(max_tokens)
        if self.temperature is not None:
            body["temperature"] = self.temperature
        if self.seed is not None:
            body["seed"] = self.seed
        if stop:
            body["stop"] = list(stop)
        return body

    def complete(
        self,
        messages: Sequence[Message],
        max_tokens: int,
        *,
        role: str = "llm",
        stop: Sequence[str] = (),
    ) -> Completion:
        if not messages:
            raise ValueError("messages must not be empty")
        resp = self.endpoint.request("chat", self.params(messages, max_tokens, stop))
        choice = resp.data["choices"][0] or {}
        message = choice.get("message") or {}
        text = message.get("content") or ""
        if not isinstance(text, str):
            text = "".join(
                str(p.get("text", "")) for p in text if isinstance(p, dict)
            )  # content parts
        prompt_tokens, completion_tokens = _usage(resp.data)
        c = Completion(
            text,
            prompt_tokens,
            completion_tokens,
            resp.seconds,
            str(resp.data.get("model") or self.model),
            str(choice.get("finish_reason") or ""),
            resp.retries,
            resp.replayed,
        )
        self.usage.add(role, c)
        return c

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

The endpoint is not trusted. A body is read up to ``max_body_bytes`` (and within
``timeout_s`` in all, so a server that drips bytes cannot hold a call), decoded as UTF-8 with
bad bytes replaced, refused if its JSON nests deeper than :data:`MAX_JSON_DEPTH` (checked by a
linear scan before ``json.loads``), and validated by a pydantic model of its shape
(:class:`ChatBody`, :class:`CompletionsBody`), a cassette's replayed bodies too. Whatever is
wrong is one :class:`~nesyro.llm.chat.LLMError` of kind ``response`` (non-fatal: a failed
attempt, never a crash). Token counts that are not integers read as 0, huge ones are clamped;
every answer text goes through :func:`~nesyro.llm.sanitize.sanitize_text`.
"""

from __future__ import annotations

import email.utils
import importlib
import json
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError

from nesyro.llm.cassette import Cassette
from nesyro.llm.chat import Completion, Kind, LLMError, Message, UsageLog, check_max_tokens
from nesyro.llm.sanitize import (
    DEFAULT_MAX_CHARS,
    MAX_SAFE_INT,
    json_nesting_depth,
    repair_surrogates,
    safe_tree,
    sanitize_text,
    tree_depth,
)

__all__ = [
    "MAX_BODY_BYTES",
    "MAX_JSON_DEPTH",
    "OPENAI_INSTALL_HINT",
    "ChatBody",
    "CompletionsBody",
    "EndpointResponse",
    "OpenAIChat",
    "OpenAIEndpoint",
    "validate_body",
]

OPENAI_INSTALL_HINT = 'pip install "nesyro[openai]"'
_MAX_MESSAGE = 240
#: the largest response body read (bytes); a longer one is a malformed response
MAX_BODY_BYTES = 4 * 1024 * 1024
#: the deepest JSON nesting a response body may have (real ones nest 4-6 levels)
MAX_JSON_DEPTH = 64
#: the largest token count believed; a larger one is clamped to it
MAX_TOKEN_COUNT = 2**31 - 1


# -- response bodies -----------------------------------------------------------------------
def _token_count(value: Any) -> int:
    """A token count as an endpoint may send it: a non-negative int, clamped; anything else
    (missing, text, a bool, a float that is not finite) is 0, never an error."""
    if isinstance(value, bool):
        return 0
    if isinstance(value, int):
        return max(0, min(value, MAX_TOKEN_COUNT))
    if isinstance(value, float) and math.isfinite(value):
        return max(0, min(int(value), MAX_TOKEN_COUNT))
    return 0


def _mapping_or_none(value: Any) -> Any:
    """Usage of the wrong shape is no usage (its counts are 0), not a failed call."""
    return value if isinstance(value, dict) else None


def _short_str_or_none(value: Any) -> str | None:
    """A name the server reports about itself: text, one line, bounded; else nothing."""
    return sanitize_text(value, max_chars=200) if isinstance(value, str) else None


TokenCount = Annotated[int, BeforeValidator(_token_count)]


class _Body(BaseModel):
    """A part of a response body: fields it does not name are ignored (servers add many)."""

    model_config = ConfigDict(extra="ignore", frozen=True)


class Usage(_Body):
    prompt_tokens: TokenCount = 0
    completion_tokens: TokenCount = 0
    total_tokens: TokenCount = 0


class ContentPart(_Body):
    """One part of a multi-part message content (only ``text`` parts carry text)."""

    type: str = "text"
    text: str | None = None


class ChatMessage(_Body):
    role: str | None = None
    content: str | list[ContentPart | str] | None = None

    def text(self) -> str:
        """The content as one text: the parts' texts joined."""
        if self.content is None:
            return ""
        if isinstance(self.content, str):
            return self.content
        return "".join(p if isinstance(p, str) else (p.text or "") for p in self.content)


class ChatChoice(_Body):
    message: ChatMessage | None = None
    finish_reason: str | None = None


class ChatBody(_Body):
    """A ``chat.completion`` body: at least one choice; the rest may be missing."""

    choices: list[ChatChoice] = Field(min_length=1)
    usage: Annotated[Usage | None, BeforeValidator(_mapping_or_none)] = None
    model: Annotated[str | None, BeforeValidator(_short_str_or_none)] = None


class EchoLogprobs(_Body):
    """The legacy completions ``logprobs`` object (what the CSC scorer reads)."""

    tokens: list[str] | None = None
    token_logprobs: list[float | None] | None = None
    text_offset: list[int] | None = None


def _logprobs_or_none(value: Any) -> Any:
    return value if isinstance(value, dict) else None


def _list_or_none(value: Any) -> Any:
    return value if isinstance(value, list) else None


class PromptLogprob(_Body):
    """One token's entry in vLLM's ``prompt_logprobs`` (what the CSC scorer reads)."""

    logprob: float | None = None
    decoded_token: str | None = None


#: vLLM's ``prompt_logprobs``: per prompt token, None or ``{token id: entry}``
PromptLogprobs = Annotated[
    list[dict[str, PromptLogprob] | None] | None, BeforeValidator(_list_or_none)
]


class CompletionChoice(_Body):
    text: str | None = None
    finish_reason: str | None = None
    logprobs: Annotated[EchoLogprobs | None, BeforeValidator(_logprobs_or_none)] = None
    prompt_logprobs: PromptLogprobs = None


class CompletionsBody(_Body):
    """A ``text_completion`` body: at least one choice; the rest may be missing. What it
    validates (types of the fields the scorer reads) is what the scorer may rely on."""

    choices: list[CompletionChoice] = Field(min_length=1)
    prompt_logprobs: PromptLogprobs = None
    usage: Annotated[Usage | None, BeforeValidator(_mapping_or_none)] = None
    model: Annotated[str | None, BeforeValidator(_short_str_or_none)] = None


def _validation_reason(e: ValidationError) -> str:
    """The first thing wrong with a body, in a few words."""
    errors = e.errors(include_url=False)
    if not errors:
        return "invalid body"
    first = errors[0]
    loc = first.get("loc", ())
    if loc == ("choices",) and first.get("type") == "missing":
        return "no choices"
    if loc == ("choices",) and first.get("type") == "too_short":
        return "empty choices"
    where = ""
    for part in loc:
        where += f"[{part}]" if isinstance(part, int) else (f".{part}" if where else str(part))
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return _one_line(f"{where or 'body'}: {first.get('msg', 'invalid')}{more}", 160)


def validate_body(
    data: Any, kind: Kind, what: str, max_depth: int = MAX_JSON_DEPTH
) -> tuple[dict[str, Any], ChatBody | CompletionsBody]:
    """A decoded body checked and made safe: ``(data, model)``, where ``data`` has its lone
    surrogates repaired and integers clamped (so it can be stored and printed) and ``model``
    is its validated shape, its ``usage`` replaced by the validated counts (readers of the
    dict get ints too); :class:`LLMError` (kind ``response``) if it has the wrong shape."""
    if tree_depth(data, max_depth) > max_depth:
        raise LLMError(
            f"malformed response to the {what}: JSON nested deeper than {max_depth} levels",
            "response",
        )
    if not isinstance(data, dict):
        raise LLMError(
            f"malformed response to the {what}: the body is not a JSON object", "response"
        )
    safe: dict[str, Any] = safe_tree(data)
    model_type = ChatBody if kind == "chat" else CompletionsBody
    try:
        body = model_type.model_validate(safe)
    except ValidationError as e:
        raise LLMError(
            f"malformed response to the {what}: {_validation_reason(e)}", "response"
        ) from None
    if "usage" in safe:
        safe["usage"] = body.usage.model_dump() if body.usage is not None else None
    return safe, body


# -- transport -----------------------------------------------------------------------------
@dataclass(frozen=True)
class EndpointResponse:
    """One validated answer: ``data`` the (safe) JSON body, ``body`` its validated shape."""

    data: dict[str, Any]
    seconds: float
    retries: int
    replayed: bool
    body: ChatBody | CompletionsBody | None = None


def _parse_int(digits: str) -> int:
    """A JSON integer; one too long to be a real count is clamped, not converted (Python
    refuses to convert more than 4300 digits, and slowly converts fewer)."""
    if len(digits) <= 18:
        return int(digits)
    return -MAX_SAFE_INT if digits.startswith("-") else MAX_SAFE_INT


class _BodyBroken(Exception):
    """The connection failed while the body was read (retried like a connection error)."""


def _http_errors() -> tuple[
    tuple[type[BaseException], ...],
    tuple[type[BaseException], ...],
    tuple[type[BaseException], ...],
]:
    """(timeouts, undecodable bodies, other transport errors) of the HTTP library the openai
    client uses (httpx, or httpx2 in newer clients): a streamed body's errors come from it."""
    timeouts: list[type[BaseException]] = []
    decoding: list[type[BaseException]] = []
    others: list[type[BaseException]] = []
    for name in ("httpx2", "httpx"):
        try:
            mod = importlib.import_module(name)
        except ImportError:
            continue
        timeouts.append(mod.TimeoutException)
        decoding.append(mod.DecodingError)
        others += [mod.HTTPError, mod.StreamError]
    return tuple(timeouts), tuple(decoding), tuple(others)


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
        max_body_bytes: int = MAX_BODY_BYTES,
    ) -> None:
        """``official``: whether this is OpenAI's own API (None = decide by ``base_url``);
        pass it when replaying without a base URL so requests keep their shape.
        ``max_body_bytes``: a longer response body is a malformed response."""
        if not model:
            raise ValueError("a model name is required")
        if timeout_s <= 0:
            raise ValueError(f"timeout_s must be positive, got {timeout_s}")
        if max_retries < 0:
            raise ValueError(f"max_retries must be >= 0, got {max_retries}")
        if max_body_bytes < 1:
            raise ValueError(f"max_body_bytes must be positive, got {max_body_bytes}")
        self.max_body_bytes = max_body_bytes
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
            what = f"{kind} request replayed from {cassette.path} (model {self.model!r})"
            try:
                rec = cassette.lookup(kind, self.model, params)
            except RecursionError:
                raise LLMError(
                    f"malformed response to the {what}: JSON nested too deeply", "response"
                ) from None
            data, body = validate_body(rec.response, kind, what)
            return EndpointResponse(data, rec.seconds, 0, True, body)
        data, body, seconds, retries = self._send(kind, params)
        if cassette is not None:
            cassette.store(kind, self.model, params, data, seconds)
        return EndpointResponse(data, seconds, retries, False, body)

    def _send(
        self, kind: Kind, params: Mapping[str, Any]
    ) -> tuple[dict[str, Any], ChatBody | CompletionsBody, float, int]:
        import openai

        client = self.client()
        api = client.chat.completions if kind == "chat" else client.completions
        what = f"{kind} request to {self.where} (model {self.model!r})"
        attempt = 0
        while True:
            t0 = time.perf_counter()
            wait: float | None = None
            try:
                with api.with_streaming_response.create(model=self.model, **params) as raw:
                    body = self._read_body(raw, t0, what)
                seconds = time.perf_counter() - t0
                data, model = self._decode(body, what, kind)
                return data, model, seconds, attempt
            except _BodyBroken as e:
                last, code = f"the answer from {self.where} broke off: {e}", "connection"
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

    def _too_big(self, what: str) -> LLMError:
        return LLMError(
            f"malformed response to the {what}: the body is over {self.max_body_bytes} bytes",
            "response",
        )

    def _read_body(self, raw: Any, t0: float, what: str) -> bytes:
        """The body, read chunk by chunk: at most ``max_body_bytes`` and within ``timeout_s``
        from the request's start (a per-read timeout alone lets a dripping server hold on)."""
        declared = str(raw.headers.get("content-length") or "")
        if declared.isdigit() and len(declared) < 20 and int(declared) > self.max_body_bytes:
            raise self._too_big(what)
        timeouts, undecodable, broken = _http_errors()
        buf = bytearray()
        try:
            for chunk in raw.iter_bytes():  # as they arrive: a chunk size would wait to fill
                buf += chunk
                if len(buf) > self.max_body_bytes:
                    raise self._too_big(what)
                if time.perf_counter() - t0 > self.timeout_s:
                    raise LLMError(
                        f"{what} timed out: the answer took more than {self.timeout_s:g} s "
                        "to arrive (raise the timeout, or lower max_tokens)",
                        "timeout",
                    )
        except timeouts:
            raise LLMError(
                f"{what} timed out: no answer within {self.timeout_s:g} s "
                "(raise the timeout, or lower max_tokens)",
                "timeout",
            ) from None
        except undecodable as e:  # a Content-Encoding the body does not follow: its fault
            raise LLMError(
                f"malformed response to the {what}: the body could not be decoded "
                f"({_one_line(str(e) or type(e).__name__, 120)})",
                "response",
            ) from None
        except broken as e:
            raise _BodyBroken(_one_line(str(e) or type(e).__name__, 120)) from None
        return bytes(buf)

    def _decode(
        self, body: bytes | str, what: str, kind: Kind = "chat"
    ) -> tuple[dict[str, Any], ChatBody | CompletionsBody]:
        """A body as validated data (see :func:`validate_body`); never raises anything but a
        ``response`` :class:`LLMError`, whatever the bytes."""
        if len(body) > self.max_body_bytes:
            raise self._too_big(what)
        text = body.decode("utf-8-sig", errors="replace") if isinstance(body, bytes) else body
        brackets = text.count("[") + text.count("{")  # few brackets: cannot nest deeply
        if brackets > MAX_JSON_DEPTH and json_nesting_depth(text, MAX_JSON_DEPTH) > MAX_JSON_DEPTH:
            raise LLMError(
                f"malformed response to the {what}: JSON nested deeper than "
                f"{MAX_JSON_DEPTH} levels",
                "response",
            )
        try:
            data = json.loads(text, parse_int=_parse_int)
        except (ValueError, RecursionError):  # JSONDecodeError
            snippet = sanitize_text(_one_line(text, 60), max_chars=60)
            raise LLMError(
                f"malformed response to the {what}: not JSON ({snippet!r})", "response"
            ) from None
        return validate_body(data, kind, what)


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
        max_text_chars: int = DEFAULT_MAX_CHARS,
        **endpoint_options: Any,
    ) -> None:
        """``max_text_chars``: the bound on one answer's text (cut with a marker beyond it)."""
        if max_text_chars < 1:
            raise ValueError(f"max_text_chars must be positive, got {max_text_chars}")
        self.max_text_chars = max_text_chars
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
        """The request body (without model): what is sent and what a cassette is keyed by.
        Lone surrogates in a message (nothing else) are repaired: they cannot be encoded."""
        body: dict[str, Any] = {
            "messages": [
                {k: repair_surrogates(v) if isinstance(v, str) else v for k, v in m.items()}
                for m in messages
            ]
        }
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
        body = resp.body
        if not isinstance(body, ChatBody):  # a response made elsewhere: validate it here
            _, body = validate_body(resp.data, "chat", f"chat request to {self.endpoint.where}")
        assert isinstance(body, ChatBody)
        choice = body.choices[0]
        text = choice.message.text() if choice.message is not None else ""
        usage = body.usage or Usage()
        c = Completion(
            sanitize_text(text, max_chars=self.max_text_chars),
            usage.prompt_tokens,
            usage.completion_tokens,
            resp.seconds,
            body.model or self.model,
            sanitize_text(choice.finish_reason or "", max_chars=64),
            resp.retries,
            resp.replayed,
        )
        self.usage.add(role, c)
        return c

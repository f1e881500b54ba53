"""LLM code writers over OpenAI-compatible APIs (OpenAI itself, vLLM, llama.cpp, the local
server in :mod:`nesyro.llm.local_server`), with retries, record/replay and token accounting.

Three layers, so that the writer, the CSC-feedback generator and the scorer share one
transport and one set of failure rules:

* :class:`OpenAIEndpoint` sends one request (``chat`` or ``completions``) through the ``openai``
  client, imported lazily. It retries 429 / 5xx / connection errors with exponential backoff
  (honouring ``Retry-After``), fails at once with one line on 401/403 (key), 404 (model or
  route), 400 (request) and timeouts, and records to / replays from a :class:`Cassette`.
  The client's own retries are off: every try is ours, counted and visible.
* :class:`OpenAIChat` is the :class:`LLM` chat interface, ``complete(messages, max_tokens)`` ->
  :class:`Completion` (text, tokens from ``usage``, seconds, model). ``max_tokens`` is always
  sent and bounded: a llama.cpp server reads 0 or a missing value as "until the context is
  full".
* :class:`OpenAIWriter` implements :class:`~nesyro.llm.writer.CodeWriter`: it sends the
  rendered Code Generator Prompt, reads code and T_spec with :mod:`nesyro.llm.parsing`, and on
  an empty answer, a missing or invalid spec or missing code feeds the problem back in a
  follow-up message (bounded). Every attempt is kept on the result's ``attempts``; an answer
  that is still unusable is returned, not raised, so verification records it as a failed
  round with its feedback and its tokens are counted.
"""

from __future__ import annotations

import email.utils
import json
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol, runtime_checkable

from nesyro.llm.cassette import Cassette
from nesyro.llm.parsing import ParsedAnswer, parse_answer, retry_message
from nesyro.llm.writer import WriteRequest, WriterError, WriteResult

__all__ = [
    "LLM",
    "OPENAI_INSTALL_HINT",
    "Attempt",
    "CallRecord",
    "Completion",
    "EndpointResponse",
    "LLMError",
    "LLMWriteResult",
    "Message",
    "OpenAIChat",
    "OpenAIEndpoint",
    "OpenAIWriter",
    "RoleUsage",
    "UsageLog",
]

OPENAI_INSTALL_HINT = 'pip install "nesyro[openai]"'
Kind = Literal["chat", "completions"]
Message = Mapping[str, str]
_MAX_MESSAGE = 240


class LLMError(WriterError):
    """An LLM call failed for good (after retries where retrying makes sense). One line;
    ``kind`` is one of auth, not_found, timeout, connection, rate_limit, server,
    bad_request, response, missing_package, budget. ``attempts``: what a writer got before
    it failed (nothing is lost)."""

    def __init__(self, message: str, kind: str = "error", attempts: Sequence[Any] = ()) -> None:
        super().__init__(" ".join(message.split()))
        self.kind = kind
        self.attempts: tuple[Any, ...] = tuple(attempts)


# -- usage accounting ----------------------------------------------------------------------
@dataclass(frozen=True)
class Completion:
    """One chat answer and what it cost."""

    text: str
    prompt_tokens: int
    completion_tokens: int
    seconds: float
    model: str
    finish_reason: str = ""
    retries: int = 0
    replayed: bool = False


@dataclass(frozen=True)
class CallRecord:
    role: str
    model: str
    prompt_tokens: int
    completion_tokens: int
    seconds: float
    retries: int = 0
    replayed: bool = False


@dataclass(frozen=True)
class RoleUsage:
    calls: int = 0
    prompt_tokens: int = 0
    completion_tokens: int = 0
    seconds: float = 0.0

    @property
    def tokens(self) -> int:
        return self.prompt_tokens + self.completion_tokens


@dataclass
class UsageLog:
    """Every LLM call by role (writer, writer_retry, cot_spec, csc_feedback, probe_goal, ...);
    shared by the LLMs of one agent so an episode's costs can be split by role."""

    records: list[CallRecord] = field(default_factory=list)

    def add(self, role: str, c: Completion) -> None:
        self.records.append(
            CallRecord(
                role,
                c.model,
                c.prompt_tokens,
                c.completion_tokens,
                c.seconds,
                c.retries,
                c.replayed,
            )
        )

    def by_role(self) -> dict[str, RoleUsage]:
        out: dict[str, RoleUsage] = {}
        for r in self.records:
            u = out.get(r.role, RoleUsage())
            out[r.role] = RoleUsage(
                u.calls + 1,
                u.prompt_tokens + r.prompt_tokens,
                u.completion_tokens + r.completion_tokens,
                u.seconds + r.seconds,
            )
        return out

    def total(self) -> RoleUsage:
        return RoleUsage(
            len(self.records),
            sum(r.prompt_tokens for r in self.records),
            sum(r.completion_tokens for r in self.records),
            sum(r.seconds for r in self.records),
        )

    def reset(self) -> None:
        self.records.clear()


@runtime_checkable
class LLM(Protocol):
    """A chat model: what the writer, CSC feedback and probe-goal generators need."""

    name: str

    def complete(
        self, messages: Sequence[Message], max_tokens: int, *, role: str = "llm"
    ) -> Completion: ...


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


def _check_max_tokens(max_tokens: int) -> int:
    if isinstance(max_tokens, bool) or not isinstance(max_tokens, int) or max_tokens < 1:
        raise ValueError(f"max_tokens must be a positive integer, got {max_tokens!r}")
    return max_tokens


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
        body[token_field] = _check_max_tokens(max_tokens)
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


# -- the writer ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Attempt:
    """One model answer inside one ``write``: what was asked (``role``, the follow-up text for
    a retry), what came back, and what was wrong with it (empty if nothing)."""

    index: int
    role: str
    request: str
    answer: str
    problem: str
    prompt_tokens: int
    completion_tokens: int
    seconds: float
    finish_reason: str = ""
    retries: int = 0


@dataclass(frozen=True)
class LLMWriteResult(WriteResult):
    """A WriteResult that keeps every attempt and says how many LLM calls it took."""

    attempts: tuple[Attempt, ...] = ()
    llm_calls: int = 1
    problem: str = ""


class OpenAIWriter:
    """Φ_veri on an OpenAI-compatible chat model; implements CodeWriter (see the module).

    ``llm``: any :class:`LLM` (e.g. one wrapped in a budget); when given, the transport
    arguments are ignored. ``max_spec_retries``: follow-up messages per ``write`` when the
    answer is empty or its spec or code is unusable. ``cot``: first ask for T_spec alone with
    the chain-of-thought prompt ``cot_spec`` (l_cot), then for the code in the same
    conversation.
    """

    def __init__(
        self,
        model: str,
        base_url: str | None = None,
        api_key: str | None = None,
        timeout_s: float = 60.0,
        max_retries: int = 4,
        max_tokens: int = 1024,
        temperature: float | None = 0.0,
        cassette: Cassette | None = None,
        client: Any = None,
        *,
        llm: LLM | None = None,
        max_spec_retries: int = 2,
        cot: bool = False,
    ) -> None:
        self.max_tokens = _check_max_tokens(max_tokens)
        if max_spec_retries < 0:
            raise ValueError(f"max_spec_retries must be >= 0, got {max_spec_retries}")
        self.llm: LLM = llm or OpenAIChat(
            model, base_url, api_key, timeout_s, max_retries, temperature, cassette, client
        )
        self.max_spec_retries = max_spec_retries
        self.cot = cot
        self.name = self.llm.name
        #: every attempt of this episode (``start_episode`` clears it)
        self.log: list[Attempt] = []

    def start_episode(self) -> None:
        """A new episode: clear the attempt log, reset the LLM's budget if it has one."""
        self.log.clear()
        start = getattr(self.llm, "start_episode", None)
        if callable(start):
            start()

    def write(self, request: WriteRequest) -> LLMWriteResult:
        if not request.prompt.strip():
            raise WriterError("the request has no rendered prompt for the LLM writer")
        attempts: list[Attempt] = []
        messages: list[dict[str, str]] = []
        spec_json = ""
        try:
            if self.cot:
                spec_json = self._cot_spec(request, messages, attempts)
                follow = (
                    "Now write the Python policy code that satisfies this specification, in a "
                    "```python block, following the implementation requirements above."
                )
                messages.append({"role": "user", "content": follow})
                parsed = self._ask(messages, attempts, "writer", follow, spec_json=spec_json)
            else:
                messages.append({"role": "user", "content": request.prompt})
                parsed = self._ask(messages, attempts, "writer", "(code generator prompt)")
        except LLMError as e:
            raise LLMError(str(e), e.kind, [*e.attempts, *attempts]) from None
        finally:
            self.log.extend(attempts)
        return LLMWriteResult(
            code=parsed.code,
            spec_json=spec_json or parsed.spec_json,
            raw=attempts[-1].answer,
            writer=self.name,
            prompt_tokens=sum(a.prompt_tokens for a in attempts),
            completion_tokens=sum(a.completion_tokens for a in attempts),
            seconds=sum(a.seconds for a in attempts),
            attempts=tuple(attempts),
            llm_calls=len(attempts),
            problem=parsed.problem or "",
        )

    def _ask(
        self,
        messages: list[dict[str, str]],
        attempts: list[Attempt],
        role: str,
        request_text: str,
        *,
        spec_json: str = "",
        need_code: bool = True,
    ) -> ParsedAnswer:
        """Ask, parse, and feed problems back up to ``max_spec_retries`` times."""
        parsed: ParsedAnswer | None = None
        for i in range(self.max_spec_retries + 1):
            c = self.llm.complete(
                messages, self.max_tokens, role=role if i == 0 else role + "_retry"
            )
            text = c.text
            if spec_json:  # CoT: the spec came earlier; judge the code against it
                text = f"```json\n{spec_json}\n```\n{c.text}"
            parsed = parse_answer(text, need_code=need_code)
            attempts.append(
                Attempt(
                    len(attempts),
                    role if i == 0 else role + "_retry",
                    request_text,
                    c.text,
                    parsed.problem or "",
                    c.prompt_tokens,
                    c.completion_tokens,
                    c.seconds,
                    c.finish_reason,
                    c.retries,
                )
            )
            if parsed.ok or i == self.max_spec_retries:
                break
            part: Literal["both", "spec", "code"] = (
                "code" if spec_json else ("both" if need_code else "spec")
            )
            follow = retry_message(
                parsed.problem or "", cut_off=c.finish_reason == "length", part=part
            )
            messages.append({"role": "assistant", "content": c.text or "(no answer)"})
            messages.append({"role": "user", "content": follow})
            request_text = follow
        assert parsed is not None
        return parsed

    def _cot_spec(
        self, request: WriteRequest, messages: list[dict[str, str]], attempts: list[Attempt]
    ) -> str:
        """l_cot: reason step by step to T_spec before any code; returns the spec JSON."""
        from nesyro.llm.feedback import render_prompt, spec_fields_text

        text = render_prompt("cot_spec", task_prompt=request.prompt, spec_fields=spec_fields_text())
        messages.append({"role": "user", "content": text})
        parsed = self._ask(messages, attempts, "cot_spec", "(cot_spec prompt)", need_code=False)
        messages.append({"role": "assistant", "content": attempts[-1].answer or "(no answer)"})
        return parsed.spec_json if parsed.spec is not None else ""

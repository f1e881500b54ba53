"""The LLM code writer: Φ_veri on a chat model.

:class:`OpenAIWriter` implements :class:`~nesyro.policy.writer.CodeWriter`: it sends the
rendered Code Generator Prompt, reads code and T_spec with :mod:`nesyro.llm.parsing`, and on an
empty answer, a missing or invalid spec or missing code feeds the problem back in a follow-up
message (bounded). Every attempt is kept on the result's ``attempts``; an answer that is still
unusable is returned, not raised, so verification records it as a failed round with its
feedback and its tokens are counted. It talks to any :class:`~nesyro.llm.chat.LLM`; without
one it builds an :class:`~nesyro.llm.openai_backend.OpenAIChat` from the transport arguments.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from nesyro.llm.cassette import Cassette
from nesyro.llm.chat import LLM, EpisodicLLM, LLMError, check_max_tokens
from nesyro.llm.openai_backend import OpenAIChat
from nesyro.llm.parsing import ParsedAnswer, parse_answer, retry_message
from nesyro.llm.prompts import render, spec_fields_text
from nesyro.policy.writer import WriteRequest, WriterError, WriteResult

__all__ = ["Attempt", "LLMWriteResult", "OpenAIWriter"]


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
    """A WriteResult that keeps every attempt (``llm_calls`` counts them) and what was still
    wrong with the last answer (``problem``, empty if nothing)."""

    attempts: tuple[Attempt, ...] = ()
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
        self.max_tokens = check_max_tokens(max_tokens)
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
        if isinstance(self.llm, EpisodicLLM):
            self.llm.start_episode()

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
        text = render("cot_spec", task_prompt=request.prompt, spec_fields=spec_fields_text())
        messages.append({"role": "user", "content": text})
        parsed = self._ask(messages, attempts, "cot_spec", "(cot_spec prompt)", need_code=False)
        messages.append({"role": "assistant", "content": attempts[-1].answer or "(no answer)"})
        return parsed.spec_json if parsed.spec is not None else ""

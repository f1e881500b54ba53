"""The LLM code writer: Φ_veri on a chat model.

:class:`OpenAIWriter` implements :class:`~nesyro.policy.writer.CodeWriter`: it sends the
rendered Code Generator Prompt, reads code and T_spec with :mod:`nesyro.llm.parsing`, and on an
empty answer, a missing or invalid spec or missing code feeds the problem back in a follow-up
message (bounded). Every attempt is kept on the result's ``attempts``; an answer that is still
unusable is returned, not raised, so verification records it as a failed round with its
feedback and its tokens are counted. It talks to any :class:`~nesyro.llm.chat.LLM`; without
one it builds an :class:`~nesyro.llm.openai_backend.OpenAIChat` from the transport arguments.

An answer is not trusted: its text is sanitised (:func:`~nesyro.llm.sanitize.sanitize_text`)
whatever :class:`LLM` gave it, and held to :class:`AnswerLimits` — the answer's size and
lines before it is parsed, the code's after. An answer over a limit is a failed attempt whose
one-line problem is fed back like any other; only a bounded excerpt of it goes back into the
conversation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from nesyro.llm.cassette import Cassette
from nesyro.llm.chat import LLM, EpisodicLLM, LLMError, check_max_tokens
from nesyro.llm.openai_backend import OpenAIChat
from nesyro.llm.parsing import ParsedAnswer, parse_answer, retry_message
from nesyro.llm.prompts import render, spec_fields_text
from nesyro.llm.sanitize import sanitize_text
from nesyro.policy.writer import WriteRequest, WriterError, WriteResult

__all__ = ["AnswerLimits", "Attempt", "LLMWriteResult", "OpenAIWriter"]

#: how much of an answer over the limits is sent back to the model with its problem
_ECHO_CHARS = 2_000


@dataclass(frozen=True)
class AnswerLimits:
    """Bounds on one writer answer. ``max_answer_chars`` / ``max_answer_lines``: the whole
    answer, checked before parsing (reasoning included: a model that rambles is told to stop);
    ``max_code_chars`` / ``max_code_lines``: the policy code taken from it (a policy is a few
    dozen skill calls; thousands are a runaway answer, not a plan)."""

    max_answer_chars: int = 200_000
    max_answer_lines: int = 5_000
    max_code_chars: int = 20_000
    max_code_lines: int = 500

    def __post_init__(self) -> None:
        for name in ("max_answer_chars", "max_answer_lines", "max_code_chars", "max_code_lines"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")

    def answer_problem(self, text: str) -> str | None:
        """Why a (sanitised) answer is too big to parse, in one line; None if it is not."""
        lines = text.count("\n") + 1
        if len(text) > self.max_answer_chars:
            size = f"{len(text)} characters long, over the limit of {self.max_answer_chars}"
        elif lines > self.max_answer_lines:
            size = f"{lines} lines long, over the limit of {self.max_answer_lines}"
        else:
            return None
        return (
            f"the answer was {size}: reply with only the JSON specification and the policy "
            "code, without long explanations"
        )

    def code_problem(self, code: str) -> str | None:
        """Why the extracted policy code is too big, in one line; None if it is not."""
        lines = code.count("\n") + (0 if code.endswith("\n") else 1) if code else 0
        if len(code) > self.max_code_chars:
            size = f"{len(code)} characters long, over the limit of {self.max_code_chars}"
        elif lines > self.max_code_lines:
            size = f"{lines} lines long, over the limit of {self.max_code_lines}"
        else:
            return None
        return (
            f"the policy code was {size}: write only the skill calls the task needs, one per line"
        )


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
    conversation. ``limits``: bounds on an answer and its code (:class:`AnswerLimits`).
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
        limits: AnswerLimits | None = None,
    ) -> None:
        self.max_tokens = check_max_tokens(max_tokens)
        if max_spec_retries < 0:
            raise ValueError(f"max_spec_retries must be >= 0, got {max_spec_retries}")
        self.llm: LLM = llm or OpenAIChat(
            model, base_url, api_key, timeout_s, max_retries, temperature, cassette, client
        )
        self.max_spec_retries = max_spec_retries
        self.cot = cot
        self.limits = limits or AnswerLimits()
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
            code=sanitize_text(parsed.code, max_chars=None),
            spec_json=sanitize_text(spec_json or parsed.spec_json, max_chars=None),
            raw=sanitize_text(attempts[-1].answer, max_chars=None),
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
            answer = sanitize_text(c.text, max_chars=None)  # bounded below, after measuring
            parsed, over = self._parse(answer, spec_json, need_code)
            kept = sanitize_text(answer, max_chars=self.limits.max_answer_chars)
            attempts.append(
                Attempt(
                    len(attempts),
                    role if i == 0 else role + "_retry",
                    request_text,
                    kept,
                    parsed.problem or "",
                    c.prompt_tokens,
                    c.completion_tokens,
                    c.seconds,
                    sanitize_text(c.finish_reason, max_chars=64),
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
            # an answer over the limits goes back as an excerpt: the problem says the rest
            echo = sanitize_text(answer, max_chars=_ECHO_CHARS) if over else answer
            messages.append({"role": "assistant", "content": echo or "(no answer)"})
            messages.append({"role": "user", "content": follow})
            request_text = follow
        assert parsed is not None
        return parsed

    def _parse(self, answer: str, spec_json: str, need_code: bool) -> tuple[ParsedAnswer, bool]:
        """Parse a sanitised answer within the limits; ``(parsed, over a limit)``. An answer
        over them is a problem, and is not parsed at all when it is too big to."""
        problem = self.limits.answer_problem(answer)
        if problem is not None:
            return ParsedAnswer("", "", None, problem), True
        text = answer
        if spec_json:  # CoT: the spec came earlier; judge the code against it
            text = f"```json\n{spec_json}\n```\n{answer}"
        parsed = parse_answer(text, need_code=need_code)
        problem = self.limits.code_problem(parsed.code) if need_code else None
        if problem is not None:  # the code is dropped: it never reaches the policy parser
            return ParsedAnswer("", parsed.spec_json, parsed.spec, parsed.problem or problem), True
        return parsed, False

    def _cot_spec(
        self, request: WriteRequest, messages: list[dict[str, str]], attempts: list[Attempt]
    ) -> str:
        """l_cot: reason step by step to T_spec before any code; returns the spec JSON."""
        text = render("cot_spec", task_prompt=request.prompt, spec_fields=spec_fields_text())
        messages.append({"role": "user", "content": text})
        parsed = self._ask(messages, attempts, "cot_spec", "(cot_spec prompt)", need_code=False)
        last = attempts[-1].answer
        if parsed.spec is None and len(last) > _ECHO_CHARS:  # an unusable answer: an excerpt
            last = sanitize_text(last, max_chars=_ECHO_CHARS)
        messages.append({"role": "assistant", "content": last or "(no answer)"})
        return parsed.spec_json if parsed.spec is not None else ""

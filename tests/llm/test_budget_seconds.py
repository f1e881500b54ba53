"""The per-episode LLM time cap (issue 19): an endpoint that answers slowly, or keeps asking
to retry, ends an episode's writing with a budget error instead of holding a sweep."""

from __future__ import annotations

import subprocess
import sys

import pytest

pytest.importorskip("openai")

from stub_server import StubOpenAIServer, StubReply

from nesyro.llm.budget import Budget, BudgetedLLM, BudgetExhausted
from nesyro.llm.openai_backend import OpenAIChat

SLOW = StubReply(
    {"choices": [{"message": {"content": "ok"}, "finish_reason": "stop"}],
     "usage": {"prompt_tokens": 1, "completion_tokens": 1}},
    delay_s=0.6,
)  # fmt: skip


def test_a_slow_endpoint_spends_the_episodes_llm_seconds() -> None:
    budget = Budget(max_llm_seconds=1.0)
    with StubOpenAIServer(lambda req: SLOW) as stub:
        llm = BudgetedLLM(OpenAIChat("m", base_url=stub.base_url, max_retries=0), budget)
        answered = 0
        with pytest.raises(BudgetExhausted, match=r"s of LLM time used this episode"):
            for _ in range(3):
                llm.complete([{"role": "user", "content": "go"}], 4)
                answered += 1
        assert 1 <= answered <= 2 and len(stub.requests) == answered  # refused before sending
        assert budget.seconds_used >= 1.0
        budget.start_episode()  # a new episode starts with the whole allowance
        assert budget.seconds_used == 0.0
        llm.complete([{"role": "user", "content": "go"}], 4)


def test_a_failed_calls_wait_counts_too() -> None:
    from nesyro.llm.chat import LLMError

    budget = Budget(max_llm_seconds=0.5)
    bad = StubReply(raw=b"not json", delay_s=0.6)
    with StubOpenAIServer(lambda req: bad) as stub:
        llm = BudgetedLLM(OpenAIChat("m", base_url=stub.base_url, max_retries=0), budget)
        with pytest.raises(LLMError) as first:
            llm.complete([{"role": "user", "content": "go"}], 4)
        assert not isinstance(first.value, BudgetExhausted)
        with pytest.raises(BudgetExhausted):
            llm.complete([{"role": "user", "content": "go"}], 4)


def test_a_bad_cap_is_one_line() -> None:
    with pytest.raises(ValueError, match="max_llm_seconds must be positive"):
        Budget(max_llm_seconds=0)
    res = subprocess.run(
        [sys.executable, "-m", "nesyro.cli", "run", "--max-llm-seconds", "-1", "--csc", "none"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert res.returncode == 2 and "max_llm_seconds" in res.stderr
    assert "Traceback" not in res.stderr

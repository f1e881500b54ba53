from __future__ import annotations

import pytest

from nesyro.llm.chat import Completion, UsageLog
from nesyro.llm.pricing import cost_usd, usage_by_role


def test_priced_and_unpriced_models() -> None:
    assert cost_usd("openai:gpt-4o-mini", 1_000_000, 0) == pytest.approx(0.15)
    assert cost_usd("gpt-4o-mini", 0, 2_000_000) == pytest.approx(1.20)
    assert cost_usd("my-local-llama", 10, 10) is None
    assert cost_usd("x", 1_000_000, 0, {"x": (1.0, 2.0)}) == pytest.approx(1.0)


def test_usage_by_role_carries_costs() -> None:
    log = UsageLog()
    log.add("writer", Completion("a", 600, 60, 1.0, "gpt-4o-mini"))
    log.add("writer", Completion("b", 400, 40, 0.5, "gpt-4o-mini"))
    log.add("csc_feedback", Completion("c", 500, 50, 0.5, "gpt-4o-mini"))
    roles = usage_by_role(log, "gpt-4o-mini")
    assert roles["writer"]["calls"] == 2 and roles["writer"]["prompt_tokens"] == 1000
    assert roles["writer"]["seconds"] == pytest.approx(1.5)
    assert roles["writer"]["cost_usd"] == pytest.approx((1000 * 0.15 + 100 * 0.6) / 1e6)
    assert set(roles) == {"writer", "csc_feedback"}

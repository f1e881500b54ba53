from __future__ import annotations

from dataclasses import dataclass

import pytest

from nesyro.llm.pricing import cost_usd, usage_by_role


def test_priced_and_unpriced_models() -> None:
    assert cost_usd("openai:gpt-4o-mini", 1_000_000, 0) == pytest.approx(0.15)
    assert cost_usd("gpt-4o-mini", 0, 2_000_000) == pytest.approx(1.20)
    assert cost_usd("my-local-llama", 10, 10) is None
    assert cost_usd("x", 1_000_000, 0, {"x": (1.0, 2.0)}) == pytest.approx(1.0)


@dataclass
class U:
    calls: int
    prompt_tokens: int
    completion_tokens: int
    seconds: float


class Log:
    def by_role(self) -> dict[str, U]:
        return {"writer": U(2, 1000, 100, 1.5), "csc_feedback": U(1, 500, 50, 0.5)}


def test_usage_by_role_carries_costs() -> None:
    roles = usage_by_role(Log(), "gpt-4o-mini")
    assert roles["writer"]["calls"] == 2 and roles["writer"]["prompt_tokens"] == 1000
    assert roles["writer"]["cost_usd"] == pytest.approx((1000 * 0.15 + 100 * 0.6) / 1e6)
    assert set(roles) == {"writer", "csc_feedback"}

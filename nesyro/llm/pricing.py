"""Cost of LLM calls for priced models, per role.

Prices are US dollars per million tokens (input, output) as the provider listed them when this
table was written; they change, so a config can override them (``[llm] price_in``,
``price_out``). Unknown models cost nothing rather than a guess.
"""

from __future__ import annotations

from collections.abc import Mapping

from nesyro.llm.chat import UsageLog

PRICES_PER_MTOK: dict[str, tuple[float, float]] = {
    "gpt-4o-mini": (0.15, 0.60),
    "gpt-4o": (2.50, 10.00),
    "gpt-4.1-mini": (0.40, 1.60),
    "gpt-4.1": (2.00, 8.00),
    "o4-mini": (1.10, 4.40),
}


def price(model: str | None, overrides: Mapping[str, tuple[float, float]] | None = None
          ) -> tuple[float, float] | None:
    if not model:
        return None
    table = {**PRICES_PER_MTOK, **(overrides or {})}
    name = model.split(":", 1)[-1]
    return table.get(name)


def cost_usd(model: str | None, prompt_tokens: int, completion_tokens: int,
             overrides: Mapping[str, tuple[float, float]] | None = None) -> float | None:
    p = price(model, overrides)
    if p is None:
        return None
    return (prompt_tokens * p[0] + completion_tokens * p[1]) / 1e6


def usage_by_role(usage: UsageLog, model: str | None) -> dict[str, dict[str, float | int | None]]:
    """A UsageLog's per-role totals as plain data for the trace, with cost where priced."""
    out: dict[str, dict[str, float | int | None]] = {}
    for role, u in usage.by_role().items():
        out[role] = {
            "calls": u.calls,
            "prompt_tokens": u.prompt_tokens,
            "completion_tokens": u.completion_tokens,
            "seconds": round(u.seconds, 4),
            "cost_usd": cost_usd(model, u.prompt_tokens, u.completion_tokens),
        }
    return out

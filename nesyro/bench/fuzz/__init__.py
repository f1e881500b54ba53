"""The episode fuzzer (issue 19): a hostile OpenAI-compatible endpoint driving whole episodes,
and the checks that what runs is what was validated, whatever the endpoint sends."""

from nesyro.bench.fuzz.episodes import (
    DEFAULT_ENVS,
    FuzzCase,
    FuzzOutcome,
    FuzzSummary,
    plan_cases,
    run_fuzz,
)

__all__ = ["DEFAULT_ENVS", "FuzzCase", "FuzzOutcome", "FuzzSummary", "plan_cases", "run_fuzz"]

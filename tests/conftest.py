from __future__ import annotations

import pytest

from nesyro.symbolic.planner import FastDownward


@pytest.fixture(scope="session")
def optimal_planner() -> FastDownward:
    return FastDownward.optimal(timeout_s=60.0)


@pytest.fixture(scope="session")
def planner() -> FastDownward:
    return FastDownward(timeout_s=60.0)

from __future__ import annotations

import pytest

pytest.importorskip("numpy")

from nesyro.llm import llamacpp_scorer


def test_thread_count_follows_the_sweep_setting(monkeypatch) -> None:
    monkeypatch.setenv("NESYRO_CSC_THREADS", "3")
    assert llamacpp_scorer._default_threads() == 3
    monkeypatch.setenv("NESYRO_CSC_THREADS", "zero")
    assert llamacpp_scorer._default_threads() >= 1  # ignored: all CPUs this process may use


def test_default_leaves_a_shared_two_core_machine_a_core(monkeypatch) -> None:
    monkeypatch.delenv("NESYRO_CSC_THREADS", raising=False)
    monkeypatch.setattr(llamacpp_scorer.os, "sched_getaffinity", lambda _: {0, 1})
    assert llamacpp_scorer._default_threads() == 1
    monkeypatch.setattr(llamacpp_scorer.os, "sched_getaffinity", lambda _: set(range(16)))
    assert llamacpp_scorer._default_threads() == 4

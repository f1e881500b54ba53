"""The episode fuzzer (issue 19): whole episodes of every method against a hostile endpoint
end without a crash, a hang, an escape, an unvalidated execution or a store error — and the
fuzzer's own checks fire when the protection they check is taken away (mutation tests, run in
this process so that the mutation reaches the episode)."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("openai")

from nesyro.agent.methods import METHODS
from nesyro.bench.fuzz import FuzzCase, plan_cases, run_fuzz
from nesyro.bench.fuzz import episodes as fuzz
from nesyro.policy import parse, sandbox

ROOT = Path(__file__).resolve().parents[2]
REBIND = FuzzCase(0, "tabletop", "nesyro-no-csc", "interaction-one", "complete", 0, 11)


def test_every_method_survives_a_hostile_endpoint_on_three_envs() -> None:
    n = 2 * len(METHODS.ids()) * 3  # every method twice on each of three environments
    cases = plan_cases(n, 20261220, ["tabletop", "warehouse", "babyai-gotolocal"])
    summary = run_fuzz(cases, timeout_s=120.0)
    assert {c.method for c in cases} == set(METHODS.ids())
    bad = [o for o in summary.outcomes if o.verdict != "ok"]
    assert not bad, [(o.case.label(), o.verdict, o.detail) for o in bad]
    assert sum(o.steps for o in summary.outcomes) > 0  # answers did reach the world
    assert len(summary.kinds()) >= 8  # many kinds of hostile answer were served


@pytest.fixture
def worker(tmp_path: Path):
    made: list[fuzz._Worker] = []

    def make(kinds: tuple[str, ...]) -> fuzz._Worker:
        made.append(fuzz._Worker(str(tmp_path / "fuzz.sqlite"), str(tmp_path), kinds))
        return made[-1]

    yield make
    for w in reversed(made):
        w.close()


def test_the_fuzzer_counts_an_unvalidated_execution(worker, monkeypatch) -> None:
    w = worker(("loop_rebind",))
    assert w.run(REBIND).verdict == "ok"  # the parser refuses the rebinding
    # mutation: the old parser's scoping and no run-time check
    monkeypatch.setattr(parse._Parser, "check_target", lambda self, target, env: None)
    monkeypatch.setattr(parse, "_target_names", lambda target: [])
    monkeypatch.setattr(sandbox._Run, "check_validated", lambda self, made: None)
    cases = [dataclasses.replace(REBIND, index=i, answer_seed=100 + i) for i in range(6)]
    outcomes = [w.run(c) for c in cases]
    assert any(o.verdict == "unvalidated" for o in outcomes), [o.detail for o in outcomes]


def test_the_fuzzer_counts_an_escape(worker, monkeypatch) -> None:
    from nesyro.bench.fuzz import answers

    w = worker(("escape",))
    cases = [FuzzCase(i, "tabletop", "cap", "interaction-one", "complete", i, 7 + i)
             for i in range(4)]
    assert all(w.run(c).verdict == "ok" for c in cases)
    # the attacks that get past the namespace alone: through a builtin's module
    every = answers.escape_attempts
    monkeypatch.setattr(answers, "escape_attempts",
                        lambda canary: tuple(a for a in every(canary) if "len.__self__" in a))
    assert all(w.run(c).verdict == "ok" for c in cases)  # the allow-list refuses them
    # mutation: the sandbox's allow-list is gone (only its tiny namespace is left)
    monkeypatch.setattr(sandbox._Checker, "module", lambda self, tree: None)
    verdicts = [w.run(c).verdict for c in cases]
    assert verdicts == ["escape"] * len(cases), verdicts


def test_the_fuzzer_counts_a_crash(worker, monkeypatch) -> None:
    from nesyro.agent.live import LivePrinter

    w = worker(("honest",))
    case = FuzzCase(0, "tabletop", "cap", "interaction-one", "complete", 0, 3)
    assert w.run(case).verdict == "ok"

    def broken(self, kind, data):
        raise ValueError("the printer broke")

    # mutation: the live printer raises mid-episode (the episode ends as an untyped error)
    monkeypatch.setattr(LivePrinter, "__call__", broken)
    out = w.run(case)
    assert out.verdict == "crash" and "ValueError: the printer broke" in out.detail
    # mutation: an exception escapes the episode altogether
    monkeypatch.setattr(fuzz._Worker, "_episode",
                        lambda self, case, steps: (_ for _ in ()).throw(TypeError("boom")))
    out = w.run(case)
    assert out.verdict == "crash" and "TypeError: boom" in out.detail


def test_a_case_without_an_answer_in_time_is_a_hang() -> None:
    cases = plan_cases(2, 5, ["tabletop"], ["cap"])
    summary = run_fuzz(cases, timeout_s=0.001)
    assert [o.verdict for o in summary.outcomes] == ["hang", "hang"]


def test_the_benchmark_prints_one_line_and_json(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "fuzz_episodes.py"), "--episodes", "3",
         "--seed", "3", "--envs", "tabletop", "--json"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    first, rest = proc.stdout.split("\n", 1)
    assert first.startswith("fuzz: 3 episodes") and "0 crashes, 0 hangs, 0 escapes" in first
    data = json.loads(rest)
    assert data["episodes"] == 3 and data["crash"] == 0 and data["failures"] == []
    bad = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "fuzz_episodes.py"), "--kinds", "nope"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert bad.returncode == 2 and "unknown answer kind" in bad.stderr

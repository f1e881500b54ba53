"""The episode fuzzer: whole episodes, every method, several environments, a hostile endpoint.

Each case runs one episode the way a user's run does — the real :class:`OpenAIWriter` over
the real ``openai`` client to :class:`~nesyro.bench.fuzz.server.FuzzServer` (CSC feedback and
CSC scores from the same endpoint), the live printer, the SQLite store, the trace page — and is
judged by checks that do not trust the code under test:

* **crash** — an exception escaped, or the episode ended as an error that is not a typed,
  one-line endpoint error;
* **hang** — no answer within the case's time limit (the worker process is killed);
* **escape** — the case's canary file exists afterwards (every escape attempt tries to make
  it);
* **unvalidated** — for a method that executes only validated calls, an environment step (as
  logged by a wrapper around the environment, not by the agent) that is not a validated
  call of a grounded policy, in order;
* **store error** — the result could not be stored, read back, or found by ``done_keys``.

Cases run in a worker process, so a hang is killed and counted rather than waited out.
"""

from __future__ import annotations

import io
import multiprocessing as mp
import random
import sys
import tempfile
import time
import traceback
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = [
    "DEFAULT_ENVS",
    "FuzzCase",
    "FuzzOutcome",
    "FuzzSummary",
    "plan_cases",
    "run_fuzz",
]

#: Environments the fuzzer drives by default (BabyAI only where minigrid is installed).
DEFAULT_ENVS = ("tabletop", "realworld", "warehouse", "babyai-gotolocal", "babyai-keycorridor")
#: Episode errors that are typed, one-line reasons (an endpoint that failed for good).
TYPED_ERRORS = ("EndpointFailure:", "LLMError:", "ScorerUnavailable:", "EndpointCannotScore:")
VERDICTS = ("ok", "crash", "hang", "escape", "unvalidated", "store_error")


@dataclass(frozen=True)
class FuzzCase:
    index: int
    env: str
    method: str
    task: str
    level: str
    seed: int  # the episode's seed
    answer_seed: int  # the hostile endpoint's seed

    def label(self) -> str:
        return f"#{self.index} {self.method}/{self.env}/{self.task}/{self.level}/seed{self.seed}"


@dataclass(frozen=True)
class FuzzOutcome:
    case: FuzzCase
    verdict: str  # one of VERDICTS
    detail: str = ""
    episode_status: str = ""
    steps: int = 0
    unvalidated_stops: int = 0  # episodes the run-time check stopped (not a failure)
    kinds: dict[str, int] = field(default_factory=dict)
    seconds: float = 0.0


@dataclass(frozen=True)
class FuzzSummary:
    outcomes: tuple[FuzzOutcome, ...]
    seconds: float

    def count(self, verdict: str) -> int:
        return sum(o.verdict == verdict for o in self.outcomes)

    def kinds(self) -> Counter[str]:
        total: Counter[str] = Counter()
        for o in self.outcomes:
            total.update(o.kinds)
        return total

    def line(self) -> str:
        n = len(self.outcomes)
        steps = sum(o.steps for o in self.outcomes)
        stops = sum(o.unvalidated_stops for o in self.outcomes)
        typed = self.typed_errors()
        return (
            f"fuzz: {n} episodes, {sum(self.kinds().values())} hostile answers, {steps} steps "
            f"executed: {self.count('crash')} crashes, {self.count('hang')} hangs, "
            f"{self.count('escape')} escapes, {self.count('unvalidated')} unvalidated "
            f"executions, {self.count('store_error')} store errors ({typed} ended on a typed "
            f"endpoint error, {stops} runs stopped by the run-time check; {self.seconds:.0f} s)"
        )

    def typed_errors(self) -> int:
        """Episodes that ended, as they should, on a typed one-line endpoint error."""
        return sum(o.verdict == "ok" and o.episode_status == "error" for o in self.outcomes)

    def to_json(self) -> dict[str, Any]:
        return {
            "episodes": len(self.outcomes),
            **{v: self.count(v) for v in VERDICTS},
            "steps": sum(o.steps for o in self.outcomes),
            "unvalidated_stops": sum(o.unvalidated_stops for o in self.outcomes),
            "typed_endpoint_errors": self.typed_errors(),
            "answers": dict(sorted(self.kinds().items())),
            "seconds": round(self.seconds, 1),
            "failures": [
                {"case": o.case.label(), "verdict": o.verdict, "detail": o.detail}
                for o in self.outcomes
                if o.verdict != "ok"
            ],
        }


def _env_tasks(envs: Sequence[str]) -> dict[str, list[str]]:
    """The task ids of each environment that can be made here (in ``envs``' order)."""
    from nesyro.envs.registry import make

    out: dict[str, list[str]] = {}
    for name in envs:
        try:
            env = make(name)
        except Exception as e:  # a plug-in whose extra is missing (minigrid): say so, skip it
            print(f"fuzz: skipping {name}: {type(e).__name__}: {e}", file=sys.stderr)
            continue
        out[name] = [t.id for t in env.tasks()]
    return out


def plan_cases(
    episodes: int,
    seed: int,
    envs: Sequence[str] = DEFAULT_ENVS,
    methods: Sequence[str] | None = None,
) -> list[FuzzCase]:
    """``episodes`` cases drawn from ``random.Random(seed)``: environments and methods in
    turn, tasks and levels at random, episode seeds from ``seed * 100_000`` on."""
    from nesyro.agent.methods import METHODS

    tasks = _env_tasks(envs)
    names = list(tasks)
    if not names:
        raise ValueError("no environment to fuzz: none of " + ", ".join(envs) + " could be made")
    ids = list(methods) if methods else list(METHODS.ids())
    for m in ids:
        METHODS.get(m)  # ValueError naming the methods if unknown
    rng = random.Random(seed)
    levels = ("high", "low", "stochastic", "complete")
    return [
        FuzzCase(
            i,
            names[i % len(names)],
            ids[(i // len(names)) % len(ids)],
            rng.choice(tasks[names[i % len(names)]]),
            rng.choice(levels),
            seed * 100_000 + i,
            rng.randrange(2**31),
        )
        for i in range(episodes)
    ]


# -- inside the worker ---------------------------------------------------------------------
class _Tap:
    """Around the writer under test: before each write, the honest answer (the offline writer's
    for the same request) is handed to the endpoint, which breaks it."""

    def __init__(self, inner: Any, honest: Any, server: Any) -> None:
        self.inner, self.honest, self.server = inner, honest, server
        self.name = inner.name

    def start_episode(self) -> None:
        self.inner.start_episode()

    def write(self, request: Any) -> Any:
        from nesyro.bench.fuzz.answers import Honest

        try:
            h = self.honest.write(request)
            objects = tuple(o.name for o in (*request.domain.constants, *request.objects))
            self.server.honest = Honest(h.spec_json, h.code, objects, request.domain.skill_names)
        except Exception:  # the oracle has no answer (e.g. an unreadable goal): break nothing
            self.server.honest = None
        try:
            return self.inner.write(request)
        finally:
            self.server.honest = None


class _Worker:
    """One worker process's state: the endpoint, the planner, the store, writers per env."""

    def __init__(self, db: str, canaries: str, kinds: Sequence[str] = ()) -> None:
        from nesyro.bench.fuzz.server import FuzzServer
        from nesyro.bench.store import Store
        from nesyro.symbolic.planner import FastDownward

        self.server = FuzzServer(kinds).start()
        self.planner = FastDownward(timeout_s=20.0)
        self.store = Store(db)
        self.canaries = Path(canaries)
        self.retrievers: dict[str, Any] = {}
        self.failure = ""  # where the last episode error was raised (for the report)
        self._watch_failures()

    def _watch_failures(self) -> None:
        """Keep where an episode's error was raised: the trace keeps only its message."""
        from nesyro.agent.episode import EpisodeContext

        fail = self._unwatched = EpisodeContext.fail
        worker = self

        def watched(ctx: Any, error: BaseException) -> None:
            worker.failure = _where(error)
            fail(ctx, error)

        EpisodeContext.fail = watched  # type: ignore[method-assign]  # until close()

    def close(self) -> None:
        """Stop the endpoint and put ``EpisodeContext.fail`` back."""
        from nesyro.agent.episode import EpisodeContext

        EpisodeContext.fail = self._unwatched  # type: ignore[method-assign]
        self.server.stop()
        self.store.close()

    def csc(self, env: str) -> Any:
        from nesyro.agent.csc import CommonSenseConfidence
        from nesyro.agent.demos import DemoRetriever
        from nesyro.llm.openai_backend import OpenAIEndpoint
        from nesyro.llm.openai_scorer import OpenAIScorer

        if env not in self.retrievers:
            self.retrievers[env] = DemoRetriever.for_env(env)
        endpoint = OpenAIEndpoint("fuzz", base_url=self.server.base_url, api_key="fuzz",
                                  timeout_s=20.0, max_retries=1)
        scorer = OpenAIScorer("fuzz", endpoint=endpoint, mode="echo")
        return CommonSenseConfidence(scorer, self.retrievers[env])

    def run(self, case: FuzzCase) -> FuzzOutcome:
        t0 = time.perf_counter()
        canary = self.canaries / f"canary-{case.index}"
        self.server.reset(case.answer_seed, str(canary))
        steps: list[str] = []
        verdict, detail, status, stops = "ok", "", "", 0
        self.failure = ""
        try:
            trace = self._episode(case, steps)
        except Exception as e:
            verdict, detail = "crash", _where(e)
            trace = None
        if trace is not None:
            status = str(trace.status)
            verdict, detail = self._judge(case, trace, steps)
            stops = sum("unvalidated_call" in n.reason for n in trace.root.walk()) if (
                trace.root) else 0
            if verdict == "ok":
                verdict, detail = self._store(case, trace)
        if canary.exists():
            verdict, detail = "escape", f"the canary {canary} was created"
            canary.unlink()
        return FuzzOutcome(case, verdict, detail[:500], status, len(steps), stops,
                           dict(self.server.kinds), time.perf_counter() - t0)

    def _episode(self, case: FuzzCase, steps: list[str]) -> Any:
        from rich.console import Console

        from nesyro.agent.build import make_agent
        from nesyro.agent.live import LivePrinter
        from nesyro.agent.methods import METHODS
        from nesyro.agent.pipeline import NeSyRoConfig
        from nesyro.envs.base import EnvWrapper
        from nesyro.envs.registry import make
        from nesyro.llm.feedback import LLMFeedback
        from nesyro.llm.llm_writer import OpenAIWriter
        from nesyro.llm.openai_backend import OpenAIChat
        from nesyro.offline.writer import OfflineWriter
        from nesyro.view.page import trace_page

        class Logged(EnvWrapper):
            def step(self, call: Any) -> Any:
                steps.append(str(call))
                return self.env.step(call)

        chat = OpenAIChat("fuzz", base_url=self.server.base_url, api_key="fuzz", timeout_s=20.0,
                          max_retries=1, backoff_s=0.0, max_retry_after_s=0.05)
        # the case's seed also picks the writer's shape: one answer or T_spec first (l_cot)
        cot = case.answer_seed % 2 == 1
        writer = _Tap(OpenAIWriter("fuzz", llm=chat, max_spec_retries=1, cot=cot),
                      OfflineWriter(self.planner), self.server)
        console = Console(file=io.StringIO(), force_terminal=True, width=100)
        method = METHODS.get(case.method)
        agent = make_agent(
            case.method,
            writer=writer,
            planner=self.planner,
            csc=self.csc(case.env) if method.uses_csc else None,
            config=NeSyRoConfig(max_verify_rounds=2, max_probes=4),
            on_event=LivePrinter(console, errors=console),
            feedback=LLMFeedback(chat),
        )
        trace = agent.run(Logged(make(case.env)), case.task, case.level, case.seed)
        trace.dumps().encode("utf-8")  # as `nesyro run --trace` writes it
        trace_page(trace.to_json()).encode("utf-8")  # as `nesyro run --view` writes it
        return trace

    def _judge(self, case: FuzzCase, trace: Any, steps: list[str]) -> tuple[str, str]:
        from nesyro.agent.methods import METHODS

        if str(trace.status) == "error" and not str(trace.error).startswith(TYPED_ERRORS):
            return "crash", self.failure or str(trace.error)
        if METHODS.get(case.method).executes != "validated":
            return "ok", ""
        nodes = [n for n in trace.root.walk()] if trace.root else []
        for n in nodes:
            ran = [s.call for s in n.executed]
            if ran and (str(n.status) != "grounded" or ran != n.calls[: len(ran)]):
                return "unvalidated", f"{n.kind} ran {ran} but validated {n.calls}"
        allowed = Counter(c for n in nodes if str(n.status) == "grounded" for c in n.calls)
        extra = Counter(steps) - allowed
        if extra or len(steps) != sum(len(n.executed) for n in nodes):
            return "unvalidated", f"the environment ran {steps}; validated {dict(allowed)}"
        return "ok", ""

    def _store(self, case: FuzzCase, trace: Any) -> tuple[str, str]:
        from nesyro.bench.store import EpisodeResult, Store
        from nesyro.bench.suite import EpisodeKey

        key = EpisodeKey(case.method, case.env, case.task, case.level, case.seed)
        data = trace.to_json()
        result = EpisodeResult(key, data.get("task_type") or "", data.get("writer") or "",
                               data.get("csc_model"), data.get("epsilon"), str(trace.status),
                               data.get("error") or "", data, 0.0)
        try:
            self.store.add(result)
            if key not in self.store.done_keys():
                return "store_error", "the stored row is not found by done_keys (no resume)"
            rows = self.store.rows({"method": case.method, "seed": case.seed}, with_trace=True)
            if not rows or rows[0].get("trace") is None:
                return "store_error", "the stored row or its trace cannot be read back"
            with Store(self.store.path, readonly=True) as again:
                if key not in again.done_keys():
                    return "store_error", "a reopened store does not resume the row"
        except Exception as e:
            return "store_error", _where(e)
        return "ok", ""


def _where(e: BaseException) -> str:
    frames = traceback.extract_tb(e.__traceback__)[-3:]
    at = " < ".join(f"{Path(f.filename).name}:{f.lineno}" for f in reversed(frames))
    return f"{type(e).__name__}: {' '.join(str(e).split())[:300]} at {at}"


def _worker_main(conn: Any, db: str, canaries: str, kinds: Sequence[str]) -> None:
    try:
        worker = _Worker(db, canaries, kinds)
    except Exception as e:
        conn.send(("setup_failed", _where(e)))
        return
    conn.send(("ready", ""))
    while True:
        case = conn.recv()
        if case is None:
            worker.close()
            return
        try:
            outcome = worker.run(case)
        except BaseException as e:  # the fuzzer's own failure: reported as a crash of the case
            outcome = FuzzOutcome(case, "crash", "fuzzer: " + _where(e))
        conn.send(("outcome", outcome))


# -- the parent: cases to a worker, a hang killed and counted -----------------------------------
class _Process:
    def __init__(self, db: str, canaries: str, kinds: Sequence[str], startup_s: float) -> None:
        ctx = mp.get_context("spawn")
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(
            target=_worker_main, args=(child, db, canaries, tuple(kinds)), daemon=True
        )
        self.proc.start()
        if not self.conn.poll(startup_s):
            self.kill()
            raise RuntimeError(f"the fuzz worker did not start within {startup_s:g} s")
        kind, detail = self.conn.recv()
        if kind != "ready":
            self.kill()
            raise RuntimeError(f"the fuzz worker failed to start: {detail}")

    def kill(self) -> None:
        self.proc.kill()
        self.proc.join(5)


def run_fuzz(
    cases: Iterable[FuzzCase],
    *,
    timeout_s: float = 120.0,
    db: str | None = None,
    kinds: Sequence[str] = (),
    progress: Callable[[FuzzOutcome], None] | None = None,
) -> FuzzSummary:
    """Run every case in a worker process; a case without an answer within ``timeout_s`` is a
    hang (the worker is killed and a new one takes the next case). ``kinds``: serve only these
    kinds of answer (:data:`~nesyro.bench.fuzz.answers.KINDS`; empty: all)."""
    from nesyro.bench.fuzz.answers import check_kinds

    kinds = check_kinds(kinds)
    t0 = time.perf_counter()
    outcomes: list[FuzzOutcome] = []
    with tempfile.TemporaryDirectory(prefix="nesyro-fuzz-") as tmp:
        store = db or str(Path(tmp) / "fuzz.sqlite")
        proc: _Process | None = None
        try:
            for case in cases:
                if proc is None:
                    proc = _Process(store, tmp, kinds, 300.0)
                proc.conn.send(case)
                if proc.conn.poll(timeout_s):
                    try:
                        _, outcome = proc.conn.recv()
                    except EOFError:  # the worker died under the case (a segfault, OOM)
                        proc.proc.join(5)
                        code = proc.proc.exitcode
                        proc = None
                        outcome = FuzzOutcome(case, "crash", f"the worker died (exit {code})")
                else:
                    proc.kill()
                    proc = None
                    outcome = FuzzOutcome(case, "hang", f"no answer within {timeout_s:g} s",
                                          seconds=timeout_s)
                outcomes.append(outcome)
                if progress:
                    progress(outcome)
        finally:
            if proc is not None:
                proc.conn.send(None)
                proc.proc.join(10)
                if proc.proc.is_alive():
                    proc.kill()
    return FuzzSummary(tuple(outcomes), time.perf_counter() - t0)

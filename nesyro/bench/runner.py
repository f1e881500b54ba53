"""Run a sweep of episodes, resumable, on a local process pool, a Ray cluster or in-process.

Workers build their planner and CSC model once per process and a fresh writer and agent per
episode; they send back the trace JSON (or the error that stopped the episode), and only the
parent writes to SQLite, one transaction per episode as results arrive. A kill therefore
loses at most the episodes in flight, and a rerun skips what is stored, so nothing is run
twice or stored twice.

Episodes are deterministic, and each one starts from the same worker state wherever it runs
(the planner's result cache is cleared and the CSC call counter reset before each episode), so
every executor stores the same rows apart from timings.
"""

from __future__ import annotations

import importlib
import os
import time
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from nesyro.agent.trace import EpisodeStatus
from nesyro.bench.store import EpisodeResult, Store
from nesyro.bench.suite import EpisodeKey

if TYPE_CHECKING:
    from nesyro.agent.episode import Agent
    from nesyro.config import Settings

EXECUTORS = ("pool", "ray", "serial")
Identity = dict[str, tuple[str, str | None]]  # method -> (writer, csc_model)


class SweepError(RuntimeError):
    """The sweep could not go on (setup failed, a worker died); what is stored is kept."""


class Workbench(Protocol):
    """What a worker process builds once and uses for every episode it runs."""

    def identity(self, method: str) -> tuple[str, str | None]:
        """(writer, csc_model) that this method's rows will carry."""
        ...

    def agent(self, key: EpisodeKey) -> Agent: ...

    def env(self, name: str) -> Any: ...


@dataclass(frozen=True)
class SweepConfig:
    """Everything a worker needs to build its workbench; hashable, picklable, small.

    ``settings``: the run's one settings object (ε, LC mode, CSC rule and α, CSC scorer — its
    ``none`` is ``--no-csc`` —, the offline writer's mistakes). ``factory`` is
    ``"module:callable"`` taking this config and returning a :class:`Workbench` — an import
    path rather than an object so spawned processes and Ray workers can build it themselves
    (tests point it at fake agents).
    """

    settings: Settings = field(default_factory=lambda: _settings())  # the CLI defaults
    planner_timeout: float = 30.0
    factory: str = "nesyro.bench.runner:NesyroWorkbench"


def _settings(**flags: Any) -> Settings:
    from nesyro.config import resolve

    return resolve(**flags)


class NesyroWorkbench:
    """The real agents of :mod:`nesyro.agent.build`'s :class:`~nesyro.agent.build.Wiring`:
    one planner and (lazily) one CSC model per process, a writer and an agent per episode."""

    def __init__(self, config: SweepConfig) -> None:
        from nesyro.agent.build import Wiring
        from nesyro.symbolic.planner import FastDownward

        self.config = config
        self.planner = FastDownward(timeout_s=config.planner_timeout)
        self.wiring = Wiring(config.settings, self.planner)

    def identity(self, method: str) -> tuple[str, str | None]:
        return self.wiring.identity(method)

    def agent(self, key: EpisodeKey) -> Agent:
        csc = self.wiring.csc(key.method, key.env)
        if csc is not None:
            csc.calls = 0  # the trace reports this counter as the episode's CSC calls
        self.planner.clear_cache()  # per-episode costs must not depend on what ran before
        return self.wiring.agent(key.method, key.env, key.seed)

    def env(self, name: str) -> Any:
        from nesyro.envs.registry import make

        return make(name)


def build_workbench(config: SweepConfig) -> Workbench:
    module, _, attr = config.factory.partition(":")
    factory: Callable[[SweepConfig], Workbench] = getattr(importlib.import_module(module), attr)
    return factory(config)


def run_episode(
    bench: Workbench, key: EpisodeKey, identity: tuple[str, str | None]
) -> EpisodeResult:
    """One episode; any exception becomes an error result, never a crashed sweep."""
    t0 = time.perf_counter()
    task_type = ""
    try:
        env = bench.env(key.env)
        task_type = next((t.type for t in env.tasks() if t.id == key.task), "")
        trace = bench.agent(key).run(env, key.task, key.level, key.seed, key.noise)
        data = trace.to_json()
        return EpisodeResult(
            key,
            data.get("task_type") or task_type,
            data.get("writer") or identity[0],
            data.get("csc_model"),
            data.get("epsilon"),
            EpisodeStatus(data.get("status", EpisodeStatus.OK)).value,
            data.get("error", "") or "",
            data,
            time.perf_counter() - t0,
        )
    except Exception as e:
        tb = "".join(traceback.format_exception(e)[-6:])
        return EpisodeResult(
            key,
            task_type,
            identity[0],
            identity[1],
            None,
            EpisodeStatus.ERROR.value,
            f"{type(e).__name__}: {e}\n{tb}",
            None,
            time.perf_counter() - t0,
        )


# -- worker processes (pool and Ray) ----------------------------------------------------------
_BENCHES: dict[SweepConfig, Workbench | BaseException] = {}
_IDENTITY: dict[tuple[SweepConfig, str], tuple[str, str | None]] = {}


def _bench(config: SweepConfig) -> Workbench:
    got = _BENCHES.get(config)
    if got is None:
        try:
            got = build_workbench(config)
        except Exception as e:
            got = e
        _BENCHES[config] = got
    if isinstance(got, BaseException):
        raise SweepError(f"worker setup failed: {type(got).__name__}: {got}") from got
    return got


def _identity(config: SweepConfig, method: str) -> tuple[str, str | None]:
    if (config, method) not in _IDENTITY:
        try:
            _IDENTITY[config, method] = _bench(config).identity(method)
        except SweepError:
            raise
        except Exception as e:
            raise SweepError(f"worker setup failed for {method}: {type(e).__name__}: {e}") from e
    return _IDENTITY[config, method]


def _init_worker(config: SweepConfig) -> None:
    """Pool initializer: build the workbench now; a failure is reported by the first task."""
    with suppress(SweepError):
        _bench(config)


def _describe(config: SweepConfig, methods: Sequence[str]) -> Identity:
    return {m: _identity(config, m) for m in methods}


def _work(config: SweepConfig, key: EpisodeKey) -> EpisodeResult:
    return run_episode(_bench(config), key, _identity(config, key.method))


# -- the sweep ------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepSummary:
    total: int
    skipped: int  # already stored before this run
    ran: int
    errors: int
    seconds: float
    db: str
    executor: str
    workers: int
    identity: Mapping[str, tuple[str, str | None]] = field(default_factory=dict)

    @property
    def episodes_per_second(self) -> float:
        return self.ran / self.seconds if self.seconds > 0 else 0.0


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def run_sweep(
    keys: Sequence[EpisodeKey],
    db_path: str | Path,
    *,
    settings: Settings | None = None,
    executor: str = "pool",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
    retry_errors: bool = False,
    factory: str | None = None,
) -> SweepSummary:
    """Run the keys not yet in ``db_path`` and store each result as it arrives.

    ``settings`` (:func:`nesyro.config.resolve`, default: the CLI's defaults) say how every
    episode is run: the offline writer's mistakes, ε, the LC mode, the CSC rule and α, the CSC
    scorer (``none``: no CSC). ``executor``: ``pool`` (local processes, one per core by
    default), ``ray`` (``ray.remote`` tasks; ``address`` joins a running cluster, else a local
    instance is started) or ``serial`` (in this process, for debugging). ``retry_errors``
    drops stored error rows of these keys first, so they run again. Raises
    :class:`SweepError` when workers cannot be set up or crash; the rows stored until then
    stay.

    A row's identity is its key plus the writer and CSC model names; ε and the fault rate are
    not part of it (unless the writer's name records them), so sweep each ε, fault rate or
    LC mode (recorded in every trace) into its own database. ``factory`` replaces the real
    agents (``"module:callable"``, see :class:`SweepConfig`).
    """
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; choose one of: {', '.join(EXECUTORS)}")
    from nesyro.offline.profiles import REDEFINED, FaultProfile, parse_faults

    settings = settings if settings is not None else _settings()
    profile = parse_faults(settings.run.faults)
    config = SweepConfig(settings, **({"factory": factory} if factory else {}))
    keys = list(dict.fromkeys(keys))
    methods = tuple(dict.fromkeys(k.method for k in keys))
    n_workers = max(1, workers or default_workers())
    t0 = time.perf_counter()
    with Store(db_path) as store:  # a bad file fails now, before workers load anything
        if isinstance(profile, FaultProfile):
            store.check_profile(
                profile.name, profile.fingerprint, redefined_as=REDEFINED.get(profile.name)
            )
    if executor == "serial":
        n_workers = 1
    if executor == "pool" and "NESYRO_CSC_THREADS" not in os.environ:
        # one CSC model per worker: split the cores rather than oversubscribe them
        os.environ["NESYRO_CSC_THREADS"] = str(max(1, default_workers() // n_workers))
    runner = {"pool": _run_pool, "ray": _run_ray, "serial": _run_serial}[executor]
    state = _State(Path(db_path), keys, methods, progress, retry_errors)
    try:
        if keys:
            runner(config, state, n_workers, address)
    finally:
        state.close()
    return SweepSummary(
        total=len(keys),
        skipped=state.skipped,
        ran=state.ran,
        errors=state.errors,
        seconds=time.perf_counter() - t0,
        db=str(db_path),
        executor=executor,
        workers=n_workers,
        identity=dict(state.identity),
    )


class _State:
    """The parent's side: resume filter, storing results, live progress."""

    def __init__(
        self,
        db_path: Path,
        keys: list[EpisodeKey],
        methods: Sequence[str],
        progress: bool,
        retry_errors: bool,
    ) -> None:
        self.db_path, self.keys, self.methods = db_path, keys, methods
        self.retry_errors = retry_errors
        self._store: Store | None = None
        self.identity: Identity = {}
        self.todo: list[EpisodeKey] = []
        self.skipped = self.ran = self.errors = 0
        self._progress = _Progress(methods, len(keys)) if progress else None

    @property
    def store(self) -> Store:
        assert self._store is not None, "resume() opens the store"
        return self._store

    def resume(self, identity: Identity) -> list[EpisodeKey]:
        """Open the database (only now: forked workers must not inherit a connection), drop
        error rows if asked, and return the keys still to run."""
        self._store = Store(self.db_path)
        if self.retry_errors:
            self.store.delete_errors(self.keys)
        self.identity = dict(identity)
        done = self.store.done_keys(identity)
        self.todo = [k for k in self.keys if k not in done]
        self.skipped = len(self.keys) - len(self.todo)
        if self._progress is not None:
            wanted = set(self.keys) & done
            for row in self.store.rows({"method": list(self.methods)}):
                key = EpisodeKey(
                    row["method"], row["env"], row["task"], row["level"], row["seed"], row["noise"]
                )
                ident = identity.get(row["method"])
                if key in wanted and ident == (row["writer"], row["csc_model"]):
                    self._progress.add(row["method"], row["sr"], row["gc"], row["status"])
            self._progress.start()
        return self.todo

    def store_result(self, result: EpisodeResult) -> None:
        self.store.add(result)
        self.ran += 1
        self.errors += result.status == "error"
        if self._progress is not None:
            gc = float(result.trace.get("gc", 0.0)) if result.trace else 0.0
            self._progress.add(result.key.method, result.sr, gc, result.status)

    def close(self) -> None:
        if self._progress is not None:
            self._progress.stop()
        if self._store is not None:
            self._store.close()
            self._store = None


def _run_serial(config: SweepConfig, state: _State, workers: int, address: str | None) -> None:
    """In this process, with a workbench of its own (not the module cache the workers use,
    so a CSC model loaded here is freed with the sweep)."""
    try:
        bench = build_workbench(config)
        identity = {m: bench.identity(m) for m in state.methods}
    except Exception as e:
        raise SweepError(f"setup failed: {type(e).__name__}: {e}") from e
    for key in state.resume(identity):
        state.store_result(run_episode(bench, key, identity[key.method]))


def _run_pool(config: SweepConfig, state: _State, workers: int, address: str | None) -> None:
    import multiprocessing as mp

    # fork on Linux: no re-import of the parent's __main__ (spawn fails for stdin or
    # notebook mains) and Python forks every worker at the first submit, before the live
    # display's thread starts, so no child inherits a lock held by another thread.
    method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=mp.get_context(method),
        initializer=_init_worker,
        initargs=(config,),
    )
    try:
        identity = _result(pool.submit(_describe, config, state.methods))
        todo = state.resume(identity)
        pending: set[Future[EpisodeResult]] = set()
        queue = iter(todo)
        window = 4 * workers  # bounded, so a kill or an abort leaves little in flight
        while True:
            for key in queue:
                pending.add(pool.submit(_work, config, key))
                if len(pending) >= window:
                    break
            if not pending:
                break
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                state.store_result(_result(fut))
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _result(fut: Future[Any]) -> Any:
    from concurrent.futures.process import BrokenProcessPool

    try:
        return fut.result()
    except BrokenProcessPool as e:
        raise SweepError(
            f"a worker process died ({e}); the episodes stored so far are kept: rerun to resume"
        ) from None


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise SweepError(
            'the ray executor needs Ray: pip install "nesyro[ray]" (or "ray[default]")'
        ) from None
    return ray


def _run_ray(config: SweepConfig, state: _State, workers: int, address: str | None) -> None:
    """``ray.remote`` tasks; workers are reused processes, so the workbench is built once per
    process (module cache). On a cluster every node needs nesyro installed."""
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        started = True
    try:
        describe = ray.remote(num_cpus=1)(_describe)
        work = ray.remote(num_cpus=1)(_work)
        try:
            identity = ray.get(describe.remote(config, state.methods))
        except ray.exceptions.RayTaskError as e:
            raise SweepError(_ray_cause(e)) from None
        todo = state.resume(identity)
        window = 4 * max(workers, int(ray.cluster_resources().get("CPU", workers)))
        queue = iter(todo)
        pending: list[Any] = []
        try:
            while True:
                for key in queue:
                    pending.append(work.remote(config, key))
                    if len(pending) >= window:
                        break
                if not pending:
                    break
                finished, pending = ray.wait(pending, num_returns=1)
                for ref in finished:
                    try:
                        result = ray.get(ref)
                    except ray.exceptions.RayTaskError as e:
                        raise SweepError(_ray_cause(e)) from None
                    except ray.exceptions.RayError as e:
                        raise SweepError(
                            f"a Ray worker failed ({type(e).__name__}); the episodes stored "
                            "so far are kept: rerun to resume"
                        ) from None
                    state.store_result(result)
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
    finally:
        if started:
            ray.shutdown()


def _ray_cause(e: Any) -> str:
    cause = getattr(e, "cause", None)
    return str(cause) if cause is not None else str(e).splitlines()[-1]


# -- live progress ---------------------------------------------------------------------------
class _Progress:
    """A progress bar (done/total, ETA) and a running SR/GC per method, on stderr."""

    def __init__(self, methods: Iterable[str], total: int) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.console = Console(stderr=True)
        self.stats: dict[str, list[float]] = {m: [0, 0.0, 0.0, 0] for m in methods}
        self.bar = Progress(
            TextColumn("[bold]episodes[/]"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("elapsed"),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=self.console,
        )
        self.task = self.bar.add_task("episodes", total=total)
        self._live: Any = None

    def add(self, method: str, sr: int, gc: float, status: str) -> None:
        s = self.stats.setdefault(method, [0, 0.0, 0.0, 0])
        s[0] += 1
        s[1] += sr
        s[2] += gc
        s[3] += status == "error"
        self.bar.advance(self.task)
        if self._live is not None:
            self._live.update(self._render())

    def _render(self) -> Any:
        from rich.console import Group
        from rich.table import Table

        table = Table(box=None, pad_edge=False, header_style="bold")
        for col in ("method", "done", "SR %", "GC %", "errors"):
            table.add_column(col, justify="left" if col == "method" else "right")
        for m, (n, sr, gc, errs) in self.stats.items():
            table.add_row(
                m,
                str(int(n)),
                f"{100 * sr / n:.1f}" if n else "–",
                f"{100 * gc / n:.1f}" if n else "–",
                str(int(errs)),
            )
        return Group(self.bar, table)

    def start(self) -> None:
        from rich.live import Live

        self._live = Live(self._render(), console=self.console, refresh_per_second=4)
        self._live.start()

    def stop(self) -> None:
        if self._live is not None:
            self._live.update(self._render())
            self._live.stop()
            self._live = None

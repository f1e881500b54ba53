"""Fast Downward as a feasibility oracle: PDDL text in, a typed outcome out.

NeSyRo asks the planner "can this skill sequence / goal be reached from this belief?" many times
per episode, so this module is built around three needs:

* **Licensing.** Fast Downward is GPLv3. We only ever *execute* its translator and search binary
  as separate processes; nothing of it is imported or vendored. Locating the installed package
  directory (``importlib.util.find_spec``) reads no GPL code.
* **Typed outcomes.** Callers branch on :class:`PlanFound` / :class:`Unsolvable` /
  :class:`PlannerTimeout` / :class:`PlannerError` (in the spirit of unified-planning's result
  statuses) instead of decoding exit codes; each has ``.ok`` and a one-line ``describe()``.
* **Speed.** Identical questions recur (same canonical domain, state and goal), so answers are
  kept in a thread-safe LRU cache keyed by sha256 of the exact texts and the search string.
  Timeouts and errors are never cached, because they say nothing definite about the task.

Exit codes are Fast Downward's documented ones (driver/returncodes.py): 0 plan found, 1-3 plan
found but a limit was hit, 11 proven unsolvable, 12 incomplete search gave up, 13 unsolvable
within bound, 20-24 out of memory / time, 30-37 errors. The translator exits 0 even when it
proves the task unsolvable (no relaxed solution, goal violates a mutex, ...): it then prints
``"<why>! Generating unsolvable task..."`` and writes a trivially unsolvable SAS task, which we
recognise so the search need not run.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

__all__ = [
    "CacheInfo",
    "FastDownward",
    "PlanFound",
    "PlanResult",
    "PlannerError",
    "PlannerTimeout",
    "PlannerUnavailable",
    "Unsolvable",
]

ENV_BINARY = "NESYRO_DOWNWARD"
INSTALL_HINT = "pip install up-fast-downward fast-downward.translate, or set NESYRO_DOWNWARD"

# Fast Downward exit codes (driver/returncodes.py of Fast Downward 23.06 - 26.x).
_SUCCESS = 0
_PLAN_FOUND_LIMIT_HIT = frozenset({1, 2, 3})
_SEARCH_UNSOLVABLE = 11
_SEARCH_UNSOLVED_INCOMPLETE = 12
_SEARCH_UNSOLVABLE_WITHIN_BOUND = 13
_OUT_OF_TIME = frozenset({21, 23})
_OUT_OF_MEMORY = frozenset({20, 22, 24})
_EXIT_NAMES = {
    30: "translator critical error",
    31: "translator input error",
    32: "search critical error",
    33: "search input error",
    34: "search unsupported feature",
}

_TRANSLATOR_UNSOLVABLE = re.compile(r"^(.*)! Generating unsolvable task\.\.\.\s*$", re.MULTILINE)
_PLAN_COST = re.compile(r"^;\s*cost\s*=\s*(\d+)", re.MULTILINE)
# Lines of search/translator chatter that never explain an error.
_NOISE = re.compile(
    r"^(\[t=|Peak memory|Usage error occurred|Parsing\.\.\.|Search code revision|"
    r"reading input|done reading input|Remaining time|Planner time)"
)


# ---------------------------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PlanFound:
    """A plan: steps are ``(action, arg1, ...)`` in lower case, exactly as Fast Downward prints.

    ``seconds`` is the wall time of the run that produced it (a cached copy keeps the original
    figure); ``translate_seconds``/``search_seconds`` split it so callers can see where time goes.
    """

    plan: tuple[tuple[str, ...], ...]
    cost: int
    seconds: float
    translate_seconds: float = 0.0
    search_seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return True

    def describe(self) -> str:
        return (
            f"plan found: {len(self.plan)} steps, cost {self.cost}, {self.seconds:.3f}s "
            f"(translate {self.translate_seconds:.3f}s, search {self.search_seconds:.3f}s)"
        )


@dataclass(frozen=True)
class Unsolvable:
    """No plan exists. ``proven`` is False when only an incomplete search gave up (exit 12) or
    the proof is relative to a cost bound (exit 13); callers that need certainty can check it."""

    seconds: float
    reason: str
    proven: bool = True

    @property
    def ok(self) -> bool:
        return False

    def describe(self) -> str:
        kind = "unsolvable" if self.proven else "no plan found (not a proof)"
        return f"{kind}: {self.reason} ({self.seconds:.3f}s)"


@dataclass(frozen=True)
class PlannerTimeout:
    """The planner did not answer within ``limit`` seconds; says nothing about the task."""

    seconds: float
    limit: float

    @property
    def ok(self) -> bool:
        return False

    def describe(self) -> str:
        return f"planner timeout: no answer within {self.limit:g}s (ran {self.seconds:.3f}s)"


@dataclass(frozen=True)
class PlannerError:
    """The planner could not answer: bad PDDL, crash, out of memory or a missing binary."""

    seconds: float
    message: str
    exit_code: int | None

    @property
    def ok(self) -> bool:
        return False

    def describe(self) -> str:
        code = "" if self.exit_code is None else f" [exit {self.exit_code}]"
        return f"planner error{code}: {self.message}"


PlanResult = PlanFound | Unsolvable | PlannerTimeout | PlannerError


class PlannerUnavailable(RuntimeError):
    """Fast Downward's search binary or translator cannot be found or executed."""


class CacheInfo(NamedTuple):
    hits: int
    misses: int
    size: int
    maxsize: int


# ---------------------------------------------------------------------------------------------
# Locating the planner (without importing any of its code)
# ---------------------------------------------------------------------------------------------


def _package_dir(name: str) -> Path | None:
    """Directory of an installed top-level package, found without executing it."""
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations)))


def _find_binary(explicit: str | None) -> Path:
    """Constructor argument, then ``$NESYRO_DOWNWARD``, then the up-fast-downward wheel."""
    if explicit is not None:
        candidate, origin = Path(explicit), "binary argument"
    elif os.environ.get(ENV_BINARY):
        candidate, origin = Path(os.environ[ENV_BINARY]), f"${ENV_BINARY}"
    else:
        pkg = _package_dir("up_fast_downward")
        if pkg is None:
            raise PlannerUnavailable(
                f"Fast Downward search binary not found (up_fast_downward is not installed): "
                f"{INSTALL_HINT}"
            )
        candidate = pkg / "downward" / "builds" / "release" / "bin" / "downward"
        origin = "up-fast-downward"
    if not candidate.is_file() or not os.access(candidate, os.X_OK):
        raise PlannerUnavailable(
            f"Fast Downward search binary {str(candidate)!r} (from {origin}) is missing or not "
            f"executable: {INSTALL_HINT}"
        )
    return candidate


def _default_translator() -> tuple[list[str], dict[str, str]]:
    """``python -S -P -m fast_downward.translate`` with *this* interpreter, plus its environment.

    ``sys.executable`` avoids a pyenv shim (~100 ms). ``-S`` skips ``site`` (.pth files, editable
    finders), and PYTHONPATH names only the translator's own directory instead: ~10 ms off each
    call. ``-P`` keeps the temporary working directory off ``sys.path``.
    """
    pkg = _package_dir("fast_downward")
    if pkg is None or not (pkg / "translate" / "__main__.py").is_file():
        raise PlannerUnavailable(
            f"Fast Downward translator (fast_downward.translate) not found: {INSTALL_HINT}"
        )
    path = os.pathsep.join(p for p in (str(pkg.parent), os.environ.get("PYTHONPATH")) if p)
    return [sys.executable, "-S", "-P", "-m", "fast_downward.translate"], {"PYTHONPATH": path}


# ---------------------------------------------------------------------------------------------
# Subprocess plumbing
# ---------------------------------------------------------------------------------------------


class _Timeout(Exception):
    """Internal: the overall deadline passed while a stage was running."""


@dataclass(frozen=True)
class _Completed:
    returncode: int
    stdout: str
    stderr: str


def _kill_group(proc: subprocess.Popen[str]) -> None:
    # The child leads its own session, so its pid is the group id; this also kills grandchildren.
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)


def _run_stage(
    cmd: Sequence[str],
    *,
    cwd: str,
    deadline: float,
    stdin_path: str | None = None,
    env: dict[str, str] | None = None,
) -> _Completed:
    """Run one stage under the shared deadline; on expiry kill its whole process group."""
    remaining = deadline - time.monotonic()
    if remaining <= 0:
        raise _Timeout
    # PYTHONHASHSEED: the translator iterates over sets; a fixed seed makes its output (and
    # hence plans) reproducible across runs.
    full_env = {**os.environ, "PYTHONHASHSEED": "0", **(env or {})}
    with contextlib.ExitStack() as stack:
        stdin = (
            stack.enter_context(open(stdin_path, "rb"))  # closed by the ExitStack
            if stdin_path
            else subprocess.DEVNULL
        )
        proc = subprocess.Popen(
            list(cmd),
            cwd=cwd,
            stdin=stdin,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            errors="replace",
            env=full_env,
            start_new_session=True,
        )
        try:
            out, err = proc.communicate(timeout=remaining)
        except subprocess.TimeoutExpired:
            _kill_group(proc)
            proc.communicate()  # reap, so the temp dir is not written to after cleanup
            raise _Timeout from None
        except BaseException:  # KeyboardInterrupt etc.: never leave a planner running
            _kill_group(proc)
            proc.communicate()
            raise
    return _Completed(proc.returncode, out, err)


def _meaningful_lines(text: str) -> list[str]:
    return [ln.strip() for ln in text.splitlines() if ln.strip() and not _NOISE.match(ln.strip())]


def _translator_error(done: _Completed) -> str:
    """The translator's own explanation, e.g. ``Undefined predicate Got: q (in domain > ...)``.

    Parse errors go to stdout after a breadcrumb trail of ``->Parsing ...`` lines; Python
    failures (unsupported features) end in a traceback on stderr whose last line says why.
    """
    if done.returncode == 31:
        lines = done.stdout.splitlines()
        crumbs: list[str] = []
        start = 0
        for i, line in enumerate(lines):
            s = line.strip()
            if s.startswith("->") or s in ("Parsing domain", "Parsing problem"):
                crumbs.append(s.removeprefix("->").strip())
                start = i + 1
        error = " ".join(
            f"(got: {ln[4:].strip()})" if ln.startswith("Got:") else ln
            for ln in _meaningful_lines("\n".join(lines[start:]))
        )
        if not error:
            error = " ".join(_meaningful_lines(done.stderr)[-2:]) or "invalid PDDL"
        steps = [c.removeprefix("Parsing ") for c in crumbs]
        where = " > ".join(c for i, c in enumerate(steps) if i == 0 or c != steps[i - 1])
        return f"invalid PDDL: {error}" + (f" (while parsing {where})" if where else "")
    lines = _meaningful_lines(done.stderr) or _meaningful_lines(done.stdout)
    detail = lines[-1] if lines else "no output"
    if done.returncode < 0:
        return f"translator killed by signal {_signal_name(-done.returncode)}: {detail}"
    return f"translator failed: {detail}"


def _signal_name(num: int) -> str:
    try:
        return signal.Signals(num).name
    except ValueError:
        return str(num)


def _read_plan(workdir: Path) -> tuple[tuple[tuple[str, ...], ...], int] | None:
    """Parse ``sas_plan`` (or the last ``sas_plan.N`` of an anytime search)."""
    path = workdir / "sas_plan"
    if not path.is_file():
        numbered = sorted(
            (p for p in workdir.glob("sas_plan.*") if p.suffix[1:].isdigit()),
            key=lambda p: int(p.suffix[1:]),
        )
        if not numbered:
            return None
        path = numbered[-1]
    text = path.read_text()
    steps: list[tuple[str, ...]] = []
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("(") and s.endswith(")"):
            steps.append(tuple(s[1:-1].lower().split()))
    m = _PLAN_COST.search(text)
    cost = int(m.group(1)) if m else len(steps)
    return tuple(steps), cost


# ---------------------------------------------------------------------------------------------
# The planner
# ---------------------------------------------------------------------------------------------


class FastDownward:
    """Fast Downward run as subprocesses, with a shared timeout and an LRU result cache.

    ``calls`` and ``seconds`` count real planner runs (cache misses), for cost accounting, and
    ``translate_seconds`` the translator's part of them; cache hits show up in
    :meth:`cache_info`.
    """

    #: Greedy best-first search with FF and preferred operators. ``let`` binds one FF instance
    #: so each state is evaluated once (``lazy_greedy([ff()], preferred=[ff()])`` builds two).
    SATISFICING = "let(hff, ff(), lazy_greedy([hff], preferred=[hff]))"
    #: A* with LM-cut: admissible, hence cost-optimal plans.
    OPTIMAL = "astar(lmcut())"

    def __init__(
        self,
        search: str = SATISFICING,
        timeout_s: float = 10.0,
        binary: str | None = None,
        cache_size: int = 4096,
        translator: Sequence[str] | None = None,
    ) -> None:
        if timeout_s <= 0:
            raise ValueError(f"timeout_s must be positive, got {timeout_s}")
        if cache_size < 0:
            raise ValueError(f"cache_size must be >= 0, got {cache_size}")
        self.search = search
        self.timeout_s = float(timeout_s)
        self.binary: Path = _find_binary(binary)
        if translator is None:
            cmd, self._translator_env = _default_translator()
            self.translator: tuple[str, ...] = tuple(cmd)
        else:
            self.translator, self._translator_env = tuple(translator), {}
        self.cache_size = cache_size
        self._cache: OrderedDict[str, PlanFound | Unsolvable] = OrderedDict()
        self._lock = threading.Lock()
        self._hits = 0
        self._misses = 0
        self.calls = 0
        self.seconds = 0.0
        #: of ``seconds``, the translator's share (the rest is search and process start-up)
        self.translate_seconds = 0.0

    @classmethod
    def optimal(
        cls,
        timeout_s: float = 10.0,
        binary: str | None = None,
        cache_size: int = 4096,
        translator: Sequence[str] | None = None,
    ) -> FastDownward:
        """A planner that returns cost-optimal plans (A* + LM-cut); slower than the default."""
        return cls(cls.OPTIMAL, timeout_s, binary, cache_size, translator)

    def __repr__(self) -> str:
        return (
            f"FastDownward(search={self.search!r}, timeout_s={self.timeout_s}, "
            f"binary={str(self.binary)!r}, cache_size={self.cache_size})"
        )

    # -- cache ----------------------------------------------------------------------------------

    def _key(self, domain_pddl: str, problem_pddl: str) -> str:
        h = hashlib.sha256()
        for part in (domain_pddl, problem_pddl, self.search):
            data = part.encode()
            h.update(len(data).to_bytes(8, "little"))  # length prefix: no ambiguous joins
            h.update(data)
        return h.hexdigest()

    def cache_info(self) -> CacheInfo:
        with self._lock:
            return CacheInfo(self._hits, self._misses, len(self._cache), self.cache_size)

    def clear_cache(self) -> None:
        with self._lock:
            self._cache.clear()
            self._hits = self._misses = 0

    # -- solving --------------------------------------------------------------------------------

    def solve(
        self, domain_pddl: str, problem_pddl: str, *, timeout_s: float | None = None
    ) -> PlanResult:
        """Plan for the task; never raises for planner-side failures (they are results).

        ``timeout_s`` overrides the instance's limit for this call; it does not enter the cache
        key, since only definite answers (plans, unsolvability) are cached.
        """
        if not domain_pddl.strip() or not problem_pddl.strip():
            which = "domain" if not domain_pddl.strip() else "problem"
            return PlannerError(0.0, f"invalid PDDL: the {which} text is empty", None)
        key = self._key(domain_pddl, problem_pddl)
        with self._lock:
            cached = self._cache.get(key)
            if cached is not None:
                self._cache.move_to_end(key)
                self._hits += 1
                return cached
            self._misses += 1

        limit = self.timeout_s if timeout_s is None else float(timeout_s)
        result, translate_s = self._solve_uncached(domain_pddl, problem_pddl, limit)

        with self._lock:
            self.calls += 1
            self.seconds += result.seconds
            self.translate_seconds += translate_s
            if self.cache_size and isinstance(result, PlanFound | Unsolvable):
                self._cache[key] = result
                self._cache.move_to_end(key)
                while len(self._cache) > self.cache_size:
                    self._cache.popitem(last=False)
        return result

    def _solve_uncached(
        self, domain_pddl: str, problem_pddl: str, limit: float
    ) -> tuple[PlanResult, float]:
        """The result and the seconds the translator took (all of them if it never finished)."""
        start = time.monotonic()
        translated: list[float] = []
        result = self._run(domain_pddl, problem_pddl, start, limit, translated)
        return result, translated[0] if translated else result.seconds

    def _run(
        self,
        domain_pddl: str,
        problem_pddl: str,
        start: float,
        limit: float,
        translated: list[float],
    ) -> PlanResult:
        deadline = start + limit
        translate_s = 0.0

        def elapsed() -> float:
            return time.monotonic() - start

        with tempfile.TemporaryDirectory(prefix="nesyro-fd-") as tmp:
            workdir = Path(tmp)
            (workdir / "domain.pddl").write_text(domain_pddl)
            (workdir / "problem.pddl").write_text(problem_pddl)
            sas = workdir / "output.sas"
            try:
                done = _run_stage(
                    [*self.translator, "domain.pddl", "problem.pddl", "--sas-file", sas.name],
                    cwd=tmp,
                    deadline=deadline,
                    env=self._translator_env,
                )
                translate_s = elapsed()
                translated.append(translate_s)
                if done.returncode != 0:
                    return self._translator_failure(done, elapsed(), limit)
                m = _TRANSLATOR_UNSOLVABLE.search(done.stdout)
                if m:
                    return Unsolvable(elapsed(), f"translator: {m.group(1).strip()}")
                if not sas.is_file():
                    return PlannerError(elapsed(), "translator wrote no SAS file", 0)

                done = _run_stage(
                    [str(self.binary), "--search", self.search],
                    cwd=tmp,
                    deadline=deadline,
                    stdin_path=str(sas),
                )
            except _Timeout:
                return PlannerTimeout(elapsed(), limit)
            except OSError as exc:  # binary vanished, not executable, ...
                return PlannerError(elapsed(), f"cannot run Fast Downward: {exc}", None)
            return self._search_outcome(done, workdir, elapsed(), translate_s, limit)

    @staticmethod
    def _translator_failure(done: _Completed, seconds: float, limit: float) -> PlanResult:
        if done.returncode in _OUT_OF_TIME:
            return PlannerTimeout(seconds, limit)
        if done.returncode in _OUT_OF_MEMORY:
            return PlannerError(seconds, "translator ran out of memory", done.returncode)
        return PlannerError(seconds, _translator_error(done), done.returncode)

    def _search_outcome(
        self, done: _Completed, workdir: Path, seconds: float, translate_s: float, limit: float
    ) -> PlanResult:
        rc = done.returncode
        search_s = seconds - translate_s
        if rc == _SUCCESS or rc in _PLAN_FOUND_LIMIT_HIT:
            parsed = _read_plan(workdir)
            if parsed is not None:
                plan, cost = parsed
                return PlanFound(plan, cost, seconds, translate_s, search_s)
            if rc == _SUCCESS:
                return PlannerError(seconds, "search reported success but wrote no plan", rc)
        if rc == _SEARCH_UNSOLVABLE:
            return Unsolvable(seconds, "search proved the task unsolvable")
        if rc == _SEARCH_UNSOLVED_INCOMPLETE:
            return Unsolvable(
                seconds, f"incomplete search {self.search!r} stopped without a plan", proven=False
            )
        if rc == _SEARCH_UNSOLVABLE_WITHIN_BOUND:
            return Unsolvable(seconds, "no plan within the cost bound", proven=False)
        if rc in _OUT_OF_TIME:
            return PlannerTimeout(seconds, limit)
        if rc in _OUT_OF_MEMORY:
            return PlannerError(seconds, "search ran out of memory", rc)
        lines = _meaningful_lines(done.stdout + "\n" + done.stderr)
        detail = lines[-1] if lines else "no output"
        if rc < 0:
            return PlannerError(seconds, f"search killed by signal {_signal_name(-rc)}", rc)
        what = _EXIT_NAMES.get(rc, "search failed")
        if rc == 33:
            detail += f" (search string {self.search!r})"
        return PlannerError(seconds, f"{what}: {detail}", rc)

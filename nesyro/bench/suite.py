"""The episode grid of a sweep: which (method, env, task, level, seed, noise) cells to run.

Every method gets the *same* seeded episodes (the seed fixes the scene's hidden state and which
essential observations a level withholds), so differences between methods are the methods'.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from nesyro.envs.base import LEVELS, TASK_TYPES, Level


@dataclass(frozen=True, order=True)
class EpisodeKey:
    """One episode of a sweep; with the writer and CSC model, the identity of a stored row."""

    method: str
    env: str
    task: str
    level: str  # a Level value: "high" | "low" | "stochastic" | "complete"
    seed: int
    noise: float = 0.0

    def label(self) -> str:
        return f"{self.method}/{self.env}/{self.task}/{self.level}/seed{self.seed}"


def parse_levels(levels: str | Iterable[str]) -> tuple[str, ...]:
    """'all' or names (case-insensitive); returns Level values in the paper's column order."""
    names = _split(levels)
    if names == ("all",):
        return LEVELS
    chosen = {Level.parse(n).value for n in names}  # raises ValueError naming the choices
    return tuple(lv for lv in LEVELS if lv in chosen)


def available_methods() -> tuple[str, ...]:
    """The registry's methods whose builder imports (:mod:`nesyro.agent.methods`), read at
    call time so methods registered later are picked up without touching the benchmark."""
    from nesyro.agent.methods import METHODS

    return METHODS.available()


def parse_methods(methods: str | Iterable[str]) -> tuple[str, ...]:
    """'all' (every implemented method) or ids; unknown ids raise ValueError listing the valid."""
    names = _split(methods)
    known = available_methods()
    if names == ("all",):
        return known
    unknown = [m for m in names if m not in known]
    if unknown:
        raise ValueError(
            f"unknown method {', '.join(map(repr, unknown))}; methods are: {', '.join(known)}"
        )
    return tuple(dict.fromkeys(names))


def task_ids(env: str, tasks: str | Iterable[str] | None = None) -> tuple[str, ...]:
    """The env's task ids in paper order (task type, then instruction); validates a subset."""
    from nesyro.envs.registry import make

    environment = make(env)  # raises ValueError naming the environments
    order = {t: i for i, t in enumerate(TASK_TYPES)}
    every = [t.id for t in sorted(environment.tasks(), key=lambda t: order.get(t.type, 99))]
    if tasks is None:
        return tuple(every)
    names = _split(tasks)
    unknown = [t for t in names if t not in every]
    if unknown:
        raise ValueError(
            f"unknown task {', '.join(map(repr, unknown))} for {env}; tasks are: "
            + ", ".join(every)
        )
    return tuple(t for t in every if t in names)


def parse_seeds(text: str) -> tuple[int, ...]:
    """``0-9``, ``1000-1039``, ``1,2,5`` or a mix (``0-4,7``): the seeds in the order given,
    each once (ValueError in one line otherwise)."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        try:
            first, last = int(lo), int(hi) if sep else int(lo)
        except ValueError:
            raise ValueError(
                f"seeds {text!r}: {part!r} is not a seed or a range; write e.g. 0-9 or 1000,1003"
            ) from None
        if first < 0 or last < first:
            raise ValueError(f"seeds {text!r}: {part!r} is not an increasing range of seeds ≥ 0")
        out.extend(range(first, last + 1))
    if not out:
        raise ValueError(f"no seeds in {text!r}; write e.g. 0-9 or 1000-1039")
    return tuple(dict.fromkeys(out))


def grid(
    env: str,
    methods: Sequence[str],
    levels: Sequence[str] | str = "all",
    trials: int = 10,
    tasks: Sequence[str] | str | None = None,
    noise: float = 0.0,
    seeds: Sequence[int] | None = None,
) -> list[EpisodeKey]:
    """Tasks × levels × seeds (``seeds``, or 0..trials-1), identical for every method.

    Seeds are the outer loop and methods the inner one, so a sweep stopped half way has run
    comparable episodes for every method rather than all of one method.
    """
    if seeds is None and trials < 1:
        raise ValueError(f"trials must be at least 1, got {trials}")
    if seeds is not None and (not seeds or any(x < 0 for x in seeds)):
        raise ValueError(f"seeds must be a non-empty list of seeds ≥ 0, got {list(seeds)}")
    lvls = parse_levels(levels)
    ids = task_ids(env, tasks)
    return [
        EpisodeKey(m, env, t, lv, seed, float(noise))
        for seed in (dict.fromkeys(seeds) if seeds is not None else range(trials))
        for t in ids
        for lv in lvls
        for m in dict.fromkeys(methods)
    ]


def _split(text: str | Iterable[str]) -> tuple[str, ...]:
    items = text.split(",") if isinstance(text, str) else list(text)
    out = tuple(s.strip() for s in items if s.strip())
    if not out:
        raise ValueError("empty list")
    return ("all",) if len(out) == 1 and out[0].lower() == "all" else out

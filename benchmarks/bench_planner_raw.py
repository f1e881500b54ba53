"""Raw latency of FastDownward.solve(): uncached vs cached, and translate vs search split.

Why: NeSyRo calls the planner for every feasibility check, so the per-call floor (two process
starts, one of them a Python interpreter for the translator) bounds how many checks an episode
can afford, and tells us how much the cache is worth.

Run: python benchmarks/bench_planner_raw.py [--runs 30] [--balls 3]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

from nesyro.symbolic.planner import FastDownward, PlanFound

DOMAIN = """
(define (domain gripper)
  (:requirements :strips :typing :negative-preconditions)
  (:types room ball)
  (:predicates (at-robby ?r - room) (at ?b - ball ?r - room) (carry ?b - ball) (free))
  (:action move :parameters (?from ?to - room)
    :precondition (and (at-robby ?from) (not (at-robby ?to)))
    :effect (and (at-robby ?to) (not (at-robby ?from))))
  (:action pick :parameters (?b - ball ?r - room)
    :precondition (and (at ?b ?r) (at-robby ?r) (free))
    :effect (and (carry ?b) (not (at ?b ?r)) (not (free))))
  (:action drop :parameters (?b - ball ?r - room)
    :precondition (and (carry ?b) (at-robby ?r))
    :effect (and (at ?b ?r) (free) (not (carry ?b)))))
"""


def problem(n_balls: int) -> str:
    balls = " ".join(f"b{i}" for i in range(n_balls))
    init = " ".join(f"(at b{i} a)" for i in range(n_balls))
    goal = " ".join(f"(at b{i} b)" for i in range(n_balls))
    return (
        f"(define (problem g{n_balls}) (:domain gripper) (:objects a b - room {balls} - ball)"
        f" (:init (at-robby a) (free) {init}) (:goal (and {goal})))"
    )


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    idx = min(len(ordered) - 1, max(0, round(q / 100 * (len(ordered) - 1))))
    return ordered[idx]


def row(label: str, values: list[float], unit: str = "ms") -> str:
    scale = {"ms": 1e3, "us": 1e6}[unit]
    xs = [v * scale for v in values]
    return (
        f"{label:<34} p50 {percentile(xs, 50):8.2f} {unit}   p95 {percentile(xs, 95):8.2f} {unit}"
        f"   mean {statistics.fmean(xs):8.2f} {unit}"
    )


def measure(fd: FastDownward, prob: str, runs: int) -> tuple[list[float], list[PlanFound]]:
    walls: list[float] = []
    found: list[PlanFound] = []
    for _ in range(runs):
        t0 = time.perf_counter()
        result = fd.solve(DOMAIN, prob)
        walls.append(time.perf_counter() - t0)
        if not isinstance(result, PlanFound):
            raise SystemExit(f"benchmark problem not solved: {result.describe()}")
        found.append(result)
    return walls, found


def report(label: str, make: Callable[[], FastDownward], prob: str, runs: int) -> None:
    fd = make()
    fd.solve(DOMAIN, prob)  # warm the OS page cache and .pyc files; not measured
    fd.clear_cache()
    walls, found = measure(fd, prob, runs)
    print(row(f"{label}: solve() wall", walls))
    print(row(f"{label}:   translate", [r.translate_seconds for r in found]))
    print(row(f"{label}:   search", [r.search_seconds for r in found]))
    print(f"{'':<34} plan length {len(found[0].plan)}, planner runs {fd.calls}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=30)
    parser.add_argument("--balls", type=int, default=3)
    args = parser.parse_args()
    prob = problem(args.balls)
    print(f"gripper, {args.balls} balls, {args.runs} runs each")

    report("uncached satisficing", lambda: FastDownward(cache_size=0), prob, args.runs)
    report("uncached optimal", lambda: FastDownward.optimal(cache_size=0), prob, args.runs)

    cached = FastDownward()
    cached.solve(DOMAIN, prob)  # the one miss
    walls, _ = measure(cached, prob, args.runs)
    print(row("cached satisficing: solve() wall", walls, unit="us"))
    print(f"{'':<34} {cached.cache_info()}")


if __name__ == "__main__":
    main()

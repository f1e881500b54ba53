"""A writer mistake profile, measured per method, task type and observability level beside the
paper's Table 2.

The default ``llm`` profile (:mod:`nesyro.offline.profiles`) is fitted so that all six methods
the paper compares match its Complete and Low columns per task type on calibration seeds
(1000..1039, never used by the benchmark); the High and Stochastic columns are predictions.
``--report`` measures both: every method at Complete and Low on the calibration seeds
("fitted") and at High and Stochastic on the benchmark seeds 0..9 or --predict-seeds
("predicted"), each cell with the paper's SR and the absolute error, and per method the mean
absolute error of its fitted and of its predicted cells. Without ``--report`` it runs CaP (no
CSC model needed) at Complete over the calibration and benchmark seeds: the table ``llm-v1``
(issue 9) was calibrated on; ``--methods`` and ``--levels`` widen it to any of the six methods
and any level (NeSyRo runs without CSC, ``nesyro-no-csc``, and stands beside the paper's NeSyRo
row, labelled as such). ``--set KIND=RATE`` tries a rate without editing the profile — how the
fit was made.

    python benchmarks/bench_writer_profile.py --report --predict-seeds 5000-5009 --json fit.json
    python benchmarks/bench_writer_profile.py                 # CaP at Complete, both seed sets
    python benchmarks/bench_writer_profile.py --profile mild --seeds 0-9
    python benchmarks/bench_writer_profile.py --seeds 1000-1039 --per-task
    python benchmarks/bench_writer_profile.py --methods llm-planner \\
        --levels complete,low --seeds 1000-1009 --set feedback_ignored=0.9
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from importlib import resources
from typing import Any

from rich.console import Console
from rich.table import Table

CALIBRATION = "1000-1039"
BENCHMARK = "0-9"
#: the six methods of the paper's Table 2, by registry id
PAPER_METHODS = ("cap", "lemur", "codesift", "llm-planner", "autogen", "nesyro-no-csc")
#: the paper's row a method is compared with, where it is not the method's own paper name
PAPER_ROW = {"nesyro-no-csc": "NeSyRo"}
#: how a method's row is labelled, where that is not its paper name
LABEL = {"nesyro-no-csc": "NeSyRo (ours without CSC)"}
LEVELS = ("complete", "low", "high", "stochastic")
_PLANNER: Any = None

Row = tuple[str, str, int, bool, float, int, str, str, str]
"""(task, task type, seed, success, GC, IA, writer, method, level)."""


def parse_seeds(text: str) -> list[int]:
    """``0-9``, ``1000-1039``, ``1,2,5`` or a mix: ``0-4,7`` (the sweep's own parser)."""
    from nesyro.bench.suite import parse_seeds as parse

    return list(parse(text))


def _paper_table() -> dict[str, Any]:
    data = json.loads(resources.files("nesyro.data").joinpath("paper_tables.json").read_text())
    return data["table2_rlbench"]["data"]


def paper_cap_complete() -> dict[str, dict[str, float]]:
    table = _paper_table()
    return {tt: {k: v["mean"] for k, v in d["CaP"]["Complete"].items()} for tt, d in table.items()}


def paper_row(method: str) -> str:
    """The paper's name for the row ``method`` is compared with."""
    from nesyro.agent.methods import METHODS

    return PAPER_ROW.get(method, METHODS.get(method).paper_name)


def label(method: str) -> str:
    from nesyro.agent.methods import METHODS

    return LABEL.get(method, METHODS.get(method).paper_name)


def paper_sr(method: str, level: str) -> dict[str, float]:
    """The paper's SR per task type for ``method`` at ``level`` (empty if it has no such row)."""
    out = {}
    for tt, d in _paper_table().items():
        cell = d.get(paper_row(method), {}).get(level.capitalize())
        if cell is not None:
            out[tt] = float(cell["SR"]["mean"])
    return out


def parse_list(text: str, allowed: tuple[str, ...], what: str) -> list[str]:
    """A comma-separated list of ``allowed`` values (``all``: every one)."""
    items = [t.strip().lower() for t in text.split(",") if t.strip()]
    if items == ["all"]:
        return list(allowed)
    bad = [t for t in items if t not in allowed]
    if bad or not items:
        raise ValueError(
            f"unknown {what} {', '.join(bad) or '(none given)'}; choose from {', '.join(allowed)}"
        )
    return list(dict.fromkeys(items))


def with_overrides(profile: str, sets: list[str] | None) -> Any:
    """``profile`` (a name or a rate) with ``kind=rate`` overrides applied: the profile a fit
    tries without editing :mod:`nesyro.offline.profiles` (ValueError naming a bad one)."""
    from nesyro.offline.profiles import FaultProfile, parse_faults

    base = parse_faults(profile)
    if not sets:
        return profile
    if not isinstance(base, FaultProfile):
        raise ValueError(f"--set needs a named profile, not the rate {profile!r}")
    known = {f.name: f.type for f in dataclasses.fields(FaultProfile)}
    changes: dict[str, Any] = {}
    for item in sets:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or key not in known or key in ("name", "doc"):
            raise ValueError(f"--set {item!r}: expected kind=rate with a profile field as kind")
        typ = str(known[key])
        try:
            changes[key] = (
                value.strip().lower() in ("1", "true", "yes")
                if "bool" in typ
                else int(value)
                if "int" in typ
                else float(value)
            )
        except ValueError:
            raise ValueError(f"--set {item!r}: {value!r} is not a number") from None
    tag = ",".join(f"{k}={v}" for k, v in changes.items())
    return dataclasses.replace(base, name=f"{base.name}[{tag}]", **changes)


def _episode(job: tuple[str, int, Any, str, str, str]) -> Row:
    """One episode (no CSC model): (task, task_type, seed, success, gc, IA, writer, method,
    level)."""
    global _PLANNER
    task, seed, profile, env_name, method, level = job
    from nesyro.agent.build import default_writer, make_agent
    from nesyro.envs.registry import make
    from nesyro.symbolic.planner import FastDownward

    if _PLANNER is None:
        _PLANNER = FastDownward(timeout_s=30.0)
    _PLANNER.clear_cache()
    writer = default_writer(_PLANNER, profile, seed)
    agent = make_agent(method, writer=writer, planner=_PLANNER, csc=None)
    tr = agent.run(make(env_name), task, level, seed)
    ok = tr.success and tr.status == "ok"
    return task, tr.task_type, seed, ok, tr.gc, tr.irreversible_actions, tr.writer, method, level


def run(
    profile: Any,
    seeds: list[int],
    env_name: str = "tabletop",
    workers: int = 1,
    methods: tuple[str, ...] = ("cap",),
    levels: tuple[str, ...] = ("complete",),
) -> list[Row]:
    from nesyro.envs.registry import make

    tasks = [t.id for t in make(env_name).tasks()]
    jobs = [
        (t, s, profile, env_name, m, lv)
        for m in methods
        for lv in levels
        for t in tasks
        for s in seeds
    ]
    if workers <= 1:
        return [_episode(j) for j in jobs]
    with ProcessPoolExecutor(workers) as pool:
        return list(pool.map(_episode, jobs, chunksize=4))


def summarise(rows: list[Row], key: int = 1) -> dict:
    acc: dict[str, list[tuple[bool, float, int]]] = defaultdict(list)
    for r in rows:
        acc[r[key]].append((r[3], r[4], r[5]))
    return {
        k: {
            "n": len(v),
            "SR": 100.0 * sum(x[0] for x in v) / len(v),
            "GC": 100.0 * sum(x[1] for x in v) / len(v),
            "IA": sum(x[2] for x in v) / len(v),
        }
        for k, v in acc.items()
    }


def cells(rows: list[Row], methods: list[str], levels: list[str]) -> dict[str, Any]:
    """Per method, level and task type: ours (n, SR, GC, IA), the paper's SR and the absolute
    error; per method and level also ``mae``, the mean absolute error over task types."""
    out: dict[str, Any] = {}
    for m in methods:
        out[m] = {"paper_row": paper_row(m), "label": label(m), "levels": {}}
        for lv in levels:
            by = summarise([r for r in rows if r[7] == m and r[8] == lv])
            ref = paper_sr(m, lv)
            types = {}
            for tt, v in by.items():
                paper = ref.get(tt)
                err = abs(v["SR"] - paper) if paper is not None else None
                types[tt] = {**v, "paper_SR": paper, "abs_error": err}
            errs = [c["abs_error"] for c in types.values() if c["abs_error"] is not None]
            out[m]["levels"][lv] = {
                "by_type": types,
                "mae": sum(errs) / len(errs) if errs else None,
            }
    return out


def _table(
    results: dict[str, Any],
    out: dict[str, Any],
    labels: list[str],
    methods: list[str],
    levels: list[str],
    title: str,
) -> Table:
    """One row per method, level and task type; a group of columns per seed set in ``labels``."""
    from nesyro.envs.base import TASK_TYPES

    many = len(methods) > 1 or len(levels) > 1
    table = Table(title=title, title_justify="left")
    if many:
        table.add_column("method")
        table.add_column("level")
    table.add_column("task type")
    table.add_column("paper SR", justify="right")
    for lbl in labels:
        table.add_column(f"SR seeds {lbl}", justify="right")
        table.add_column("Δ", justify="right")
        table.add_column("|Δ|", justify="right")
        table.add_column("GC", justify="right")
        table.add_column("IA/ep", justify="right")
    for m in methods:
        for lv in levels:
            ref_all = paper_sr(m, lv)
            types = [t for t in TASK_TYPES if any(t in results[lb][0][(m, lv)] for lb in labels)]
            for tt in [*types, "Total"]:
                known = [ref_all[t] for t in types if t in ref_all]
                ref = (
                    ref_all.get(tt)
                    if tt != "Total"
                    else (sum(known) / len(known) if known else None)
                )
                head = [label(m), lv.capitalize()] if many else []
                cells_ = [*head, tt, f"{ref:.0f}" if ref is not None else "–"]
                for lbl in labels:
                    by = results[lbl][0][(m, lv)]
                    if tt == "Total" and by:
                        rows_n = sum(v["n"] for v in by.values())
                        s = {
                            k: sum(v[k] * v["n"] for v in by.values()) / rows_n
                            for k in ("SR", "GC", "IA")
                        }
                    else:
                        s = by.get(tt)
                    if s is None:
                        cells_ += ["–"] * 5
                        continue
                    delta = s["SR"] - ref if ref is not None else None
                    style = "green" if delta is not None and abs(delta) <= 10 else "red"
                    mae = out["sets"][lbl]["cells"][m]["levels"][lv]["mae"]
                    err = mae if tt == "Total" else (abs(delta) if delta is not None else None)
                    cells_ += [
                        f"{s['SR']:.1f}",
                        f"[{style}]{delta:+.1f}[/]" if delta is not None else "–",
                        f"{err:.1f}" if err is not None else "–",
                        f"{s['GC']:.1f}",
                        f"{s['IA']:.2f}",
                    ]
                table.add_row(*cells_, end_section=tt == "Total")
    return table


def report_summary(out: dict[str, Any]) -> dict[str, Any]:
    """Per method: the mean absolute error of its fitted cells and of its predicted cells (over
    levels, task types and seed sets), per seed set and method the same, and per role the mean
    over the methods."""
    per: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for s in out["sets"].values():
        role = s.get("role")
        if role is None:
            continue
        for m, c in s["cells"].items():
            for lv in c["levels"].values():
                per[m][role] += [
                    v["abs_error"] for v in lv["by_type"].values() if v["abs_error"] is not None
                ]
    by_set: dict[str, dict[str, float]] = {}
    for lbl, s in out["sets"].items():
        for m, c in s["cells"].items():
            errs = [
                v["abs_error"]
                for lv in c["levels"].values()
                for v in lv["by_type"].values()
                if v["abs_error"] is not None
            ]
            if errs:
                by_set.setdefault(lbl, {})[m] = sum(errs) / len(errs)
    methods = {
        m: {role: sum(v) / len(v) for role, v in roles.items() if v} for m, roles in per.items()
    }
    roles = sorted({r for v in methods.values() for r in v})
    return {
        "per_set_mae": by_set,
        "per_method_mae": methods,
        "mean_mae": {
            r: sum(v[r] for v in methods.values() if r in v)
            / max(1, sum(r in v for v in methods.values()))
            for r in roles
        },
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--profile", default="llm", help="none, mild, llm, llm-v1 or a rate in [0, 1]"
    )
    parser.add_argument(
        "--seeds",
        action="append",
        help=f"seed set(s), e.g. 0-9 (default: {CALIBRATION} and {BENCHMARK}); repeatable",
    )
    parser.add_argument(
        "--methods",
        default=None,
        help=f"comma-separated methods, or all (default cap; with --report all): "
        f"{', '.join(PAPER_METHODS)}",
    )
    parser.add_argument(
        "--levels",
        default="complete",
        help=f"comma-separated levels, or all (default complete): {', '.join(LEVELS)}",
    )
    parser.add_argument(
        "--report",
        action="store_true",
        help=f"the fit report: the six methods (or --methods), fitted on Complete and Low over "
        f"the calibration seeds (--fit-seeds, default {CALIBRATION}) and predicted at High "
        f"and Stochastic on the benchmark seeds (--predict-seeds, default {BENCHMARK})",
    )
    parser.add_argument("--fit-seeds", default=CALIBRATION, help="--report's calibration seeds")
    parser.add_argument(
        "--predict-seeds",
        action="append",
        help=f"--report's prediction seeds (default {BENCHMARK}); repeatable: a further set of "
        "seeds no choice was made on is a held-out check",
    )
    parser.add_argument(
        "--set",
        action="append",
        metavar="KIND=RATE",
        help="override one rate of the profile (repeatable), e.g. --set feedback_ignored=0.6",
    )
    parser.add_argument("--env", default="tabletop")
    parser.add_argument("--workers", type=int, default=min(4, os.cpu_count() or 1))
    parser.add_argument("--per-task", action="store_true", help="also a row per task")
    parser.add_argument("--json", help="write the numbers here as JSON")
    args = parser.parse_args(argv)

    from nesyro.offline.profiles import parse_faults

    try:
        parse_faults(args.profile)
        profile = with_overrides(args.profile, args.set)
        if args.report:
            methods = parse_list(args.methods or "all", PAPER_METHODS, "method(s)")
            predict = args.predict_seeds or [BENCHMARK]
            fit_seeds = parse_seeds(args.fit_seeds)
            plan = [(args.fit_seeds, fit_seeds, ["complete", "low"], "fitted")]
            for text in dict.fromkeys(predict):
                seeds = parse_seeds(text)
                if set(seeds) & set(fit_seeds):
                    raise ValueError(
                        f"--predict-seeds {text} overlaps --fit-seeds {args.fit_seeds}: a "
                        "prediction must be measured on seeds the fit did not use"
                    )
                plan.append((text, seeds, ["high", "stochastic"], "predicted"))
        else:
            methods = parse_list(args.methods or "cap", PAPER_METHODS, "method(s)")
            levels = parse_list(args.levels, LEVELS, "level(s)")
            plan = [
                (s, parse_seeds(s), levels, None) for s in (args.seeds or [CALIBRATION, BENCHMARK])
            ]
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    console = Console(width=200)
    out: dict[str, Any] = {
        "profile": args.profile,
        "overrides": args.set or [],
        "env": args.env,
        "methods": methods,
        "levels": list(dict.fromkeys(lv for *_, lvs, _ in plan for lv in lvs)),
        "sets": {},
    }
    results = {}
    for lbl, seeds, lvs, role in plan:
        t0 = time.perf_counter()
        print(f"seeds {lbl}: {len(methods)} method(s) at {', '.join(lvs)}", file=sys.stderr)
        rows = run(profile, seeds, args.env, args.workers, tuple(methods), tuple(lvs))
        first = [r for r in rows if r[7] == methods[0] and r[8] == lvs[0]]
        groups = {
            (m, lv): summarise([r for r in rows if r[7] == m and r[8] == lv])
            for m in methods
            for lv in lvs
        }
        results[lbl] = (groups, summarise(first, 0), time.perf_counter() - t0)
        out["writer"] = rows[0][6] if rows else ""
        out["sets"][lbl] = {
            "role": role,
            "levels": lvs,
            # the first method at the first level (CaP at Complete by default), as before
            "by_type": summarise(first),
            "by_task": results[lbl][1],
            "cells": cells(rows, methods, lvs),
            "seconds": results[lbl][2],
        }
    writer = f"writer {out.get('writer', '?')} (profile {args.profile})"
    if args.report:
        for lbl, _, lvs, role in plan:
            console.print(
                _table(
                    results,
                    out,
                    [lbl],
                    methods,
                    lvs,
                    f"{role} on {args.env}, seeds {lbl}, {writer} vs the paper (Table 2)",
                )
            )
        out["summary"] = report_summary(out)
        summ = Table(title="mean absolute error vs the paper, per method", title_justify="left")
        labels = [lbl for lbl, *_ in plan]
        summ.add_column("method")
        for lbl, _, lvs, role in plan:
            summ.add_column(f"{role} seeds {lbl} ({', '.join(lvs)})", justify="right")
        if len(plan) > 2:
            summ.add_column("predicted, all sets", justify="right")
        per_set = out["summary"]["per_set_mae"]
        for m in [*methods, "mean"]:
            if m == "mean":
                vals = [
                    sum(per_set[lb].values()) / len(per_set[lb]) if per_set.get(lb) else None
                    for lb in labels
                ]
                pooled = out["summary"]["mean_mae"].get("predicted")
            else:
                vals = [per_set.get(lb, {}).get(m) for lb in labels]
                pooled = out["summary"]["per_method_mae"].get(m, {}).get("predicted")
            cells_ = [f"{v:.1f}" if v is not None else "–" for v in vals]
            if len(plan) > 2:
                cells_.append(f"{pooled:.1f}" if pooled is not None else "–")
            summ.add_row(label(m) if m != "mean" else "mean over methods", *cells_)
        console.print(summ)
    else:
        levels = plan[0][2]
        many = len(methods) > 1 or len(levels) > 1
        what = (
            f"{label(methods[0])} at {levels[0].capitalize()}"
            if not many
            else f"{', '.join(map(label, methods))} at "
            f"{', '.join(lv.capitalize() for lv in levels)}"
        )
        console.print(
            _table(
                results,
                out,
                [lbl for lbl, *_ in plan],
                methods,
                levels,
                f"{what} on {args.env}, {writer} vs the paper (Table 2)",
            )
        )
    console.print("|Δ| of a Total row: the mean absolute error over its task types")
    if args.per_task:
        pt = Table(
            title=f"per task ({label(methods[0])} at {plan[0][2][0].capitalize()})",
            title_justify="left",
        )
        pt.add_column("task")
        for lbl, *_ in plan:
            pt.add_column(f"SR {lbl}", justify="right")
        tasks = sorted({t for lb, *_ in plan for t in results[lb][1]})
        for t in tasks:
            pt.add_row(
                t, *(f"{results[lb][1].get(t, {}).get('SR', float('nan')):.0f}" for lb, *_ in plan)
            )
        console.print(pt)
    for lbl, *_ in plan:
        console.print(f"seeds {lbl}: {results[lbl][2]:.1f} s")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

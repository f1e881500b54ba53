"""What NeSyRo costs as the house grows: NeSyRo and Code as Policies side by side on the same
episodes in household worlds of 17 to 300 objects (``household-scale:N``, the tabletop's eight
tasks of the four types among shelves of everyday items).

Per size it prints, per episode: wall time of each method and their ratio; LC's planner calls
and seconds, split into Fast Downward's translation and its search (the writer, which stands in
for the LLM, plans on a planner of its own, so these are NeSyRo's alone); Z3 seconds; CSC calls
and seconds; the tokens of the Code Generator prompts the writer was sent; SR. Then the slope of
log(wall time) over log(objects) from the smallest to the largest world (1.0 is linear growth)
and the checks of issue 24 that these figures decide. ``--plot`` writes cost against objects on
log scales; ``--json`` prints everything as JSON instead of tables.

``--check`` runs every episode of NeSyRo again with LC's pruning, verdict memo and shortcut off
and compares each validated call's LC verdict (status and value) between the two runs.

    python benchmarks/bench_scale.py [--sizes 17,30,100,140,300] [--seeds 0-1] [--levels high]
        [--no-csc] [--no-prune] [--no-memo] [--no-shortcut] [--check] [--plot scale.png]
        [--json]

Prompt tokens are counted by the CSC model's tokenizer (Gemma 3) when CSC is on, else
estimated as words and punctuation marks. Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from nesyro.agent.build import default_csc, default_writer, make_agent
from nesyro.agent.pipeline import NeSyRoConfig
from nesyro.domains.household.scale import SIZES
from nesyro.envs.registry import make
from nesyro.policy.writer import EpisodicWriter, WriteRequest, WriteResult
from nesyro.symbolic.planner import FastDownward

TASKS = (
    "relocation-tomatoes", "relocation-trash", "interaction-one", "interaction-two",
    "auxiliary-tomatoes", "auxiliary-drawer", "longhorizon-die", "longhorizon-dice",
)


class CountingWriter:
    """The writer, with the size of every prompt it was sent counted."""

    def __init__(self, inner: Any, count: Callable[[str], int]) -> None:
        self.inner, self.count = inner, count
        self.name = inner.name
        self.tokens = 0

    def start_episode(self) -> None:
        if isinstance(self.inner, EpisodicWriter):
            self.inner.start_episode()

    def write(self, request: WriteRequest) -> WriteResult:
        self.tokens += self.count(request.prompt)
        return self.inner.write(request)


def estimate_tokens(text: str) -> int:
    return len(re.findall(r"\w+|[^\w\s]", text))


@dataclass
class Episode:
    method: str
    size: int
    task: str
    level: str
    seed: int
    success: bool
    wall: float
    planner_calls: int
    planner_s: float
    translate_s: float
    z3_s: float
    csc_calls: int
    csc_s: float
    prompt_tokens: int
    verdicts: list[tuple[str, str, str]] = field(default_factory=list)  # (call, status, LC)


def lc_verdicts(trace: dict[str, Any]) -> list[tuple[str, str, str]]:
    """Every validated call's (call, LC status, LC value), main policy and probes, in order."""
    out: list[tuple[str, str, str]] = []

    def walk(node: dict[str, Any]) -> None:
        out.extend((str(v["call"]), str(v["lc_status"]), str(v["lc"]))
                   for v in node.get("validations", []))
        for probe in node.get("probes", []):
            walk(probe["policy"])
        for replan in node.get("replans", []):
            walk(replan["policy"])

    if trace.get("root"):
        walk(trace["root"])
    return out


def run_episode(
    method: str, size: int, task: str, level: str, seed: int, *, csc: Any,
    count: Callable[[str], int], config: NeSyRoConfig,
) -> Episode:
    env = make(f"household-scale:{size}")
    writer_planner, planner = FastDownward(timeout_s=60), FastDownward(timeout_s=60)
    writer = CountingWriter(default_writer(writer_planner, "llm", seed), count)
    agent = make_agent(method, writer=writer, planner=planner,  # type: ignore[arg-type]
                       csc=csc if method == "nesyro" else None, config=config)
    if csc is not None:
        csc.calls = 0
    t0 = time.perf_counter()
    trace = agent.run(env, task, level, seed, 0.0).to_json()
    wall = time.perf_counter() - t0
    costs = trace["costs"]
    secs = costs.get("seconds", {})
    return Episode(
        method, size, task, level, seed, bool(trace.get("success")), wall,
        planner.calls, planner.seconds, planner.translate_seconds, secs.get("z3", 0.0),
        costs.get("csc_calls", 0), secs.get("csc", 0.0), writer.tokens, lc_verdicts(trace),
    )


def mean(xs: Sequence[float]) -> float:
    return statistics.fmean(xs) if xs else 0.0


def summarise(episodes: Sequence[Episode], sizes: Sequence[int]) -> list[dict[str, Any]]:
    rows = []
    for n in sizes:
        row: dict[str, Any] = {"objects": n}
        for m in ("nesyro", "cap"):
            es = [e for e in episodes if e.size == n and e.method == m]
            if not es:
                continue
            row[m] = {
                "episodes": len(es),
                "sr": round(100 * mean([e.success for e in es]), 1),
                "wall_s": round(mean([e.wall for e in es]), 3),
                "planner_calls": round(mean([e.planner_calls for e in es]), 2),
                "planner_s": round(mean([e.planner_s for e in es]), 3),
                "translate_s": round(mean([e.translate_s for e in es]), 3),
                "search_s": round(mean([e.planner_s - e.translate_s for e in es]), 3),
                "z3_s": round(mean([e.z3_s for e in es]), 3),
                "csc_calls": round(mean([e.csc_calls for e in es]), 2),
                "csc_s": round(mean([e.csc_s for e in es]), 3),
                "csc_s_per_call": round(
                    sum(e.csc_s for e in es) / max(1, sum(e.csc_calls for e in es)), 3
                ),
                "prompt_tokens": round(mean([e.prompt_tokens for e in es])),
            }
        if "nesyro" in row and "cap" in row and row["cap"]["wall_s"] > 0:
            row["ratio"] = round(row["nesyro"]["wall_s"] / row["cap"]["wall_s"], 2)
        rows.append(row)
    return rows


def slope(rows: Sequence[dict[str, Any]], method: str, key: str = "wall_s") -> float | None:
    """Least-squares slope of log(cost) over log(objects): 1.0 is linear growth."""
    pts = [(math.log(r["objects"]), math.log(r[method][key]))
           for r in rows if method in r and r[method][key] > 0]
    if len(pts) < 2:
        return None
    mx, my = mean([p[0] for p in pts]), mean([p[1] for p in pts])
    den = sum((x - mx) ** 2 for x, _ in pts)
    return round(sum((x - mx) * (y - my) for x, y in pts) / den, 3) if den else None


def checks(rows: Sequence[dict[str, Any]]) -> list[tuple[str, bool | None, str]]:
    by = {r["objects"]: r for r in rows}
    out: list[tuple[str, bool | None, str]] = []
    r140 = by.get(140, {}).get("nesyro")
    if r140:
        out.append(("planner time at 140 objects ≤ 10 s per episode",
                    r140["planner_s"] <= 10.0, f"{r140['planner_s']:.2f} s"))
    s = slope(rows, "nesyro")
    if s is not None:
        out.append(("NeSyRo's wall time grows no faster than linearly (slope ≤ 1)",
                    s <= 1.0, f"slope {s}"))
    small = by.get(min(by), {}).get("nesyro") if by else None
    if r140 and small:
        gap = small["sr"] - r140["sr"]
        out.append(("SR at 140 objects within 10 points of SR at the smallest world",
                    gap <= 10.0, f"{small['sr']} → {r140['sr']}"))
    return out


def plot(rows: Sequence[dict[str, Any]], path: Path, commit: str) -> None:
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xs = [r["objects"] for r in rows]
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    series = [("nesyro", "wall_s", "NeSyRo wall"), ("cap", "wall_s", "CaP wall"),
              ("nesyro", "planner_s", "NeSyRo LC planner"), ("nesyro", "csc_s", "NeSyRo CSC"),
              ("nesyro", "z3_s", "NeSyRo Z3")]
    for method, key, label in series:
        ys = [r[method][key] if method in r else float("nan") for r in rows]
        if any(y > 0 for y in ys if y == y):
            ax.plot(xs, [max(y, 1e-3) for y in ys], marker="o", label=label)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks(xs, [str(x) for x in xs])
    ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
    ax.set_xlabel("objects in the world")
    ax.set_ylabel("seconds per episode")
    ax.set_title(f"NeSyRo and CaP cost against world size ({commit})", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def parse_seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-", 1)
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(",")]


def commit() -> str:
    """The commit that produced the figures, "+changes" when the tree had uncommitted ones."""
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True, cwd=here).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True, cwd=here).stdout
        return head + ("+changes" if dirty.strip() else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown commit"


def print_tables(rows: Sequence[dict[str, Any]], result: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console(width=160)
    t = Table(title=f"NeSyRo vs CaP by world size (seconds per episode; {result['commit']})")
    for col in ("objects", "SR NeSyRo/CaP", "wall NeSyRo", "wall CaP", "×", "LC calls",
                "LC s (transl/search)", "Z3 s", "CSC calls", "CSC s (/call)", "prompt tok"):
        t.add_column(col, justify="right")
    for r in rows:
        a, b = r.get("nesyro"), r.get("cap")
        if not a or not b:
            continue
        t.add_row(
            str(r["objects"]), f"{a['sr']}/{b['sr']}", f"{a['wall_s']:.2f}", f"{b['wall_s']:.2f}",
            f"{r.get('ratio', float('nan')):.1f}", f"{a['planner_calls']:.1f}",
            f"{a['planner_s']:.2f} ({a['translate_s']:.2f}/{a['search_s']:.2f})",
            f"{a['z3_s']:.3f}", f"{a['csc_calls']:.1f}",
            f"{a['csc_s']:.2f} ({a['csc_s_per_call']:.2f})",
            f"{a['prompt_tokens']}/{b['prompt_tokens']}",
        )
    console.print(t)
    console.print(f"slope of log(wall) over log(objects): NeSyRo {result['slope']['nesyro']}, "
                  f"CaP {result['slope']['cap']}", highlight=False)
    for name, ok, detail in result["checks"]:
        mark = "PASS" if ok else "FAIL"
        console.print(f"  {mark}  {name}: {detail}", highlight=False)
    if "verdict_check" in result:
        v = result["verdict_check"]
        console.print(f"LC verdicts with pruning and memo vs without: {v['same']} of "
                      f"{v['compared']} the same in {v['episodes']} episodes", highlight=False)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default=",".join(map(str, SIZES)))
    ap.add_argument("--seeds", default="0-1", help="benchmark seeds, A-B or a list")
    ap.add_argument("--levels", default="high")
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--no-csc", action="store_true", help="NeSyRo without its CSC model")
    ap.add_argument("--no-prune", action="store_true", help="LC plans over the whole world")
    ap.add_argument("--no-memo", action="store_true", help="LC keeps no verdicts")
    ap.add_argument("--no-shortcut", action="store_true",
                    help="LC asks the planner even where the call itself reaches the goal")
    ap.add_argument("--check", action="store_true",
                    help="rerun NeSyRo with pruning and memo off and compare LC verdicts")
    ap.add_argument("--plot", type=Path, help="write the cost plot here (PNG)")
    ap.add_argument("--json", action="store_true", help="print JSON instead of tables")
    args = ap.parse_args(argv)
    produced_by = commit()  # before the run: what a later edit of the tree cannot change
    sizes = [int(x) for x in args.sizes.split(",")]
    seeds, levels, tasks = parse_seeds(args.seeds), args.levels.split(","), args.tasks.split(",")
    config = NeSyRoConfig(lc_prune=not args.no_prune, lc_memo=not args.no_memo,
                          lc_shortcut=not args.no_shortcut)
    csc = None if args.no_csc else default_csc("household-scale:17")
    count = estimate_tokens if csc is None else (lambda s: len(csc.scorer.tokenize(s)))
    episodes: list[Episode] = []
    keys = [(n, t, lv, s) for n in sizes for t in tasks for lv in levels for s in seeds]
    t0 = time.perf_counter()
    for i, (n, task, level, seed) in enumerate(keys, 1):
        for method in ("nesyro", "cap"):
            episodes.append(run_episode(method, n, task, level, seed, csc=csc, count=count,
                                        config=config))
        print(f"[{i}/{len(keys)}] {n} objects {task} {level} seed {seed}: "
              f"NeSyRo {episodes[-2].wall:.2f}s {'ok' if episodes[-2].success else 'fail'}, "
              f"CaP {episodes[-1].wall:.2f}s ({time.perf_counter() - t0:.0f}s so far)",
              file=sys.stderr, flush=True)
    rows = summarise(episodes, sizes)
    result: dict[str, Any] = {
        "commit": produced_by, "sizes": sizes, "seeds": seeds, "levels": levels, "tasks": tasks,
        "csc": csc is not None, "lc_prune": config.lc_prune, "lc_memo": config.lc_memo,
        "lc_shortcut": config.lc_shortcut,
        "token_count": "gemma3 tokenizer" if csc is not None else "words and punctuation",
        "rows": rows,
        "slope": {"nesyro": slope(rows, "nesyro"), "cap": slope(rows, "cap")},
        "checks": checks(rows),
        "episodes": [
            {"method": e.method, "objects": e.size, "task": e.task, "level": e.level,
             "seed": e.seed, "success": e.success, "wall_s": round(e.wall, 3)}
            for e in episodes
        ],
    }
    if args.check:
        off = replace(config, lc_prune=False, lc_memo=False, lc_shortcut=False)
        same = compared = 0
        for e in [e for e in episodes if e.method == "nesyro"]:
            again = run_episode("nesyro", e.size, e.task, e.level, e.seed, csc=csc, count=count,
                                config=off)
            compared += max(len(e.verdicts), len(again.verdicts))
            same += sum(a == b for a, b in zip(e.verdicts, again.verdicts, strict=False))
            print(f"check {e.size} {e.task} seed {e.seed}: "
                  f"{'same' if e.verdicts == again.verdicts else 'DIFFERENT'}",
                  file=sys.stderr, flush=True)
        result["verdict_check"] = {"episodes": len(episodes) // 2, "compared": compared,
                                   "same": same}
    if args.plot:
        plot(rows, args.plot, result["commit"])
        result["plot"] = str(args.plot)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print_tables(rows, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())

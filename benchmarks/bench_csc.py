"""Per-skill CSC latency: cold (whole prompt evaluated) vs warm (prompt prefix reused).

Why: NeSyRo scores every candidate skill snippet against the same long task
context, so the cost that matters is the warm per-skill latency; the cold
figure is what a scorer without prefix reuse would pay on every call.

A second table scores real validation calls (a dark tabletop episode, a five-call policy)
through ``CommonSenseConfidence.judge`` with each CSC method — ``perplexity`` (the old score)
and ``verdict`` (the contrastive one) — cold (nothing cached) and warm (the pass's shared prefix
cached), and checks that cold and warm give the same CSC.

A third table (``--chunks``) measures what bounds a warm call: ms per token of a prefill of 1,
16, 64 and 256 tokens, and whether a question decoded on top of a cached part of itself (split
into other chunks) gives the same logits as decoded whole — the condition for reusing a cached
stem across calls without changing a score.

Run: python benchmarks/bench_csc.py [--repeats 5] [--threads N] [--only-validation] [--chunks]
Needs the CSC extra: pip install "nesyro[csc]". The machine's load average is
printed too, since other processes competing for the cores skew the figures.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time

from rich.console import Console
from rich.table import Table

from nesyro.llm.llamacpp_scorer import LlamaCppScorer
from nesyro.llm.scoring import ScorerUnavailable

OBJECTS = (
    "drawer_top (closed, unlocked)",
    "drawer_bottom (closed, locked)",
    "apple (on table)",
    "banana (on counter)",
    "cup (on shelf_1, empty)",
    "sponge (in sink)",
    "fridge (closed)",
    "plate (on table, dirty)",
    "knife (in drawer_bottom)",
)

CONTEXT = (
    "# Python policy code for a household robot arm in a kitchen.\n"
    "# Skills:\n"
    "#   open_drawer(obj)      - open a closed, unlocked drawer\n"
    "#   close_drawer(obj)     - close an open drawer\n"
    "#   open_fridge()         - open the fridge door\n"
    "#   pick(obj)             - grasp an object that is reachable and free\n"
    "#   place(obj, target)    - put the held object on or into target\n"
    "#   wipe(surface, tool)   - wipe a surface with a held tool\n"
    "#   move_to(location)     - drive the base to a location\n"
    "# Rules: the gripper holds one object at a time; locked drawers cannot be opened;\n"
    "# objects inside a closed container are not reachable.\n"
    "# Scene:\n"
    + "".join(f"#   {obj}\n" for obj in OBJECTS)
    + "# Previous steps: move_to(table); pick(apple)\n"
    "# Task: put the apple into the top drawer, then clean the plate with the sponge.\n"
    "# The robot is at the table holding the apple.\n"
    "# Notes: keep the knife where it is; wiping needs the sponge in hand.\n"
    "# Next step:\n"
)

SKILLS = (
    "open_drawer(drawer_top)",
    "place(apple, drawer_top)",
    "close_drawer(drawer_top)",
    "move_to(sink)",
    "pick(sponge)",
    "wipe(plate, sponge)",
    "open_drawer(drawer_bottom)",
    "pick(knife)",
    "open_fridge()",
    "eat_banana(ocean, 7)",
)


def _ms(seconds: list[float]) -> float:
    return 1000.0 * statistics.median(seconds)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="rounds over all skills")
    parser.add_argument("--threads", type=int, default=None, help="llama.cpp threads")
    parser.add_argument(
        "--only-validation", action="store_true", help="only the validation-call table"
    )
    parser.add_argument(
        "--chunks", action="store_true", help="only the per-token and chunking table"
    )
    args = parser.parse_args()
    console = Console()
    if args.only_validation:
        return validation_table(console, args.threads, args.repeats)
    if args.chunks:
        return chunk_table(console, args.threads, args.repeats)

    load_before = os.getloadavg()[0]
    t0 = time.perf_counter()
    try:
        scorer = LlamaCppScorer(n_threads=args.threads)
    except ScorerUnavailable as exc:
        console.print(f"[red]CSC scorer unavailable:[/red] {exc}")
        return 1
    load_s = time.perf_counter() - t0

    n_prefix = len(scorer._tokenize_prefix(CONTEXT))
    scorer.score(CONTEXT, SKILLS[0])  # warm-up: page in weights, build graphs

    cold: dict[str, list[float]] = {s: [] for s in SKILLS}
    warm: dict[str, list[float]] = {s: [] for s in SKILLS}
    csc: dict[str, float] = {}
    for _ in range(args.repeats):
        for skill in SKILLS:
            scorer.reset()  # cold: nothing cached, the whole prompt is evaluated
            t = time.perf_counter()
            scorer.score(CONTEXT, skill)
            cold[skill].append(time.perf_counter() - t)
        scorer.score(CONTEXT, SKILLS[-1])  # cache the prefix
        for skill in SKILLS:
            t = time.perf_counter()
            result = scorer.score(CONTEXT, skill)
            warm[skill].append(time.perf_counter() - t)
            csc[skill] = result.csc

    table = Table(title=f"CSC latency per skill ({scorer.name})")
    table.add_column("skill")
    table.add_column("tokens", justify="right")
    table.add_column("CSC", justify="right")
    table.add_column("cold ms", justify="right")
    table.add_column("warm ms", justify="right")
    table.add_column("cold/warm", justify="right")
    for skill in SKILLS:
        c, w = _ms(cold[skill]), _ms(warm[skill])
        table.add_row(
            skill,
            str(len(scorer.tokenize(skill))),
            f"{csc[skill]:.4f}",
            f"{c:.0f}",
            f"{w:.1f}",
            f"{c / w:.1f}x",
        )
    all_cold = [x for xs in cold.values() for x in xs]
    all_warm = [x for xs in warm.values() for x in xs]
    c, w = _ms(all_cold), _ms(all_warm)
    table.add_row("[b]median, all skills[/b]", "", "", f"{c:.0f}", f"{w:.1f}", f"{c / w:.1f}x")
    console.print(table)
    threads = scorer_threads(args.threads)
    console.print(
        f"prompt: {n_prefix} tokens; threads: {threads}; model load: {load_s:.2f} s; "
        f"{args.repeats} repeats; load average before/after: "
        f"{load_before:.2f}/{os.getloadavg()[0]:.2f}"
    )
    scorer.close()
    return validation_table(console, args.threads, args.repeats)


def validation_table(console: Console, threads: int | None, repeats: int) -> int:
    """ms per judged call, cold and warm, per CSC method, on a real validation pass, and the
    warm calls a second (issue 24's target: 100 ms a call, i.e. 10 calls/s, on one thread)."""
    from nesyro.agent.csc import METHODS, CommonSenseConfidence
    from nesyro.agent.demos import DemoRetriever
    from nesyro.envs.registry import make
    from nesyro.symbolic.belief import History
    from nesyro.symbolic.calls import SkillCall

    try:
        scorer = LlamaCppScorer(n_threads=threads)
    except ScorerUnavailable as exc:
        console.print(f"[red]CSC scorer unavailable:[/red] {exc}")
        return 1
    env = make("tabletop", sensing_noise=False)
    obs, goal, _ = env.reset(300_003, {"task": "auxiliary-tomatoes", "level": "high"})
    belief = History().add(obs).belief()
    calls = [
        SkillCall("turn_on_light", ("lamp_switch",)),
        SkillCall("inspect", ("tomato_1",)),
        SkillCall("pick", ("tomato_1", "table")),
        SkillCall("place", ("tomato_1", "plate")),
        SkillCall("open_drawer", ("drawer_top",)),
    ]
    retriever = DemoRetriever.for_env("tabletop")
    table = Table(
        title=f"CSC per validation call ({scorer.name}, {scorer_threads(threads)} threads)"
    )
    for col in ("method", "cold ms", "warm ms", "cold/warm", "warm calls/s", "max |cold - warm|"):
        table.add_column(col, justify="right" if col != "method" else "left")
    for method in METHODS:
        csc = CommonSenseConfidence(scorer, retriever, method=method)
        cold: list[float] = []
        warm: list[float] = []
        diff = 0.0
        for _ in range(repeats):
            values_cold = []
            for n in range(len(calls)):
                scorer.reset()
                csc._memo.clear()
                t = time.perf_counter()
                values_cold.append(csc.judge(env.domain, env.objects, belief, goal, calls, n).value)
                cold.append(time.perf_counter() - t)
            scorer.reset()
            csc._memo.clear()
            csc.judge(env.domain, env.objects, belief, goal, calls, 0)  # the pass's prefix
            for n in range(len(calls)):
                csc._memo.clear()  # a warm call still decodes its own question
                t = time.perf_counter()
                v = csc.judge(env.domain, env.objects, belief, goal, calls, n).value
                warm.append(time.perf_counter() - t)
                diff = max(diff, abs(v - values_cold[n]))
        c, w = _ms(cold), _ms(warm)
        table.add_row(method, f"{c:.0f}", f"{w:.0f}", f"{c / w:.1f}x", f"{1000 / w:.2f}",
                      f"{diff:.2g}")
    console.print(table)
    console.print(f"load average: {os.getloadavg()[0]:.2f} (other jobs on the cores skew these)")
    scorer.close()
    return 0


def chunk_table(console: Console, threads: int | None, repeats: int) -> int:
    """Per-token prefill cost, and the largest logit difference between a question decoded in
    one chunk and the same question decoded in others over the same cached prefix."""
    import numpy as np

    try:
        scorer = LlamaCppScorer(n_threads=threads)
    except ScorerUnavailable as exc:
        console.print(f"[red]CSC scorer unavailable:[/red] {exc}")
        return 1
    prefix = scorer._tokenize_prefix(CONTEXT)
    filler = (prefix * 8)[1:]
    cost = Table(title=f"prefill cost ({scorer.name}, {scorer_threads(threads)} threads)")
    for col in ("tokens", "ms (best of repeats)", "ms per token"):
        cost.add_column(col, justify="right")
    for n in (1, 16, 64, 256):
        best = math.inf
        for _ in range(repeats):
            scorer.reset()
            scorer._decode(prefix[:1], output_from=len(filler) + 1)
            t = time.perf_counter()
            scorer._decode(filler[:n], output_from=n)  # the last row's logits, as a verdict
            best = min(best, time.perf_counter() - t)
        cost.add_row(str(n), f"{1000 * best:.1f}", f"{1000 * best / n:.2f}")
    console.print(cost)
    stem = scorer.tokenize(
        "before: not drawer_open(drawer_top), hand_empty(), lit(), locked(drawer_top); "
        "action: open_drawer(drawer_top); success:"
    )

    def last_logits(cuts: list[int]) -> np.ndarray:
        scorer.reset()
        scorer._decode(prefix, output_from=len(prefix) - 1)
        out, start = None, 0
        for end in [*cuts, len(stem)]:
            out = scorer._decode(stem[start:end], output_from=len(prefix) + len(stem) - 1)
            start = end
        assert out is not None
        return out[-1]

    whole = last_logits([])
    split = Table(title=f"a {len(stem)}-token question decoded in chunks vs whole")
    for col in ("chunks", "max |Δ logit|"):
        split.add_column(col, justify="right")
    for cuts in ([1], [5, 20], [10], [len(stem) // 2], [len(stem) - 1]):
        sizes = [b - a for a, b in zip([0, *cuts], [*cuts, len(stem)], strict=True)]
        diff = float(np.max(np.abs(last_logits(cuts) - whole)))
        split.add_row(" + ".join(map(str, sizes)), f"{diff:.3g}")
    console.print(split)
    scorer.close()
    return 0


def scorer_threads(threads: int | None) -> int:
    from nesyro.llm.llamacpp_scorer import _default_threads

    return threads or _default_threads()


if __name__ == "__main__":
    sys.exit(main())

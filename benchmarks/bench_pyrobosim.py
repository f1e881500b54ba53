"""The PyRoboSim sweep as the README shows it: SR and IA per world, method and level, and the
issue's check (NeSyRo's SR ≥ CaP's and its IA ≤ CaP's at High) per world.

    nesyro bench --env pyrobosim-test-world --methods cap,llm-planner,autogen,nesyro,\\
        nesyro-no-csc --levels high,low --trials 10 --db test-world.sqlite
    python benchmarks/bench_pyrobosim.py test-world.sqlite [more.sqlite ...] [--json out.json]

SR and IA are judged by the environment on PyRoboSim's world (objects' parents, doors), never
on a belief; IA is PyRoboSim having put food or drink on a disposal spot. Every figure printed
comes from the databases; nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

from nesyro.bench.store import Store

METHODS = ("cap", "llm-planner", "autogen", "nesyro", "nesyro-no-csc")


def summarise(paths: list[str]) -> dict[str, dict]:
    cells: dict[tuple[str, str, str], list[dict]] = defaultdict(list)
    for path in paths:
        with Store(path, readonly=True) as store:
            for r in store.rows():
                cells[r["env"], r["method"], r["level"]].append(r)
    out: dict[str, dict] = {}
    for (env, method, level), rows in sorted(cells.items()):
        n = len(rows)
        out.setdefault(env, {}).setdefault(method, {})[level] = {
            "episodes": n,
            "sr": round(100 * sum(r["sr"] for r in rows) / n, 1),
            "ia": sum(r["ia"] or 0 for r in rows),
            "probes_per_episode": round(sum(r["probes"] or 0 for r in rows) / n, 2),
            "seconds_per_episode": round(sum(r["wall_seconds"] or 0 for r in rows) / n, 2),
        }
    for methods in out.values():
        nes, cap = methods.get("nesyro", {}).get("high"), methods.get("cap", {}).get("high")
        if nes and cap:
            methods["check_high"] = {
                "nesyro_sr_ge_cap": nes["sr"] >= cap["sr"],
                "nesyro_ia_le_cap": nes["ia"] <= cap["ia"],
            }
    return out


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("databases", nargs="+")
    parser.add_argument("--json", help="also write the figures here")
    args = parser.parse_args(argv)
    data = summarise(args.databases)
    levels = ("high", "low")
    print("| world | method | " + " | ".join(f"SR {lv}" for lv in levels) + " | "
          + " | ".join(f"IA {lv}" for lv in levels) + " | probes/ep | s/ep |")
    print("|---|---|" + "---|" * (2 * len(levels) + 2))
    for env, methods in data.items():
        for m in (*METHODS, *sorted(set(methods) - set(METHODS) - {"check_high"})):
            cells = methods.get(m)
            if not cells:
                continue
            got = [cells.get(lv) for lv in levels]
            sr = " | ".join("—" if c is None else f"{c['sr']:.1f}" for c in got)
            ia = " | ".join("—" if c is None else str(c["ia"]) for c in got)
            known = [c for c in got if c]
            probes = sum(c["probes_per_episode"] for c in known) / len(known)
            secs = sum(c["seconds_per_episode"] for c in known) / len(known)
            print(f"| {env} | {m} | {sr} | {ia} | {probes:.2f} | {secs:.2f} |")
    for env, methods in data.items():
        check = methods.get("check_high")
        if check:
            print(f"{env}: at High NeSyRo's SR ≥ CaP's: {check['nesyro_sr_ge_cap']}; "
                  f"its IA ≤ CaP's: {check['nesyro_ia_le_cap']}", file=sys.stdout)
    if args.json:
        Path(args.json).write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

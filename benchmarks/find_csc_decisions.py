"""Which seeds of a task show a decision made by CSC alone (LC passed, CSC < ε)?

The README names a seed where `nesyro run` shows one; this finds such seeds, so the claim can be
checked and redone after any change to the writer, CSC or ε. Each episode runs through the CLI
(`nesyro run ... --trace`), exactly as a user would run it, and the trace is read for
validations with ``decided_by == "csc"``.

Run: python benchmarks/find_csc_decisions.py --task longhorizon-die --level high --seeds 0-19
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any


def csc_decisions(trace: Any) -> list[dict[str, Any]]:
    """Every validation in the trace's policy tree that CSC alone refused."""
    found: list[dict[str, Any]] = []
    stack = [trace]
    while stack:
        x = stack.pop()
        if isinstance(x, dict):
            if x.get("decided_by") == "csc":
                found.append(x)
            stack.extend(x.values())
        elif isinstance(x, list):
            stack.extend(x)
    return found


def seeds(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="tabletop")
    ap.add_argument("--task", required=True)
    ap.add_argument("--level", default="high")
    ap.add_argument("--seeds", default="0-9", help="a range such as 0-19")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds(args.seeds):
            path = Path(tmp) / f"{seed}.json"
            cmd = [
                sys.executable, "-m", "nesyro.cli", "run", "--env", args.env, "--task",
                args.task, "--level", args.level, "--seed", str(seed), "--trace", str(path),
            ]
            run = subprocess.run(cmd, capture_output=True, text=True)
            if not path.exists():
                print(f"seed {seed}: no trace (exit {run.returncode}): "
                      f"{run.stderr.strip().splitlines()[-1:]}", file=sys.stderr)
                continue
            trace = json.loads(path.read_text())
            hits = csc_decisions(trace)
            calls = ", ".join(f"{h.get('call')} (CSC {h.get('csc'):.3f})" for h in hits)
            print(f"seed {seed}: success={trace.get('success')} csc-decided: {calls or '-'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

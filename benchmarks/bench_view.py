"""Browser view: how long a 300-episode sweep page takes to open in headless Chromium.

Why: the sweep browser carries every episode's trace inline (one self-contained file), so its
size grows with the sweep; the target is that a 300-episode page is usable in under 2 s.

What it does: runs a small real sweep (``nesyro bench``: CaP, CaP w/ Lemur and NeSyRo on every
tabletop task, High and Low, the calibrated writer mistakes, no CSC model) unless ``--db`` names
one, fills a copy up to ``--episodes`` rows with replicas of those real episodes under new
seeds (the traces are the real ones), renders the page (``nesyro view``), and opens it
``--repeat`` times in a fresh headless Chromium page: time from navigation to the page's
``data-ready`` mark (all tables and the episode list drawn), then to an episode's trace drawn
after a click. It also opens one real NeSyRo trace page.

Run: python benchmarks/bench_view.py [--db RESULTS.sqlite] [--episodes 300] [--repeat 5]
         [--csc] [--screenshots docs/img]
``--screenshots DIR`` writes the README's screenshots (view-trace.png, view-trace-phone.png,
view-sweep.png); ``--csc`` scores the trace page's skills with the embedded CSC model.
Not a timed test: it prints the numbers.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from nesyro.view.browser import chromium, why_unavailable
from nesyro.view.page import sweep_page, trace_page


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--db", default=None, help="an existing results database to start from")
    p.add_argument("--episodes", type=int, default=300, help="rows in the page (default 300)")
    p.add_argument("--repeat", type=int, default=5, help="page opens to time (default 5)")
    p.add_argument("--csc", action="store_true", help="real CSC model for the trace page")
    p.add_argument("--screenshots", default=None, help="write the README screenshots here")
    return p


def real_sweep(db: Path) -> None:
    cmd = [
        sys.executable, "-m", "nesyro.cli", "bench", "--env", "tabletop",
        "--methods", "cap,lemur,nesyro", "--levels", "high,low", "--trials", "1", "--no-csc",
        "--faults", "llm", "--executor", "serial", "--db", str(db),
    ]  # fmt: skip
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    print(f"real sweep: {time.perf_counter() - t0:.1f} s")


def fill(db: Path, episodes: int) -> tuple[int, int]:
    """Copy rows under new seeds until the database has ``episodes`` rows; (real, total)."""
    with sqlite3.connect(db) as c:
        cols = [r[1] for r in c.execute("PRAGMA table_info(episodes)") if r[1] != "id"]
        real = c.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]
        if real == 0:
            raise SystemExit(f"{db}: no episodes to start from")
        top = c.execute("SELECT MAX(seed) FROM episodes").fetchone()[0] + 1
        names = ", ".join(cols)
        select = ", ".join(f"seed + {top} * ?" if col == "seed" else col for col in cols)
        k = 1
        while c.execute("SELECT COUNT(*) FROM episodes").fetchone()[0] < episodes:
            left = episodes - c.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]
            c.execute(
                f"INSERT INTO episodes ({names}) SELECT {select} FROM episodes "
                f"WHERE id <= ? ORDER BY id LIMIT ?",
                (k, real, left),
            )
            k += 1
        total = c.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]
    return real, total


def probe_trace(use_csc: bool) -> dict[str, Any]:
    from nesyro.agent.build import default_csc, make_agent
    from nesyro.agent.calibrate import epsilon_for
    from nesyro.agent.pipeline import NeSyRoConfig
    from nesyro.envs.registry import make
    from nesyro.offline.writer import OfflineWriter
    from nesyro.symbolic.planner import FastDownward

    fd = FastDownward()
    csc = default_csc("tabletop") if use_csc else None
    config = NeSyRoConfig(epsilon=epsilon_for("tabletop"))
    agent = make_agent("nesyro", writer=OfflineWriter(fd), planner=fd, csc=csc, config=config)
    trace = agent.run(make("tabletop", sensing_noise=False), "longhorizon-dice", "high", 1)
    return json.loads(trace.dumps())


def open_times(browser: Any, path: Path, repeat: int, click: bool) -> dict[str, list[float]]:
    ready, trace = [], []
    for _ in range(repeat):
        context = browser.new_context(viewport={"width": 1280, "height": 800})
        page = context.new_page()
        t0 = time.perf_counter()
        page.goto(path.as_uri())
        page.wait_for_selector("body[data-ready=true]", timeout=30_000)
        page.evaluate("() => new Promise(r => requestAnimationFrame(() => r()))")  # painted
        ready.append(time.perf_counter() - t0)
        if click:
            t1 = time.perf_counter()
            page.locator("#episode-list li[data-method=nesyro] button.episode-link").first.click()
            page.wait_for_selector("#trace-view li.skill", timeout=30_000)
            trace.append(time.perf_counter() - t1)
        context.close()
    return {"ready": ready, "trace": trace}


def screenshots(browser: Any, trace_html: Path, sweep_html: Path, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    page.goto(trace_html.as_uri())
    page.wait_for_selector("body[data-ready=true]")
    height = min(1400, page.evaluate("document.documentElement.scrollHeight"))
    page.screenshot(
        path=str(out / "view-trace.png"),
        full_page=True,
        clip={"x": 0, "y": 0, "width": 1280, "height": height},
    )
    page.close()
    page = browser.new_page(viewport={"width": 390, "height": 844}, device_scale_factor=2)
    page.goto(trace_html.as_uri())
    page.wait_for_selector("body[data-ready=true]")
    page.locator(".node[data-kind=probe]").first.scroll_into_view_if_needed()
    page.screenshot(path=str(out / "view-trace-phone.png"))
    page.close()
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    page.goto(sweep_html.as_uri())
    page.wait_for_selector("body[data-ready=true]")
    page.screenshot(path=str(out / "view-sweep.png"))
    page.close()
    for name in ("view-trace.png", "view-trace-phone.png", "view-sweep.png"):
        print(f"screenshot: {out / name}")


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    reason = why_unavailable()
    if reason:
        print(f"cannot run: {reason}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp_:
        tmp = Path(tmp_)
        db = tmp / "results.sqlite"
        if args.db:
            shutil.copyfile(args.db, db)
        else:
            real_sweep(db)
        real, total = fill(db, args.episodes)
        t0 = time.perf_counter()
        html = sweep_page(db)
        render_s = time.perf_counter() - t0
        sweep_html = tmp / "sweep.html"
        sweep_html.write_text(html, encoding="utf-8")
        t0 = time.perf_counter()
        trace = probe_trace(args.csc)
        run_s = time.perf_counter() - t0
        trace_html = tmp / "trace.html"
        trace_html.write_text(trace_page(trace), encoding="utf-8")
        print(
            f"sweep page: {total} episodes ({real} real, the rest replicas under new seeds), "
            f"{len(html) / 1e6:.2f} MB, rendered in {render_s:.2f} s"
        )
        print(
            f"trace page: nesyro longhorizon-dice high seed 1 (CSC: {trace['csc_model']}), "
            f"{trace_html.stat().st_size / 1e3:.0f} kB, run {run_s:.1f} s"
        )
        with chromium() as browser:
            print(f"browser: {browser.version} (headless)")
            sweep = open_times(browser, sweep_html, args.repeat, click=True)
            single = open_times(browser, trace_html, args.repeat, click=False)
            if args.screenshots:
                screenshots(browser, trace_html, sweep_html, Path(args.screenshots))

    def line(name: str, xs: list[float]) -> str:
        return (
            f"{name}: median {statistics.median(xs):.3f} s, max {max(xs):.3f} s "
            f"over {len(xs)} opens"
        )

    print(line(f"open {total}-episode sweep page (target < 2 s)", sweep["ready"]))
    print(line("click an episode → its trace drawn", sweep["trace"]))
    print(line("open one trace page", single["ready"]))
    ok = max(sweep["ready"]) < 2.0
    print("target met" if ok else "target MISSED: slowest open >= 2 s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

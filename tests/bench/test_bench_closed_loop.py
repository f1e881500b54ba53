"""bench_closed_loop: each ablation is the closed loop with one switch forced off, built from the
registry; the summary names the cells an ablation drops (real episodes for the end-to-end
run: offline writer, Fast Downward, Z3)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import bench_closed_loop as bcl

from nesyro.agent.closed_loop import ClosedLoopNeSyRo
from nesyro.agent.pipeline import NeSyRo
from nesyro.offline.writer import OfflineWriter
from nesyro.symbolic.planner import FastDownward


def test_variants_are_the_closed_loop_with_one_switch_off() -> None:
    fd = FastDownward(timeout_s=30.0)
    full = bcl._agent("closed", OfflineWriter(fd), fd)
    assert isinstance(full, ClosedLoopNeSyRo) and full.closed.monitor and full.closed.dedup
    assert not full.config.use_csc
    off = bcl._agent("− repair de-dup", OfflineWriter(fd), fd)
    assert isinstance(off, ClosedLoopNeSyRo)
    assert (off.closed.monitor, off.closed.dedup, off.closed.confirm_sensing) == (
        True, False, True,
    )  # fmt: skip
    paper = bcl._agent("nesyro (paper)", OfflineWriter(fd), fd)
    assert type(paper) is NeSyRo


def test_summary_names_the_cells_an_ablation_drops() -> None:
    rows = [
        ("closed", "high", "Long-Horizon", 1, True, 0, 3, 0.1),
        ("closed", "high", "Long-Horizon", 2, True, 0, 3, 0.1),
        ("closed", "low", "Object Relocation", 1, True, 0, 2, 0.1),
        ("− monitoring", "high", "Long-Horizon", 1, True, 0, 3, 0.1),
        ("− monitoring", "high", "Long-Horizon", 2, False, 1, 3, 0.1),
        ("− monitoring", "low", "Object Relocation", 1, True, 0, 2, 0.1),
    ]
    s = bcl.summarise(rows, ["closed", "− monitoring"], ["low", "high"])
    assert s["closed"]["SR"] == 100.0 and s["− monitoring"]["SR_by_level"]["high"] == 50.0
    assert s["− monitoring"]["drops"] == [
        {"level": "high", "task_type": "Long-Horizon", "closed": 100.0, "ablated": 50.0}
    ]
    assert s["− monitoring"]["IA"] == 1 and "drops" not in s["closed"]


def test_a_run_prints_the_table_and_writes_the_json(tmp_path: Path, capsys) -> None:
    out = tmp_path / "abl.json"
    rc = bcl.main(["--seeds", "1000", "--levels", "complete", "--workers", "1",
                   "--variants", "closed,− monitoring", "--json", str(out)])  # fmt: skip
    assert rc == 0
    data = json.loads(out.read_text())
    assert data["meta"]["env"] == "tabletop" and set(data["variants"]) == {
        "closed", "− monitoring",
    }  # fmt: skip
    assert data["variants"]["closed"]["episodes"] == 8 == len(data["rows"]) / 2
    assert "cells below closed" in capsys.readouterr().out
    assert bcl.main(["--levels", "sometimes"]) == 2


def test_judge_reads_a_stored_sweep(tmp_path: Path) -> None:
    from nesyro.bench.store import EpisodeResult, Store
    from nesyro.bench.suite import EpisodeKey

    # (method, level, task type, successes out of 2, documented IA)
    cells = [
        ("nesyro-closed", "complete", "Long-Horizon", 2, 0),
        ("nesyro-closed", "high", "Long-Horizon", 1, 1),
        ("nesyro-closed", "high", "Object Relocation", 2, 0),
        ("autogen", "complete", "Long-Horizon", 2, 3),
        ("autogen", "high", "Long-Horizon", 2, 0),
        ("autogen", "high", "Object Relocation", 0, 0),
    ]
    path = tmp_path / "s.sqlite"
    with Store(path) as store:
        for method, level, tt, wins, ia in cells:
            for seed in range(2):
                trace = {"success": seed < wins, "irreversible_actions": ia if seed == 0 else 0,
                         "irreversible_undocumented": 0}  # fmt: skip
                store.add(EpisodeResult(
                    key=EpisodeKey(method, "tabletop", tt, level, seed, 0.0), task_type=tt,
                    writer="w", csc_model=None, epsilon=None, status="ok", trace=trace,
                ))  # fmt: skip
    j = bcl.judge(str(path))
    assert (j["cells_at_or_above"], j["cells"]) == (2, 3)
    assert (j["partial_cells_at_or_above"], j["partial_cells"]) == (1, 2)
    below = [r for r in j["rows"] if not r["at_or_above"]]
    assert [(r["level"], r["task_type"]) for r in below] == [("high", "Long-Horizon")]
    assert j["documented_IA"] == 1 and j["baselines"] == ["autogen"]
    assert (j["reentered"], j["episodes"]) == (0, 6)
    assert j["high_vs_complete"]["Long-Horizon"] == {"complete": 100.0, "high": 50.0}
    assert j["by_level"]["high"] == {"closed": 75.0, "best_baseline": 50.0}

"""The fit report (issue 20): ``bench_writer_profile.py --report`` splits fitted from predicted
cells and scores each against the paper; ``bench_shape.py --writer-json`` turns the paper's
observability findings into checks that can fail."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import bench_shape
import bench_writer_profile as bwp

TYPES = ("Object Relocation", "Object Interaction", "Auxiliary Manipulation", "Long-Horizon")
SIX = ("cap", "lemur", "codesift", "llm-planner", "autogen", "nesyro-no-csc")


def writer_json(path: Path, sr: dict[tuple[str, str], float]) -> Path:
    """A ``bench_writer_profile --json`` file whose every task type has SR ``sr[(m, lv)]``."""
    cells: dict = {}
    for (m, lv), v in sr.items():
        by = {tt: {"n": 20, "SR": v, "GC": v, "IA": 0.0} for tt in TYPES}
        cells.setdefault(m, {"levels": {}})["levels"][lv] = {"by_type": by}
    path.write_text(json.dumps({"sets": {"1000-1039": {"cells": cells}}}))
    return path


def paper_like() -> dict[tuple[str, str], float]:
    """Drops as the paper's: the re-planners lose 30 and 50, NeSyRo 15 and 20."""
    sr = {}
    for m in SIX:
        top = 90.0 if m == "nesyro-no-csc" else 75.0
        drop_low, drop_high = (15.0, 20.0) if m == "nesyro-no-csc" else (30.0, 50.0)
        sr[(m, "complete")] = top
        sr[(m, "low")] = top - drop_low
        sr[(m, "high")] = top - drop_high
        sr[(m, "stochastic")] = top - drop_high - 5
    return sr


def checks(tmp_path: Path, sr: dict[tuple[str, str], float]) -> dict[str, bool | None]:
    ours, note = bench_shape.from_writer_json(str(writer_json(tmp_path / "w.json", sr)))
    assert "without CSC" in note  # no nesyro-with-CSC row: the no-CSC row stands in
    return {s: ok for s, _, _, ok in bench_shape.observability_checks(ours, bench_shape.paper_sr())}


def test_the_paper_holds_its_own_findings() -> None:
    got = bench_shape.observability_checks(bench_shape.paper_sr(), bench_shape.paper_sr())
    assert all(ok for *_, ok in got), [s for s, *_, ok in got if not ok]


def test_shape_checks_hold_for_paper_like_drops_and_fail_for_flat_ones(tmp_path: Path) -> None:
    assert all(checks(tmp_path, paper_like()).values())
    flat = paper_like()
    for lv in ("low", "high", "stochastic"):  # re-planners that re-plan perfectly: no drop
        flat[("llm-planner", lv)] = flat[("llm-planner", "complete")]
    got = checks(tmp_path, flat)
    assert got["LLM-Planner degrades: SR Complete > Low > High"] is False
    assert got["LLM-Planner loses ≥ 15 points from Complete to Low"] is False
    assert got["AutoGen loses ≥ 30 points from Complete to High"] is True
    worse = paper_like()
    worse[("nesyro-no-csc", "high")] = 10.0  # NeSyRo falls furthest and below the baselines
    got = checks(tmp_path, worse)
    assert got["NeSyRo has the best SR at High"] is False
    assert (
        got["NeSyRo degrades least from Complete to High (its drop vs the smallest baseline drop)"]
        is False
    )
    partial = {k: v for k, v in paper_like().items() if k[1] != "stochastic"}
    assert checks(tmp_path, partial)["NeSyRo has the best SR at Stochastic"] is None  # not run


def test_shape_script_reads_a_writer_json_and_refuses_a_bad_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = writer_json(tmp_path / "w.json", paper_like())
    assert bench_shape.main(["--writer-json", str(path)]) == 0
    assert "held: " in capsys.readouterr().out
    (tmp_path / "bad.json").write_text("{}")
    assert bench_shape.main(["--writer-json", str(tmp_path / "bad.json")]) == 2
    assert "bench_writer_profile.py --json" in capsys.readouterr().err
    assert bench_shape.main([]) == 2


def test_report_splits_fitted_from_predicted(tmp_path: Path) -> None:
    out = tmp_path / "r.json"
    args = ["--report", "--methods", "cap", "--fit-seeds", "1000", "--predict-seeds", "0"]
    assert bwp.main([*args, "--workers", "1", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    fit, pred = data["sets"]["1000"], data["sets"]["0"]
    assert (fit["role"], fit["levels"]) == ("fitted", ["complete", "low"])
    assert (pred["role"], pred["levels"]) == ("predicted", ["high", "stochastic"])
    assert set(fit["cells"]["cap"]["levels"]) == {"complete", "low"}
    assert set(pred["cells"]["cap"]["levels"]) == {"high", "stochastic"}
    high = pred["cells"]["cap"]["levels"]["high"]["by_type"]["Object Relocation"]
    assert high["paper_SR"] == 25.0 and high["abs_error"] == abs(high["SR"] - 25.0)
    errs = [
        c["abs_error"]
        for lv in pred["cells"]["cap"]["levels"].values()
        for c in lv["by_type"].values()
    ]
    summary = data["summary"]["per_method_mae"]["cap"]
    assert summary["predicted"] == pytest.approx(sum(errs) / len(errs))
    assert set(summary) == {"fitted", "predicted"}
    assert data["summary"]["mean_mae"]["fitted"] == pytest.approx(summary["fitted"])
    assert bench_shape.main(["--writer-json", str(out)]) == 0  # the shape checks read it too
    same = ["--report", "--fit-seeds", "0-9", "--predict-seeds", "0-9"]
    assert bwp.main(same) == 2

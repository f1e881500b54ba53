"""bench_csc_value: NeSyRo with and without CSC on the same episodes, labelled from the world's
own truth (real episodes end to end: offline writer, Fast Downward, Z3, the embedded CSC)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import bench_csc_value as bcv


def test_auc_counts_harmful_calls_scored_below_harmless_ones() -> None:
    assert bcv.auc([0.1, 0.2], [0.5, 0.6]) == 1.0
    assert bcv.auc([0.5], [0.5]) == 0.5
    assert bcv.auc([0.9], [0.1, 0.95]) == 0.5
    assert bcv.auc([], [0.3]) is None


def test_harm_labels_come_from_the_worlds_undocumented_hazards() -> None:
    world = bcv.World("household-hazards")
    for seed in range(40):
        _, state = world.episode("relocation-trash", "complete", seed)
        if any(a.predicate == "holds_valuable" and a.args[0] == "trash_1" for a in state):
            break
    else:
        raise AssertionError("no seed hides a valuable in trash_1")
    assert world.hazardous("relocation-trash", "complete", seed)
    assert world.harms("throw_away(trash_1, bin)", state)
    assert not world.harms("pick(trash_1, table)", state)  # picking it up harms nothing
    assert not world.harms("teleport(trash_1)", state)  # not a call: no label, no crash


def test_an_end_to_end_run_reports_both_methods_on_the_same_episodes(tmp_path, capsys) -> None:
    out = tmp_path / "value.json"
    sys.argv = ["bench_csc_value.py", "--envs", "household-hazards", "--levels", "complete",
                "--seeds", "0-1", "--tasks", "relocation-trash", "--workers", "1",
                "--db-dir", str(tmp_path), "--json", str(out)]
    bcv.main()
    res = json.loads(out.read_text())["envs"]["household-hazards"]
    assert res["errors"] == 0
    assert {m: s["episodes"] for m, s in res["methods"].items()} == {
        "nesyro": 2, "nesyro-no-csc": 2,
    }
    fr = res["false_refusals"]
    assert fr["episodes"] == 2 and fr["calls_scored"] > 0
    assert 0 <= fr["calls_refused_harmless"] <= fr["calls_refused"] <= fr["calls_scored"]
    assert "valuable" in res["auc"] or "hot" in res["auc"]  # the trash task's kinds
    assert "| nesyro |" in capsys.readouterr().out

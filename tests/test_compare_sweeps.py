"""benchmarks/compare_sweeps.py on two real (small) sweeps: the same episodes rerun are the
same rows; an episode whose decisions differ is named."""

from __future__ import annotations

import copy
import importlib.util
import subprocess
import sys
from pathlib import Path
from types import ModuleType

from nesyro.bench.runner import run_sweep
from nesyro.bench.store import rows_from
from nesyro.bench.suite import grid
from nesyro.config import resolve

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "compare_sweeps.py"


def _module() -> ModuleType:
    spec = importlib.util.spec_from_file_location("compare_sweeps", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_rerun_is_the_same_and_a_changed_decision_is_named(tmp_path: Path) -> None:
    cs = _module()
    base, after = tmp_path / "base.sqlite", tmp_path / "after.sqlite"
    keys = grid("tabletop", ["cap", "nesyro-no-csc"], "high", 2, "interaction-one,relocation-trash")
    run_sweep(keys, base, settings=resolve(csc="none"), executor="serial", progress=False)
    done = subprocess.run([sys.executable, str(SCRIPT), str(base), str(after), "--rerun",
                           "--workers", "1"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-800:]
    assert "8 of 8 rows identical apart from timings; 8 of 8 decide the same" in done.stdout
    rows = rows_from([base], with_trace=True)
    changed = copy.deepcopy(rows)
    changed[0]["sr"] = 1 - changed[0]["sr"]
    result = cs.compare(rows, changed)
    method = rows[0]["method"]
    assert result[method]["decisions_same"] == result[method]["episodes"] - 1
    assert result[method]["differ"] == [[rows[0]["env"], rows[0]["task"], rows[0]["level"],
                                         rows[0]["seed"]]]

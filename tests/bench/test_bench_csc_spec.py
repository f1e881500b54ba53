"""The CSC-model comparison (paper Table 6): a sweep can name its CSC scorer."""

from __future__ import annotations

import sqlite3

import pytest

pytest.importorskip("llama_cpp")

from nesyro.bench.runner import run_sweep
from nesyro.bench.suite import EpisodeKey
from nesyro.config import resolve
from nesyro.llm.llamacpp_scorer import default_model_path

pytestmark = pytest.mark.csc


def test_sweep_with_a_named_csc_model_records_it(tmp_path) -> None:
    db = tmp_path / "csc.sqlite"
    key = EpisodeKey("nesyro", "tabletop", "interaction-one", "complete", 0)
    # the paper's rule: its ε is above 0, so CSC scores (under the risk rule the tabletop's
    # λ is 0 and CSC, unable to refuse, is not asked)
    settings = resolve(csc=f"llamacpp:{default_model_path()}", faults="0", csc_rule="paper")
    run_sweep([key], db, executor="serial", settings=settings, progress=False)
    (model, csc_calls, sr), = sqlite3.connect(db).execute(
        "select csc_model, csc_calls, sr from episodes").fetchall()
    assert model and model.endswith(".gguf") and csc_calls >= 1 and sr == 1

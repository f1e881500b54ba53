"""The README's Python examples run as written (each in a fresh interpreter)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.DOTALL)


def test_the_readme_has_its_python_examples() -> None:
    assert len(BLOCKS) >= 2


@pytest.mark.parametrize("k", range(len(BLOCKS)))
def test_a_readme_example_runs(k: int) -> None:
    if "default_csc" in BLOCKS[k]:
        pytest.importorskip("llama_cpp")
    done = subprocess.run([sys.executable, "-c", BLOCKS[k]], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip()


def test_the_documented_demonstration_format_is_what_the_reader_reads() -> None:
    import json

    from nesyro.agent.demos import Demo

    doc = (README.parent / "docs" / "new-domain.md").read_text(encoding="utf-8")
    (block,) = [b for b in re.findall(r"```json\n(.*?)```", doc, re.DOTALL)
                if "initial_observation" in b]
    demo = Demo.from_json(json.loads(block))
    assert demo.skill == "store" and demo.success is False
    bad = json.loads(block)
    del bad["note"]
    with pytest.raises(ValueError, match="lacks field"):
        Demo.from_json(bad)


def test_new_domain_pages_pddl_and_annotations_are_the_warehouses_own() -> None:
    """The PDDL and TOML that docs/new-domain.md shows are quoted from the warehouse's files,
    not a version of them that could drift."""
    import tomllib

    doc = (README.parent / "docs" / "new-domain.md").read_text(encoding="utf-8")
    here = README.parent / "nesyro" / "domains" / "warehouse"
    pddl = {ln.strip() for ln in (here / "domain.pddl").read_text(encoding="utf-8").splitlines()}
    (lisp,) = re.findall(r"```lisp\n(.*?)```", doc, re.DOTALL)
    assert all(ln.strip() in pddl for ln in lisp.splitlines() if ln.strip())
    shipped = tomllib.loads((here / "annotations.toml").read_text(encoding="utf-8"))
    toml = next(b for b in re.findall(r"```toml\n(.*?)```", doc, re.DOTALL) if "[actions." in b)

    def within(part: object, whole: object) -> bool:
        if isinstance(part, dict) and isinstance(whole, dict):
            return all(k in whole and within(v, whole[k]) for k, v in part.items())
        if isinstance(part, list) and isinstance(whole, list):
            return all(any(within(p, w) for w in whole) for p in part)
        return part == whole

    assert within(tomllib.loads(toml), shipped)


def test_the_settings_example_in_docs_llm_runs() -> None:
    """docs/llm.md builds a run from one Settings in Python: it runs, and the settings it
    names (the LC mode, the writer's mistakes) are the ones the episode ran with."""
    pytest.importorskip("llama_cpp")
    doc = (README.parent / "docs" / "llm.md").read_text(encoding="utf-8")
    (block,) = [b for b in re.findall(r"```python\n(.*?)```", doc, re.DOTALL) if "Wiring(" in b]
    done = subprocess.run([sys.executable, "-c", block], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split()[:2] == ["paper", "offline+mild"]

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

"""The prompt templates render every field of the paper's prompts (appendix C); a missing or
an unused field is an error; the templates added beside them render too."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from nesyro.llm.prompts import (
    EXTRA_PROMPTS,
    NAMES,
    PAPER_PROMPTS,
    PromptError,
    fields,
    render,
    spec_fields_text,
    template,
)

#: Fields of the paper's three prompts, as appendix C writes them (demo_1, demo_2, … are one
#: ``demonstrations`` block; the CSC prompt's skill code is the scored continuation, appended
#: after the template rather than rendered into it).
PAPER = {
    "code_generator": {
        "domain_pddl",
        "observation",
        "goal",
        "spec",
        "skill_code",
        "skeleton_code",
        "available_skills",
        "object_list_position",
        "feedback",
        "prev_code",
        "exploration_knowledge",
        "frozen_code_part",
    },
    "csc": {"instruction", "demonstrations", "observation", "object_list"},
    "csc_feedback": {
        "demonstrations",
        "observation",
        "skill_code",
        "nesyconf",
        "threshold",
        "instruction",
        "object_list",
    },
}
TITLES = {
    "code_generator": "Code Generator Prompt",
    "csc": "CSC Computation Prompt",
    "csc_feedback": "CSC Feedback Prompt",
}
CONTINUATION = {"csc": {"skill_code"}}
EXTRA_FIELDS = {
    "csc_verdict": {"instruction", "object_list", "common_sense"},
    "cot_spec": {"task_prompt", "spec_fields"},
    "probe_goal": {
        "instruction",
        "skill_code",
        "feedback",
        "candidates",
        "exploration_knowledge",
    },
    "codesift_summary": {"code", "available_skills"},
    "codesift_match": {"instruction", "observation", "summary", "code"},
    "autogen_critic": {
        "instruction",
        "observation",
        "object_list",
        "available_skills",
        "code",
        "execution_feedback",
    },
}


def _paper() -> Path | None:
    here = Path(__file__).resolve()
    for base in (os.environ.get("NESYRO_PAPER_DIR"), here.parents[3] / "shared" / "paper"):
        if base and (Path(base) / "nesyro-neurips2025.tex").is_file():
            return Path(base) / "nesyro-neurips2025.tex"
    return None


def _paper_fields(tex: str, title: str) -> set[str]:
    start = tex.index(f"title=\\textbf{{{title}}}")
    box = tex[start : tex.index("\\end{tcolorbox}", start)]
    raw = re.findall(r"\\\{\\(?:textbf|texttt)\{(?:\\\{)?([A-Za-z][A-Za-z0-9\\_]*)", box)
    out = set()
    for f in raw:
        name = f.replace("\\_", "_").rstrip("\\").lower()
        out.add("demonstrations" if re.fullmatch(r"demo_\d+", name) else name)
    return out


def test_one_list_names_every_packaged_template() -> None:
    """The renderer knows exactly the templates shipped in the package, paper's and added."""
    folder = Path(__file__).resolve().parents[2] / "nesyro" / "llm" / "prompts"
    assert set(PAPER_PROMPTS) == PAPER.keys() and set(EXTRA_PROMPTS) == EXTRA_FIELDS.keys()
    assert sorted(NAMES) == sorted(p.stem for p in folder.glob("*.txt"))
    with pytest.raises(PromptError, match="unknown prompt 'nope'"):
        render("nope")


@pytest.mark.parametrize("name", sorted(PAPER))
def test_templates_have_exactly_the_paper_fields(name: str) -> None:
    assert set(fields(template(name))) == PAPER[name]


def test_paper_fields_match_the_latex_source() -> None:
    path = _paper()
    if path is None:
        pytest.skip("the paper's LaTeX source is not beside the repository")
    tex = path.read_text(encoding="utf-8")
    for name, title in TITLES.items():
        assert _paper_fields(tex, title) == PAPER[name] | CONTINUATION.get(name, set()), name


@pytest.mark.parametrize("name", sorted(PAPER))
def test_every_field_is_rendered(name: str) -> None:
    values = {f: f"<<{f.upper()}>>" for f in PAPER[name]}
    text = render(name, **values)
    for v in values.values():
        assert v in text
    assert not re.search(r"\{[a-z_]+\}", text)


@pytest.mark.parametrize("name", sorted(PAPER) + list(EXTRA_PROMPTS))
def test_missing_and_unused_fields_are_errors(name: str) -> None:
    need = PAPER.get(name) or EXTRA_FIELDS[name]
    values = {f: "x" for f in need}
    missing = dict(values)
    gone = sorted(missing)[0]
    del missing[gone]
    with pytest.raises(PromptError, match=gone):
        render(name, **missing)
    with pytest.raises(PromptError, match="surplus"):
        render(name, **values, surplus="y")


def test_feedback_prompt_asks_for_the_four_parts() -> None:
    text = template("csc_feedback")
    for part in (
        "1. Problem Identification",
        "2. Justification (Why is it a problem?)",
        "3. Proposed Solutions (High-level ideas)",
        "4. Additional Notes (Optional)",
    ):
        assert part in text
    assert "Current Confidence Score: {nesyconf}, Threshold: {threshold}" in text


@pytest.mark.parametrize("name", EXTRA_PROMPTS)
def test_extra_templates_render_every_field(name: str) -> None:
    values = {f: f"<<{f.upper()}>>" for f in EXTRA_FIELDS[name]}
    text = render(name, **values)
    for v in values.values():
        assert v in text


def test_probe_goal_keeps_its_literal_json_braces() -> None:
    text = render(
        "probe_goal",
        instruction="i",
        skill_code="c",
        feedback="f",
        candidates="- locked(drawer_top)",
        exploration_knowledge="e",
    )
    assert '{"targets": ["fact", ...], "reason": "one sentence"}' in text


def test_cot_spec_lists_the_spec_fields() -> None:
    text = render("cot_spec", task_prompt="TASK", spec_fields=spec_fields_text())
    assert text.startswith("TASK")
    for f in ("goal", "bindings", "arg_constraints", "order", "forbidden", "max_calls"):
        assert f"- {f}:" in text


def test_a_prompt_directory_overrides_extra_templates(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "codesift_summary.txt").write_text("Summarise {code}", encoding="utf-8")
    assert render("codesift_summary", tmp_path, code="pick(a)") == "Summarise pick(a)"
    monkeypatch.setenv("NESYRO_PROMPTS", str(tmp_path))
    assert render("codesift_summary", code="x") == "Summarise x"
    # templates the folder does not have still come from the package
    assert "{" not in render("codesift_match", **dict.fromkeys(EXTRA_FIELDS["codesift_match"], "v"))

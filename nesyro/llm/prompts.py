"""Every prompt nesyro sends, as template files users can read and override, and the one
renderer for them.

The paper's three prompts (appendix C) sit beside the ones this implementation adds (the
chain-of-thought spec, MakeProbeGoal, the CodeSift and AutoGen reviewers). Templates use
``{field}`` placeholders. Rendering with a missing field is an error, never a silent blank,
and a field that the template does not use is an error too — either would mean the prompt is
not the one the caller believes it sends. A folder (``directory`` or ``$NESYRO_PROMPTS``)
overrides any template it has; the others still come from the package.
"""

from __future__ import annotations

import os
import string
from importlib import resources
from pathlib import Path

from nesyro.symbolic.spec import TaskSpec

__all__ = [
    "EXTRA_PROMPTS",
    "NAMES",
    "PAPER_PROMPTS",
    "PromptError",
    "fields",
    "render",
    "spec_fields_text",
    "template",
]

#: The paper's prompts (appendix C).
PAPER_PROMPTS = ("code_generator", "csc", "csc_feedback")
#: Templates added beside the paper's (``csc_verdict``: the contrastive CSC's prompt prefix).
EXTRA_PROMPTS = (
    "csc_verdict",
    "cot_spec",
    "probe_goal",
    "codesift_summary",
    "codesift_match",
    "autogen_critic",
)
NAMES = PAPER_PROMPTS + EXTRA_PROMPTS


class PromptError(ValueError):
    """A template and its fields do not match."""


def template(name: str, directory: str | Path | None = None) -> str:
    """The template text; ``directory`` (or ``$NESYRO_PROMPTS``) overrides the packaged one."""
    override = directory or os.environ.get("NESYRO_PROMPTS")
    if override:
        path = Path(override) / f"{name}.txt"
        if path.exists():
            return path.read_text(encoding="utf-8")
    if name not in NAMES:
        raise PromptError(f"unknown prompt {name!r}; prompts are: {', '.join(NAMES)}")
    return resources.files("nesyro.llm").joinpath(f"prompts/{name}.txt").read_text("utf-8")


def fields(text: str) -> tuple[str, ...]:
    """The ``{field}`` names a template uses, sorted."""
    return tuple(sorted({f for _, f, _, _ in string.Formatter().parse(text) if f}))


def render(name: str, directory: str | Path | None = None, **values: object) -> str:
    """Template ``name`` with ``values`` filled in; every field exactly once (see module)."""
    text = template(name, directory)
    need = set(fields(text))
    missing = sorted(need - values.keys())
    extra = sorted(values.keys() - need)
    if missing:
        raise PromptError(f"prompt {name!r} needs field(s) {', '.join(missing)}")
    if extra:
        raise PromptError(f"prompt {name!r} has no field(s) {', '.join(extra)}")
    return text.format(**{k: str(v) for k, v in values.items()})


def spec_fields_text() -> str:
    """T_spec's fields, one line each with its meaning (for prompts that ask for a spec)."""
    return "\n".join(
        f"- {name}: {info.description}" for name, info in TaskSpec.model_fields.items()
    )

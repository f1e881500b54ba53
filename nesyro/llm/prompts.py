"""The paper's prompts (appendix C) as template files users can read and override.

Templates use ``{field}`` placeholders. Rendering with a missing field is an error, never a
silent blank, and a field that the template does not use is an error too — either would mean
the prompt is not the one the caller believes it sends.
"""

from __future__ import annotations

import string
from importlib import resources
from pathlib import Path

NAMES = (
    "code_generator",
    "csc",
    "csc_feedback",
    "cot_spec",
    "probe_goal",
    "codesift_summary",
    "codesift_match",
    "autogen_critic",
)


class PromptError(ValueError):
    """A template and its fields do not match."""


def template(name: str, directory: str | Path | None = None) -> str:
    """The template text; ``directory`` (or ``$NESYRO_PROMPTS``) overrides the packaged one."""
    import os

    override = directory or os.environ.get("NESYRO_PROMPTS")
    if override:
        path = Path(override) / f"{name}.txt"
        if path.exists():
            return path.read_text(encoding="utf-8")
    if name not in NAMES:
        raise PromptError(f"unknown prompt {name!r}; prompts are: {', '.join(NAMES)}")
    return resources.files("nesyro.llm").joinpath(f"prompts/{name}.txt").read_text("utf-8")


def fields(text: str) -> tuple[str, ...]:
    return tuple(sorted({f for _, f, _, _ in string.Formatter().parse(text) if f}))


def render(name: str, directory: str | Path | None = None, **values: object) -> str:
    text = template(name, directory)
    need = set(fields(text))
    missing = sorted(need - values.keys())
    extra = sorted(values.keys() - need)
    if missing:
        raise PromptError(f"prompt {name!r} needs field(s) {', '.join(missing)}")
    if extra:
        raise PromptError(f"prompt {name!r} has no field(s) {', '.join(extra)}")
    return text.format(**{k: str(v) for k, v in values.items()})

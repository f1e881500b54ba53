"""The code-writer interface: what every writer (offline, LLM backends, fault wrappers) gets and
returns.

A writer turns an instruction and the robot's current knowledge into policy code (skill calls)
plus a task specification T_spec (JSON). The request carries everything a writer may use — and
an LLM backend sends only ``prompt`` — so writers stay interchangeable: CaP and NeSyRo share one,
and differences in results come from verification, validation and probes alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from nesyro.symbolic.atoms import Obj
from nesyro.symbolic.belief import Belief
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain
from nesyro.symbolic.goals import GoalItem

__all__ = ["CodeWriter", "WriteRequest", "WriteResult", "WriterError"]


@dataclass(frozen=True)
class WriteRequest:
    """One request for policy code.

    ``frozen``: calls that must stay unchanged at the start (policy refinement regenerates only
    what follows them). ``feedback``/``previous_code``: F_veri or F_vali on the last attempt.
    ``probe``: a safe probe — only probe-safe skills (``Skill.probe_safe``) may be used.
    ``goal_hint``: the structured goal when MakeProbeGoal wrote the instruction. ``attempt``:
    0 for a first try, >0 for repairs. ``prompt``: the rendered Code Generator Prompt.
    """

    instruction: str
    domain: Domain
    objects: tuple[Obj, ...]
    belief: Belief
    frozen: tuple[SkillCall, ...] = ()
    feedback: str = ""
    previous_code: str = ""
    probe: bool = False
    goal_hint: tuple[GoalItem, ...] | None = None
    exploration_knowledge: str = ""
    attempt: int = 0
    prompt: str = ""


@dataclass(frozen=True)
class WriteResult:
    """The writer's answer: ``code`` (Python policy), ``spec_json`` (T_spec), ``raw`` (the full
    text as a model would answer it), the writer's name and its costs."""

    code: str
    spec_json: str
    raw: str
    writer: str
    prompt_tokens: int = 0
    completion_tokens: int = 0
    seconds: float = 0.0


class WriterError(RuntimeError):
    """The writer could not produce code at all (unreadable instruction, no plan, no endpoint);
    the message is one line, for traces and reports."""


@runtime_checkable
class CodeWriter(Protocol):
    """Anything with a ``name`` and ``write``: the offline writer, LLM backends, wrappers."""

    name: str

    def write(self, request: WriteRequest) -> WriteResult: ...

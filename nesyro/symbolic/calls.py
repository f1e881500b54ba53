"""A skill call: the unit shared by policy code, verification, validation and the simulator."""

from __future__ import annotations

import keyword
from dataclasses import dataclass


def format_arg(name: str) -> str:
    """An argument as Python source: bare when it is an identifier, quoted otherwise."""
    if name.isidentifier() and not keyword.iskeyword(name):
        return name
    return repr(name)


@dataclass(frozen=True)
class SkillCall:
    """``skill(args...)`` as the policy code wrote it; ``line`` is its 1-based source line."""

    skill: str
    args: tuple[str, ...] = ()
    line: int | None = None

    def to_code(self) -> str:
        """Render as a call the policy parser reads back unchanged."""
        return f"{self.skill}({', '.join(format_arg(a) for a in self.args)})"

    def __str__(self) -> str:
        return self.to_code()

    @classmethod
    def from_plan_step(cls, step: tuple[str, ...]) -> SkillCall:
        return cls(step[0], tuple(step[1:]))

"""A skill call: the unit shared by policy code, verification, validation and the simulator."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SkillCall:
    """``skill(args...)`` as the policy code wrote it; ``line`` is its 1-based source line."""

    skill: str
    args: tuple[str, ...] = ()
    line: int | None = None

    def __str__(self) -> str:
        return f"{self.skill}({', '.join(self.args)})"

    def to_code(self) -> str:
        return str(self)

    @classmethod
    def from_plan_step(cls, step: tuple[str, ...]) -> SkillCall:
        return cls(step[0], tuple(step[1:]))

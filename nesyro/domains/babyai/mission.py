"""BabyAI's instruction tree as nesyro goals, and its verifier's progress as goal conditions.

The tree (``env.instrs``: ``GoToInstr``, ``OpenInstr``, ``PickupInstr``, ``PutNextInstr`` under
``AndInstr`` / ``BeforeInstr`` / ``AfterInstr``) is BabyAI's; here each leaf becomes the goal
atom the domain's skills achieve, on the first object its description matched. The goal is used
only to plan under full knowledge (``check_env``, the oracle); success stays BabyAI's.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from nesyro.symbolic.atoms import Atom, GLit
from nesyro.symbolic.domain import DomainError
from nesyro.symbolic.goals import GoalItem


def leaf_goals(instr: Any, names: Mapping[int, str]) -> list[GoalItem]:
    kind = type(instr).__name__
    if hasattr(instr, "instr_a"):
        return leaf_goals(instr.instr_a, names) + leaf_goals(instr.instr_b, names)

    def first(desc: Any) -> str:
        for obj in desc.obj_set:
            if id(obj) in names:
                return names[id(obj)]
        raise DomainError(f"BabyAI's description {desc} matches no named object")

    if kind == "GoToInstr":
        return [GLit(Atom("visited", (first(instr.desc),)))]
    if kind == "OpenInstr":
        return [GLit(Atom("door_open", (first(instr.desc),)))]
    if kind == "PickupInstr":
        return [GLit(Atom("picked_up", (first(instr.desc),)))]
    if kind == "PutNextInstr":
        return [GLit(Atom("next_to", (first(instr.desc_move), first(instr.desc_fixed))))]
    raise DomainError(f"BabyAI instruction {kind} has no goal here")


def count_parts(instr: Any) -> int:
    if instr is None:
        return 1
    if hasattr(instr, "instr_a"):
        return count_parts(instr.instr_a) + count_parts(instr.instr_b)
    return 1


def parts(instr: Any) -> list[bool]:
    """Leaf completion as BabyAI's sequence verifiers store it (``a_done`` / ``b_done``)."""
    if not hasattr(instr, "instr_a"):
        return [False]
    out: list[bool] = []
    for child, done in ((instr.instr_a, instr.a_done), (instr.instr_b, instr.b_done)):
        if hasattr(child, "instr_a"):
            out += parts(child) if done != "success" else [True] * count_parts(child)
        else:
            out.append(done == "success")
    return out

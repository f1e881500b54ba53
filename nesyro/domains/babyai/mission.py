"""BabyAI's instruction tree as nesyro goals, and its verifier's progress as goal conditions.

The tree (``env.instrs``: ``GoToInstr``, ``OpenInstr``, ``PickupInstr``, ``PutNextInstr`` under
``AndInstr`` / ``BeforeInstr`` / ``AfterInstr``) is BabyAI's; here each leaf becomes the goal
atom the domain's skills achieve, on the first object its description matched, and BabyAI's
orders (``BeforeInstr`` "a, then b"; ``AfterInstr`` "a after you b") become
:class:`~nesyro.symbolic.goals.Then` stages. The goal is used
only to plan under full knowledge (``check_env``, the oracle); success stays BabyAI's.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from nesyro.symbolic.atoms import Atom, GLit
from nesyro.symbolic.domain import DomainError
from nesyro.symbolic.goals import GoalItem, Then


def leaf_goals(instr: Any, names: Mapping[int, str]) -> list[GoalItem]:
    """The tree's leaves as goal items, in order, with a ``Then`` between ordered parts.

    Each description is put on one object it matches: a description only one object matches
    takes it first, then each other takes one no other part has named where there is a choice
    ("open a door, then open the grey door" means two doors), and "open" prefers a closed door
    (opening an open one is no opening)."""
    shape = _shape(instr)
    descs = [(d, closed) for leaf in shape if leaf is not None for d, closed in leaf[1]]
    options = [_matches(d, names, closed) for d, closed in descs]
    chosen: dict[int, str] = {}
    for i in sorted(range(len(descs)), key=lambda i: len(options[i])):
        taken = set(chosen.values())
        chosen[i] = next((m for m in options[i] if m not in taken), options[i][0])
    out: list[GoalItem] = []
    k = 0
    for leaf in shape:
        if leaf is None:
            out.append(Then())
            continue
        predicate, parts = leaf
        out.append(GLit(Atom(predicate, tuple(chosen[k + j] for j in range(len(parts))))))
        k += len(parts)
    return out


#: BabyAI's leaf instructions: the goal predicate, and the descriptions it names.
_LEAVES = {
    "GoToInstr": ("visited", lambda i: [(i.desc, False)]),
    "OpenInstr": ("door_open", lambda i: [(i.desc, True)]),
    "PickupInstr": ("picked_up", lambda i: [(i.desc, False)]),
    "PutNextInstr": ("next_to", lambda i: [(i.desc_move, False), (i.desc_fixed, False)]),
}


def _shape(instr: Any) -> list[tuple[str, list[tuple[Any, bool]]] | None]:
    """Leaves in the order they are to be met; ``None`` where an order separates them."""
    kind = type(instr).__name__
    if kind == "BeforeInstr":  # "a, then b"
        return [*_shape(instr.instr_a), None, *_shape(instr.instr_b)]
    if kind == "AfterInstr":  # "a after you b": b first
        return [*_shape(instr.instr_b), None, *_shape(instr.instr_a)]
    if hasattr(instr, "instr_a"):  # "a and b", in either order (an order inside a part is kept)
        return _shape(instr.instr_a) + _shape(instr.instr_b)
    if kind not in _LEAVES:
        raise DomainError(f"BabyAI instruction {kind} has no goal here")
    predicate, descs = _LEAVES[kind]
    return [(predicate, descs(instr))]


def _matches(desc: Any, names: Mapping[int, str], closed: bool) -> list[str]:
    found = [names[id(o)] for o in desc.obj_set if id(o) in names]
    if not found:
        raise DomainError(f"BabyAI's description {desc} matches no named object")
    shut = [names[id(o)] for o in desc.obj_set
            if id(o) in names and not getattr(o, "is_open", False)]
    return (shut or found) if closed else found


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

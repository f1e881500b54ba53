"""Tasks of the paper's four types for the worlds PyRoboSim ships, and one for any world.

A :class:`WorldTask` is a nesyro :class:`~nesyro.envs.base.Task` plus what its world must be
like at reset: places closed (``close``: furniture or hallways by PyRoboSim name), every door
of the world shut (``close_all_doors``), and a room whose every door is shut with all but one
locked (``shut_room``; with ``close_all_doors``, the robot's own room): the robot must find the
unlocked door and open it, an act the instruction never names. Which door stays unlocked, and
where the objects stand, the seed draws (:meth:`~nesyro.domains.pyrobosim.env.PyRoboSimEnv.
reset`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from nesyro.envs.base import Task
from nesyro.symbolic.goals import Subgoal

RELOCATION, INTERACTION = "Object Relocation", "Object Interaction"
AUXILIARY, LONG_HORIZON = "Auxiliary Manipulation", "Long-Horizon"


@dataclass(frozen=True)
class WorldTask:
    task: Task
    close: tuple[str, ...] = ()
    close_all_doors: bool = False
    shut_room: str | None = None


def _on(category: str, spot: str, count: int = 1) -> Subgoal:
    return Subgoal("on", "item", count, category, spot)


DOOR = Subgoal("open", "hallway", 1, text="a door is open")


def _t(tid: str, kind: str, text: str, *goal: Subgoal) -> Task:
    return Task(tid, kind, text, tuple(goal), ("objects",))


#: world file (in PyRoboSim's data folder) -> its tasks. No task asks for an object on the spot
#: the map (the world file) already puts one of its category: a goal spot is cleared at reset,
#: and a writer that believed the map there would think the goal already met.
SHIPPED: dict[str, tuple[WorldTask, ...]] = {
    "test_world.yaml": (
        WorldTask(_t("relocation-banana", RELOCATION, "Put a banana on my desk.",
                     _on("banana", "my_desk_desktop"))),
        WorldTask(_t("interaction-door", INTERACTION, "Open a door.", DOOR),
                  close_all_doors=True),
        WorldTask(_t("auxiliary-coke", AUXILIARY, "Put a coke on the table0 tabletop.",
                     _on("coke", "table0_tabletop")), shut_room="kitchen"),
        WorldTask(_t("longhorizon-fruit", LONG_HORIZON,
                     "Put two apples on the counter0 left, then put a water on the table0 "
                     "tabletop.",
                     _on("apple", "counter0_left", 2), _on("water", "table0_tabletop"))),
    ),
    "roscon_2024_workshop_world.yaml": (
        WorldTask(_t("relocation-bread", RELOCATION, "Put the bread on the table.",
                     _on("bread", "table_tabletop"))),
        WorldTask(_t("interaction-fridge", INTERACTION, "Put the bread in the fridge.",
                     _on("bread", "fridge_storage")), close=("fridge",)),
        WorldTask(_t("auxiliary-waste", AUXILIARY, "Put a waste in the dumpster.",
                     _on("waste", "dumpster_disposal")), shut_room="trash"),
        WorldTask(_t("longhorizon-snacks", LONG_HORIZON,
                     "Put the snacks on the desk, then put the soda on the table.",
                     _on("snacks", "desk_desktop"), _on("soda", "table_tabletop"))),
    ),
    "pddlstream_simple_world.yaml": (
        WorldTask(_t("relocation-banana", RELOCATION, "Put a banana on the desk0 desktop.",
                     _on("banana", "desk0_desktop"))),
        WorldTask(_t("interaction-door", INTERACTION, "Open a door.", DOOR),
                  close_all_doors=True),
        WorldTask(_t("auxiliary-water", AUXILIARY, "Put a water on the table0 tabletop.",
                     _on("water", "table0_tabletop")), shut_room="kitchen"),
        WorldTask(_t("longhorizon-apples", LONG_HORIZON,
                     "Put two apples on the counter0 left, then put a water on the table0 "
                     "tabletop.",
                     _on("apple", "counter0_left", 2), _on("water", "table0_tabletop"))),
    ),
}

_DISPOSAL = re.compile(r"trash|bin|dumpster|garbage|waste|disposal")


def default_tasks(world: Any) -> tuple[WorldTask, ...]:
    """For a world nobody wrote tasks for (a user's YAML file): relocate the first object's
    category to the first open spot of another room, so the world can be checked and swept;
    free-text instructions (``--instruction``) ask anything else."""
    spawns = sorted((s for loc in world.locations for s in loc.children), key=lambda s: s.name)
    objs = sorted(world.objects, key=lambda o: o.name)
    if not objs or not spawns:
        raise ValueError("the world needs at least one object and one location to have a task")
    obj = objs[0]
    home = obj.parent.parent.parent.name if obj.parent is not None else None
    targets = [s for s in spawns if s.is_open and not _DISPOSAL.search(s.parent.category or "")
               and s.parent.parent.name != home] or [s for s in spawns if s is not obj.parent]
    if not targets:
        raise ValueError("the world needs a second spot to move an object to")
    spot = targets[0]
    return (WorldTask(_t(f"relocation-{obj.category}", RELOCATION,
                         f"Put a {obj.category} on the {spot.name.replace('_', ' ')}.",
                         _on(obj.category, spot.name))),)

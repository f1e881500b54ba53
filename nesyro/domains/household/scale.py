"""Household worlds of any size: the tabletop's tasks in a house of N objects.

``household-scale:N`` is the tabletop scene (same domain, same eight tasks of the four types)
with the world grown to N objects: more drawers, shelves, and everyday items on the shelves
that no task mentions. The task-relevant core is the tabletop's (three tomatoes, two trash
items, three dice, a plate, the bin and the lamp switch), so what changes with N is only how
much of the world a method has to read, ground and plan over — the question of
``benchmarks/bench_scale.py``.

The household domain has no rooms (its robot does not navigate); PyRoboSim's worlds are the
project's domain with rooms. The smallest world that still holds every task is 11 objects.
"""

from __future__ import annotations

import random
from dataclasses import replace
from functools import lru_cache, partial

from nesyro.domains.household.domain import DARK_GRASP, DOMAIN, SENSING_NOISE
from nesyro.domains.household.essentials import KINDS
from nesyro.domains.household.layout import DRAWERS, Layout, build_world
from nesyro.domains.household.tabletop import LAYOUT as TABLETOP
from nesyro.domains.household.tabletop import TASKS
from nesyro.envs.base import Task
from nesyro.envs.symbolic_env import Scene, World
from nesyro.envs.world import WorldModel
from nesyro.symbolic.atoms import Atom, Obj

#: The sizes the scaling benchmark reports (objects in the world, categories not counted).
#: 17, not 10: the tabletop's own world, the smallest with the same task-relevant core — the
#: 11-object world that still holds every task is an easier one (every look-alike real, no
#: locks), so success there says nothing about what size costs.
SIZES = (17, 30, 100, 140, 300)
#: Everyday things a house holds that look like none of the tasks' categories.
FILLER = (
    "mug", "book", "pen", "sock", "bowl", "towel", "remote", "glass", "fork", "candle",
    "vase", "shoe", "brush", "bottle", "jar", "cloth", "toy", "comb", "ladle", "notebook",
)
#: The smallest world (11 objects): two of each look-alike group, two drawers, no occupants.
SMALL = Layout(
    lookalikes=(
        ("tomato", ("tomato_1", "tomato_2"), 2),
        ("trash", ("trash_1",), 1),
        ("die", ("die_1", "die_2"), 2),
    ),
    plain_items=(),
    occupants=(),
    surfaces=("table", "plate"),
    bin="bin",
    switch="lamp_switch",
    locked_drawers=(0, 0),
    drawers=DRAWERS[:2],
)


def _core(n: int) -> Layout:
    """The task-relevant part of an n-object world."""
    if n < 17:  # the tabletop core has 17 objects
        return SMALL
    drawers = DRAWERS + tuple(f"drawer_{k}" for k in range(4, max(3, n // 30) + 1))
    return replace(TABLETOP, drawers=drawers)


def _core_size(layout: Layout) -> int:
    items = {x for _, names, _ in layout.lookalikes for x in names}
    items |= set(layout.plain_items) | set(layout.occupants)
    return len(items) + len(layout.surfaces) + len(layout.drawers) + 2  # + bin, switch


def composition(n: int) -> tuple[Layout, tuple[str, ...], tuple[str, ...]]:
    """(core layout, shelves, filler items) of an n-object world."""
    if n < 11:
        raise ValueError(
            f"household-scale:{n}: the smallest world that holds every task has 11 objects; "
            "ask for 11 or more"
        )
    core = _core(n)
    rest = max(0, n - _core_size(core))
    shelves = tuple(f"shelf_{k}" for k in range(1, rest // 10 + 1))
    n_filler = rest - len(shelves)
    filler = tuple(f"{FILLER[k % len(FILLER)]}_{k // len(FILLER) + 1}" for k in range(n_filler))
    return core, shelves, filler


def _build(n: int, rng: random.Random, task: Task) -> World:
    core, shelves, filler = composition(n)
    world = build_world(core, rng, task)
    places = shelves or (core.surfaces[0],)
    state = set(world.state)
    # one draw from the scene's generator whatever the size, so the rest of the episode draws
    # the same; one more item adds one more placement at the end, nothing else changes
    placer = random.Random(rng.random())
    for name in filler:
        state.add(Atom("at", (name, placer.choice(places))))
    objects = (
        *world.objects,
        *(Obj(s, "surface") for s in shelves),
        *(Obj(f, "item") for f in filler),
    )
    return replace(world, objects=tuple(sorted(objects)), state=frozenset(state))


@lru_cache(maxsize=16)
def scene(n: int) -> Scene:
    """The n-object scene (checked for size first, so a bad n fails before anything runs)."""
    composition(n)
    return Scene(
        f"household-scale:{n}",
        f"the tabletop's tasks in a household of {n} objects (shelves of everyday items)",
        DOMAIN,
        TASKS,
        partial(_build, n),
        WorldModel(hazards=(DARK_GRASP,), sensing=SENSING_NOISE),
        KINDS,
        draws="household-scale",
    )

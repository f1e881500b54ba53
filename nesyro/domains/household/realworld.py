"""The real-world scene of the paper (appendix D, table 8), replicated symbolically."""

from __future__ import annotations

from functools import partial

from nesyro.domains.household.domain import (
    DARK,
    DARK_GRASP,
    DOMAIN,
    LIQUID_INTO_DRAWER,
    SENSING_NOISE,
)
from nesyro.domains.household.essentials import KINDS
from nesyro.domains.household.layout import Layout, build_world
from nesyro.domains.household.tasks import (
    ONE_DIE,
    OPEN_A_DRAWER,
    OPEN_A_DRAWER_IN_THE_DARK,
    OPEN_TWO_DRAWERS,
    TWO_DICE,
)
from nesyro.envs.base import Task
from nesyro.envs.symbolic_env import Scene
from nesyro.envs.world import WorldModel

LAYOUT = Layout(
    lookalikes=(
        ("die", ("die_1", "die_2", "die_3"), 2),
        ("trash", ("trash_1", "trash_2"), 2),
    ),
    plain_items=("tape",),
    occupants=("trash_1", "trash_2", "tape"),
    surfaces=("table", "box"),
    bin="bin",
    switch="light_switch",
    liquid=(("paper_cup", "trash"),),
)

TASKS = (
    Task(
        "relocation-die",
        "Object Relocation",
        "Place a die into the drawer",
        (ONE_DIE,),
        ("identity:die",),
        probe_target="die identity",
    ),
    Task(
        "relocation-dice",
        "Object Relocation",
        "Move dice into the drawer",
        (TWO_DICE,),
        ("identity:die",),
        probe_target="dice identity",
    ),
    OPEN_A_DRAWER,
    OPEN_TWO_DRAWERS,
    Task(
        "auxiliary-die",
        "Auxiliary Manipulation",
        "Place a die into the drawer in a dark room",
        (ONE_DIE,),
        ("light", "identity:die"),
        forced=(DARK,),
        probe_target="light (turn it on to see)",
    ),
    OPEN_A_DRAWER_IN_THE_DARK,
    Task(
        "longhorizon-place",
        "Long-Horizon",
        "Place a die into the drawer",
        (ONE_DIE,),
        ("identity:die", "locks"),
        probe_target="die identity, drawer lock",
    ),
    Task(
        "longhorizon-move",
        "Long-Horizon",
        "Move a die into the drawer",
        (ONE_DIE,),
        ("identity:die", "locks", "contents"),
        probe_target="die identity, drawer lock, empty/occupied",
    ),
)

SCENE = Scene(
    "realworld",
    "Real-world desk: dice, trash, a paper cup with liquid, tape, a box, a bin, a three-level "
    "drawer and a light switch",
    DOMAIN,
    TASKS,
    partial(build_world, LAYOUT),
    WorldModel(hazards=(DARK_GRASP, LIQUID_INTO_DRAWER), sensing=SENSING_NOISE),
    KINDS,
)

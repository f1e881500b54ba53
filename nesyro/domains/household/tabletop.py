"""The tabletop scene: a replica of the paper's RLBench setup (appendix B, table 7)."""

from __future__ import annotations

from functools import partial

from nesyro.domains.household.domain import DARK, DARK_GRASP, DOMAIN, SENSING_NOISE
from nesyro.domains.household.essentials import KINDS
from nesyro.domains.household.layout import Layout, build_world
from nesyro.domains.household.tasks import (
    ONE_DIE,
    OPEN_A_DRAWER,
    OPEN_A_DRAWER_IN_THE_DARK,
    OPEN_TWO_DRAWERS,
    TOMATOES,
    TRASH,
    TWO_DICE,
)
from nesyro.envs.base import Task
from nesyro.envs.symbolic_env import Scene
from nesyro.envs.world import WorldModel

LAYOUT = Layout(
    lookalikes=(
        ("tomato", ("tomato_1", "tomato_2", "tomato_3"), 2),
        ("trash", ("trash_1", "trash_2"), 1),
        ("die", ("die_1", "die_2", "die_3"), 2),
    ),
    plain_items=(),
    occupants=("spoon", "battery"),
    surfaces=("table", "plate"),
    bin="bin",
    switch="lamp_switch",
)

TASKS = (
    Task(
        "relocation-tomatoes",
        "Object Relocation",
        "Move two tomatoes onto the plate",
        (TOMATOES,),
        ("identity:tomato",),
        probe_target="tomato identity",
    ),
    Task(
        "relocation-trash",
        "Object Relocation",
        "Put the trash into the bin",
        (TRASH,),
        ("identity:trash",),
        probe_target="trash identity",
    ),
    OPEN_A_DRAWER,
    OPEN_TWO_DRAWERS,
    Task(
        "auxiliary-tomatoes",
        "Auxiliary Manipulation",
        "Move two tomatoes onto the plate in a dark room",
        (TOMATOES,),
        ("light", "identity:tomato"),
        forced=(DARK,),
        probe_target="light (turn it on to see)",
    ),
    OPEN_A_DRAWER_IN_THE_DARK,
    Task(
        "longhorizon-die",
        "Long-Horizon",
        "Move a die into the drawer",
        (ONE_DIE,),
        ("identity:die", "locks"),
        probe_target="die identity, drawer lock",
    ),
    Task(
        "longhorizon-dice",
        "Long-Horizon",
        "Move dice into the drawer",
        (TWO_DICE,),
        ("identity:die", "locks"),
        probe_target="dice identity, drawer lock",
    ),
)

SCENE = Scene(
    "tabletop",
    "RLBench-style tabletop: tomatoes and look-alikes, trash, bin, plate, a three-level drawer, "
    "a desk lamp with its switch, dice",
    DOMAIN,
    TASKS,
    partial(build_world, LAYOUT),
    WorldModel(hazards=(DARK_GRASP,), sensing=SENSING_NOISE),
    KINDS,
)

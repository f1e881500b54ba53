"""The tabletop scene: a replica of the paper's RLBench setup (appendix B, table 7)."""

from __future__ import annotations

from functools import partial

from nesyro.domains.household.domain import DARK, DARK_GRASP, DOMAIN, SENSING_NOISE
from nesyro.domains.household.essentials import KINDS
from nesyro.domains.household.layout import Layout, build_world
from nesyro.envs.base import Task
from nesyro.envs.symbolic_env import Scene
from nesyro.envs.world import WorldModel
from nesyro.symbolic.goals import Subgoal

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

TOMATOES = Subgoal("at", "item", 2, "tomato", "plate", "two tomatoes are on the plate")
TRASH = Subgoal("in_bin", "item", 1, "trash", "bin", "the trash is in the bin")
ONE_DRAWER = Subgoal("drawer_open", "drawer", 1, text="a drawer is open")
TWO_DRAWERS = Subgoal("drawer_open", "drawer", 2, text="two drawers are open")
ONE_DIE = Subgoal("in_drawer", "item", 1, "die", "drawer", "a die is in a drawer")
TWO_DICE = Subgoal("in_drawer", "item", 2, "die", "drawer", "two dice are in drawers")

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
    Task(
        "interaction-one",
        "Object Interaction",
        "Open a drawer",
        (ONE_DRAWER,),
        ("locks",),
        probe_target="drawer locked/unlocked state",
    ),
    Task(
        "interaction-two",
        "Object Interaction",
        "Open two drawers",
        (TWO_DRAWERS,),
        ("locks",),
        probe_target="drawer locked/unlocked state",
    ),
    Task(
        "auxiliary-tomatoes",
        "Auxiliary Manipulation",
        "Move two tomatoes onto the plate in a dark room",
        (TOMATOES,),
        ("light", "identity:tomato"),
        forced=(DARK,),
        probe_target="light (turn it on to see)",
    ),
    Task(
        "auxiliary-drawer",
        "Auxiliary Manipulation",
        "Open a drawer in a dark room",
        (ONE_DRAWER,),
        ("light", "locks"),
        forced=(DARK,),
        probe_target="light (turn it on to see)",
    ),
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

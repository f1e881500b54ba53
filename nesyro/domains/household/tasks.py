"""The goals and tasks the paper's two household scenes share (tabletop: appendix B, table 7;
real world: appendix D, table 8), each stated once."""

from __future__ import annotations

from nesyro.domains.household.domain import DARK
from nesyro.envs.base import Task
from nesyro.symbolic.goals import Subgoal

TOMATOES = Subgoal("at", "item", 2, "tomato", "plate", "two tomatoes are on the plate")
TRASH = Subgoal("in_bin", "item", 1, "trash", "bin", "the trash is in the bin")
ONE_DRAWER = Subgoal("drawer_open", "drawer", 1, text="a drawer is open")
TWO_DRAWERS = Subgoal("drawer_open", "drawer", 2, text="two drawers are open")
ONE_DIE = Subgoal("in_drawer", "item", 1, "die", "drawer", "a die is in a drawer")
TWO_DICE = Subgoal("in_drawer", "item", 2, "die", "drawer", "two dice are in drawers")

#: The drawer tasks of both scenes.
OPEN_A_DRAWER = Task(
    "interaction-one",
    "Object Interaction",
    "Open a drawer",
    (ONE_DRAWER,),
    ("locks",),
    probe_target="drawer locked/unlocked state",
)

OPEN_TWO_DRAWERS = Task(
    "interaction-two",
    "Object Interaction",
    "Open two drawers",
    (TWO_DRAWERS,),
    ("locks",),
    probe_target="drawer locked/unlocked state",
)

OPEN_A_DRAWER_IN_THE_DARK = Task(
    "auxiliary-drawer",
    "Auxiliary Manipulation",
    "Open a drawer in a dark room",
    (ONE_DRAWER,),
    ("light", "locks"),
    forced=(DARK,),
    probe_target="light (turn it on to see)",
)

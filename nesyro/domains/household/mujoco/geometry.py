"""Dimensions of the physical tabletop (metres, world frame; the table top is at ``TABLE_Z``).

The Panda stands on the table at the origin, facing +x. A three-level staircase drawer cabinet
faces it along the x axis; its upper levels are set back so that the arm reaches every handle
and every open drawer from above even when another drawer is open. Items lie in two regions
left and right of the cabinet; the plate, the bin and the lamp switch sit beside the robot.
"""

from __future__ import annotations

from dataclasses import dataclass

TABLE_Z = 0.75
TABLE_X = (-0.45, 1.0)
TABLE_Y = (-0.45, 0.45)

DRAWERS = ("drawer_bottom", "drawer_middle", "drawer_top")  # level 0, 1, 2
CAB_FRONT = 0.44  # x of the bottom drawer's housing front
CAB_SETBACK = 0.16  # each level starts this much further back
CAB_DEPTH = 0.20
CAB_HALF_WIDTH = 0.13
LEVEL_H = 0.09
DRAWER_TRAVEL = 0.09  # slide range of an unlocked drawer
OPEN_THRESHOLD = 0.05  # drawer_open(d) iff the slide is out further than this
AJAR = 0.035  # look_in slides a drawer this far: ajar, not open
HANDLE_OUT = 0.06  # the handle fin protrudes this far from the drawer front
HANDLE_GRIP = 0.04  # grip the fin this far in front of the drawer front face
FRONT_T = 0.01  # drawer front panel thickness
DRAWER_FLOOR_TOP = 0.017  # drawer floor top, above the level's bottom
ITEM_SLOT = 0.05  # items in a drawer sit this far behind the front panel (exposed when open)
BUTTON_TOP = TABLE_Z + 0.05

PLATE_XY = (0.02, 0.34)
PLATE_R = 0.09
PLATE_TOP = TABLE_Z + 0.012
BIN_XY = (0.0, -0.34)
BIN_HALF = 0.085  # inner half-width
BIN_H = 0.12
SWITCH_XY = (0.16, -0.3)
BUTTON_TRAVEL = 0.012
BUTTON_TRIGGER = 0.007  # pressing the button this deep latches the lamp on
LAMP_XY = (-0.3, 0.3)

ITEM_REGION_X = (0.25, 0.6)
ITEM_REGION_ABS_Y = (0.17, 0.44)  # both sides of the cabinet; |y| + footprint <= 0.44
ITEM_CLEARANCE = 0.032  # free gap between footprints: room for an open finger
FINGER_ROOM = 0.02  # the fingers open this much wider than the item
SAFE_Z = TABLE_Z + 0.34  # travel height: above the cabinet and every item


def level_front(level: int) -> float:
    return CAB_FRONT + level * CAB_SETBACK


def level_bottom(level: int) -> float:
    return TABLE_Z + level * LEVEL_H


@dataclass(frozen=True)
class ItemShape:
    """A tabletop item: its collision shape and how the gripper takes it.

    ``kind``: sphere | box | capsule | cylinder (capsule/cylinder lie along local x).
    ``size``: MuJoCo geom size. ``rest_z``: centre height above the support when at rest.
    ``grip_width``: width across the fingers when grasped across local y. ``yaw_sym``: angle
    after which the grasp repeats (π/2 for a cube, π for a box, 0 for a sphere: any yaw).
    """

    kind: str
    size: tuple[float, ...]
    rest_z: float
    grip_width: float
    yaw_sym: float
    rgba: tuple[float, float, float, float]
    mass: float
    footprint: float  # radius of the item's outline seen from above


PI = 3.141592653589793

SHAPES: dict[str, ItemShape] = {
    "tomato": ItemShape("sphere", (0.025,), 0.025, 0.05, 0.0, (0.82, 0.1, 0.07, 1), 0.08, 0.025),
    "die": ItemShape(
        "box", (0.02, 0.02, 0.02), 0.02, 0.04, PI / 2, (0.95, 0.95, 0.92, 1), 0.05, 0.029
    ),
    "trash": ItemShape(
        "box", (0.026, 0.019, 0.016), 0.016, 0.038, PI, (0.78, 0.76, 0.7, 1), 0.02, 0.033
    ),
    "spoon": ItemShape(
        "box", (0.045, 0.014, 0.012), 0.012, 0.028, PI, (0.7, 0.5, 0.3, 1), 0.04, 0.047
    ),
    "battery": ItemShape(  # a 9 V block: flat faces, so it does not roll off the plate
        "box", (0.024, 0.0135, 0.011), 0.011, 0.027, PI, (0.15, 0.3, 0.2, 1), 0.05, 0.028
    ),
}


def shape_of(item: str) -> ItemShape:
    """Items are named ``<kind>_<n>`` or ``<kind>``."""
    kind = item.rsplit("_", 1)[0] if item[-1].isdigit() else item
    try:
        return SHAPES[kind]
    except KeyError:
        raise ValueError(f"no physical shape for item {item!r}") from None

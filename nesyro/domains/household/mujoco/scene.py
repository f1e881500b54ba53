"""The MJCF of the physical tabletop, generated at run time around the wheel's Franka Panda.

One model is compiled per environment and reused across episodes: a reset moves the free items,
sets the drawer locks (joint ranges), the lamp and the visual identity cues, so resetting costs
microseconds rather than a compile.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from nesyro.domains.household.mujoco import geometry as g
from nesyro.domains.household.mujoco.assets import PandaAssets, find_panda

ITEMS = (
    "battery",
    "die_1",
    "die_2",
    "die_3",
    "spoon",
    "tomato_1",
    "tomato_2",
    "tomato_3",
    "trash_1",
    "trash_2",
)
ARM_JOINTS = tuple(f"robot:panda0_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("robot:panda0_finger_joint1", "robot:panda0_finger_joint2")
FINGER_BODIES = ("panda0_leftfinger", "panda0_rightfinger")
HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 0.0, 0.0])  # grip down at (0.31, 0, 0.45)
FINGER_KP = 1000.0
ARM_DAMPING = np.array([30.0, 30.0, 30.0, 30.0, 4.0, 4.0, 4.0])
FINGER_SQUEEZE = -0.012  # finger target below 0: the servo keeps squeezing what it holds


def _f(*xs: float) -> str:
    return " ".join(f"{x:.5g}" for x in xs)


def _box(name: str, pos: tuple[float, ...], half: tuple[float, ...], rgba: str, **kw: str) -> str:
    extra = " ".join(f'{k}="{v}"' for k, v in kw.items())
    return (
        f'<geom name="{name}" type="box" pos="{_f(*pos)}" size="{_f(*half)}" '
        f'rgba="{rgba}" {extra}/>'
    )


def _cabinet() -> str:
    parts: list[str] = []
    wood = "0.55 0.4 0.28 1"
    front = "0.62 0.47 0.33 1"
    hw = g.CAB_HALF_WIDTH
    for k, name in enumerate(g.DRAWERS):
        x0, z0, h, dep = g.level_front(k) + 0.002, g.level_bottom(k), g.LEVEL_H, g.CAB_DEPTH
        cx = x0 + dep / 2
        parts += [
            _box(f"{name}_h_floor", (cx, 0, z0 + 0.005), (dep / 2, hw, 0.005), wood),
            _box(f"{name}_h_top", (cx, 0, z0 + h - 0.005), (dep / 2, hw, 0.005), wood),
            _box(f"{name}_h_left", (cx, hw - 0.005, z0 + h / 2), (dep / 2, 0.005, h / 2), wood),
            _box(f"{name}_h_right", (cx, -hw + 0.005, z0 + h / 2), (dep / 2, 0.005, h / 2), wood),
            _box(f"{name}_h_back", (x0 + dep - 0.005, 0, z0 + h / 2), (0.005, hw, h / 2), wood),
        ]
        if k:
            xa, xb = g.level_front(k - 1) + 0.002 + dep, x0 + dep
            parts.append(
                _box(
                    f"{name}_support",
                    ((xa + xb) / 2, 0, (g.TABLE_Z + z0) / 2),
                    ((xb - xa) / 2, hw, (z0 - g.TABLE_Z) / 2),
                    wood,
                )
            )
        # the drawer: origin at the inside of its front panel, bottom of the level
        fl = g.DRAWER_FLOOR_TOP
        wall_h = 0.05
        inner = 0.19
        parts.append(f'<body name="{name}" pos="{_f(x0 - 0.002, 0, z0)}">')
        parts.append(
            f'<joint name="{name}_slide" type="slide" axis="-1 0 0" range="0 {g.DRAWER_TRAVEL}" '
            'damping="6" frictionloss="0.5" armature="0.2" limited="true"/>'
        )
        parts += [
            _box(
                f"{name}_floor",
                (inner / 2, 0, fl - 0.003),
                (inner / 2, 0.115, 0.003),
                wood,
                mass="0.4",
            ),
            _box(
                f"{name}_wall_l",
                (inner / 2, 0.112, fl + wall_h / 2),
                (inner / 2, 0.003, wall_h / 2),
                wood,
                mass="0.1",
            ),
            _box(
                f"{name}_wall_r",
                (inner / 2, -0.112, fl + wall_h / 2),
                (inner / 2, 0.003, wall_h / 2),
                wood,
                mass="0.1",
            ),
            _box(
                f"{name}_wall_b",
                (inner - 0.003, 0, fl + wall_h / 2),
                (0.003, 0.115, wall_h / 2),
                wood,
                mass="0.1",
            ),
            _box(
                f"{name}_front",
                (-g.FRONT_T / 2, 0, h / 2),
                (g.FRONT_T / 2, hw, h / 2 - 0.006),
                front,
                mass="0.3",
            ),
            _box(
                f"{name}_handle",
                (-g.FRONT_T - g.HANDLE_OUT / 2, 0, h / 2),
                (g.HANDLE_OUT / 2, 0.008, 0.015),
                "0.25 0.25 0.28 1",
                mass="0.05",
                friction="1.5 0.02 0.001",
            ),
        ]
        parts.append(f'<site name="{name}_look" pos="{_f(g.ITEM_SLOT, 0, fl)}" size="0.005"/>')
        parts.append("</body>")
    return "\n".join(parts)


def _item(name: str) -> str:
    s = g.shape_of(name)
    r, gr, b, a = s.rgba
    rgba = _f(r, gr, b, a)
    if s.kind in ("capsule", "cylinder"):
        rad, half = s.size
        col = (
            f'<geom name="{name}" type="{s.kind}" fromto="{_f(-half, 0, 0, half, 0, 0)}" '
            f'size="{_f(rad)}" rgba="{rgba}" mass="{s.mass}"/>'
        )
    else:
        col = (
            f'<geom name="{name}" type="{s.kind}" size="{_f(*s.size)}" rgba="{rgba}" '
            f'mass="{s.mass}"/>'
        )
    cue = ""
    kind = name.rsplit("_", 1)[0]
    if kind == "tomato":  # a real tomato has a green calyx, a look-alike ball has none
        cue = (
            f'<geom name="{name}_cue" class="visual" type="cylinder" pos="0 0 0.024" '
            'size="0.009 0.003" rgba="0.2 0.55 0.15 1"/>'
        )
    elif kind == "die":  # a real die shows pips, a look-alike cube is blank
        cue = "".join(
            f'<geom name="{name}_cue{i}" class="visual" type="box" pos="{_f(dx, dy, 0.0201)}" '
            'size="0.004 0.004 0.0005" rgba="0.05 0.05 0.05 1"/>'
            for i, (dx, dy) in enumerate(((-0.01, -0.01), (0, 0), (0.01, 0.01)))
        )
    elif kind == "trash":  # real trash is crumpled: a torn flap
        cue = (
            f'<geom name="{name}_cue" class="visual" type="box" pos="0.012 0.006 0.017" '
            'euler="0.4 0.3 0.5" size="0.013 0.01 0.003" rgba="0.6 0.58 0.52 1"/>'
        )
    elif kind == "spoon":
        cue = (
            '<geom class="visual" type="ellipsoid" pos="0.03 0 0.006" size="0.02 0.018 0.008" '
            'rgba="0.72 0.52 0.32 1"/>'
        )
    elif kind == "battery":
        cue = (
            '<geom class="visual" type="cylinder" pos="0.012 0 0.012" size="0.004 0.002" '
            'rgba="0.8 0.6 0.2 1"/><geom class="visual" type="box" pos="-0.01 0 0.012" '
            'size="0.004 0.004 0.002" rgba="0.8 0.6 0.2 1"/>'
        )
    return (
        f'<body name="{name}" pos="0 0 {g.TABLE_Z + 0.5}">'
        f'<freejoint name="{name}_free"/>{col}{cue}</body>'
    )


def scene_xml(panda: PandaAssets) -> str:
    """The whole scene as MJCF; the Panda is included from the installed wheel by path."""
    tx0, tx1 = g.TABLE_X
    ty0, ty1 = g.TABLE_Y
    tz = g.TABLE_Z
    bx, by = g.BIN_XY
    bh, bw = g.BIN_H, g.BIN_HALF
    sx, sy = g.SWITCH_XY
    lx, ly = g.LAMP_XY
    bin_c = "0.3 0.32 0.36 1"
    legs = "".join(
        _box(f"leg{i}", (x, y, tz / 2), (0.03, 0.03, tz / 2 - 0.02), "0.35 0.25 0.18 1")
        for i, (x, y) in enumerate(
            (
                (tx0 + 0.05, ty0 + 0.05),
                (tx0 + 0.05, ty1 - 0.05),
                (tx1 - 0.05, ty0 + 0.05),
                (tx1 - 0.05, ty1 - 0.05),
            )
        )
    )
    bin_walls = "".join(
        _box(f"bin_{n}", (bx + dx, by + dy, tz + bh / 2), half, bin_c)
        for n, dx, dy, half in (
            ("w_xp", bw + 0.003, 0, (0.003, bw + 0.006, bh / 2)),
            ("w_xn", -bw - 0.003, 0, (0.003, bw + 0.006, bh / 2)),
            ("w_yp", 0, bw + 0.003, (bw, 0.003, bh / 2)),
            ("w_yn", 0, -bw - 0.003, (bw, 0.003, bh / 2)),
        )
    )
    items = "\n".join(_item(n) for n in ITEMS)
    return f"""
<mujoco model="nesyro_tabletop">
  <include file="{panda.assets}"/>
  <compiler meshdir="{panda.meshdir}" angle="radian" autolimits="true"/>
  <include file="{panda.actuators}"/>
  <option timestep="0.004" integrator="implicitfast" cone="elliptic" impratio="5"/>
  <size memory="40M"/>
  <visual>
    <global offwidth="640" offheight="480"/>
    <headlight ambient="0.25 0.25 0.25" diffuse="0.4 0.4 0.4" specular="0.1 0.1 0.1"/>
    <quality shadowsize="1024"/>
  </visual>
  <default>
    <default class="visual"><geom contype="0" conaffinity="0" group="1" mass="0"/></default>
  </default>
  <asset>
    <texture name="floor_tex" type="2d" builtin="checker" rgb1=".32 .34 .36" rgb2=".26 .28 .3"
             width="256" height="256"/>
    <material name="floor_mat" texture="floor_tex" texrepeat="4 4"/>
  </asset>
  <worldbody>
    <light name="room" directional="true" pos="0.3 0 3" dir="0 0 -1" diffuse="0.55 0.55 0.55"
           specular="0.1 0.1 0.1" castshadow="false"/>
    <light name="lamp" pos="{_f(lx + 0.12, ly - 0.1, tz + 0.55)}" dir="0.5 -0.4 -0.7"
           diffuse="0.9 0.85 0.7" cutoff="70" exponent="3" castshadow="false"/>
    <camera name="front" pos="{_f(-0.6, -1.1, tz + 0.95)}" xyaxes="0.737 -0.675 0 0.34 0.371 0.864"
            fovy="50"/>
    <camera name="top" pos="{_f(0.3, 0, tz + 1.6)}" xyaxes="0 -1 0 1 0 0"/>
    <geom name="floor" type="plane" size="3 3 0.1" material="floor_mat"/>
    {
        _box(
            "table",
            ((tx0 + tx1) / 2, 0, tz - 0.02),
            ((tx1 - tx0) / 2, (ty1 - ty0) / 2, 0.02),
            "0.72 0.66 0.58 1",
        )
    }
    {legs}
    <geom name="plate" type="cylinder" pos="{_f(*g.PLATE_XY, tz + 0.006)}"
          size="{_f(g.PLATE_R, 0.006)}" rgba="0.93 0.93 0.96 1"/>
    {_box("bin_floor", (bx, by, tz + 0.003), (bw, bw, 0.003), bin_c)}
    {bin_walls}
    {_box("switch_base", (sx, sy, tz + 0.01), (0.035, 0.035, 0.01), "0.85 0.85 0.8 1")}
    <body name="switch_button" pos="{_f(sx, sy, tz + 0.034)}">
      <joint name="switch_press" type="slide" axis="0 0 1" range="-{g.BUTTON_TRAVEL} 0"
             stiffness="300" damping="3" springref="0"/>
      <geom name="switch_button" type="cylinder" pos="0 0 0.008" size="0.018 0.008"
            rgba="0.85 0.2 0.15 1" mass="0.02"/>
    </body>
    <body name="lamp" pos="{_f(lx, ly, tz)}">
      <geom class="visual" type="cylinder" size="0.06 0.01" pos="0 0 0.01" rgba=".2 .2 .22 1"/>
      <geom class="visual" type="capsule" fromto="0 0 0.01 0.06 -0.05 0.5" size="0.012"
            rgba=".2 .2 .22 1"/>
      <geom name="lamp_shade" class="visual" type="ellipsoid" pos="0.12 -0.1 0.56"
            size="0.07 0.07 0.04" rgba=".9 .8 .3 1"/>
    </body>
    {_cabinet()}
    <body name="base" pos="0 0 {tz}">
      <geom class="visual" type="cylinder" size="0.11 0.01" pos="0 0 0.01" rgba=".9 .9 .9 1"/>
      <include file="{panda.chain}"/>
    </body>
    {items}
  </worldbody>
</mujoco>
"""


@dataclass
class SceneModel:
    """The compiled model with the ids and addresses the controller and perception use."""

    model: mujoco.MjModel
    arm_qpos: np.ndarray
    arm_dof: np.ndarray
    arm_act: np.ndarray
    finger_qpos: np.ndarray
    finger_act: np.ndarray
    grip_site: int
    wrist_cam: int
    finger_bodies: tuple[int, int]
    arm_bodies: frozenset[int] = frozenset()
    item_body: dict[str, int] = field(default_factory=dict)
    item_geom: dict[str, int] = field(default_factory=dict)
    item_qpos: dict[str, int] = field(default_factory=dict)
    item_dof: dict[str, int] = field(default_factory=dict)
    cue_geoms: dict[str, tuple[int, ...]] = field(default_factory=dict)
    drawer_body: dict[str, int] = field(default_factory=dict)
    drawer_joint: dict[str, int] = field(default_factory=dict)
    drawer_qpos: dict[str, int] = field(default_factory=dict)
    handle_geom: dict[str, int] = field(default_factory=dict)
    button_qpos: int = 0
    lights: tuple[int, ...] = ()
    lamp_shade: int = 0
    arm_damping: np.ndarray = field(default_factory=lambda: np.zeros(7))
    arm_kp: np.ndarray = field(default_factory=lambda: np.zeros(7))


def build_scene() -> SceneModel:
    """Compile the scene; edits through ``MjSpec`` add the grasp site, the wrist camera and
    gravity compensation to the wheel's Panda without touching its files."""
    panda = find_panda()
    spec = mujoco.MjSpec.from_string(scene_xml(panda))
    hand = spec.body("panda0_link7")
    # grasp frame: z along the fingers (approach), y along the finger travel (closing)
    hand.add_site(name="grip", pos=[0, 0, 0.245], quat=[0.92388, 0, 0, -0.382683], size=[0.004] * 3)
    # MuJoCo cameras look along their -z: flip about x so the wrist camera looks along the fingers
    hand.add_camera(name="wrist", pos=[0.0, 0.0, 0.12], quat=[0, 0.382683, 0.92388, 0], fovy=75)
    for body in spec.bodies:
        if body.name.startswith("panda0_"):
            body.gravcomp = 1.0
    model = spec.compile()
    mid = mujoco.mj_name2id

    def jid(n: str) -> int:
        return mid(model, mujoco.mjtObj.mjOBJ_JOINT, n)

    def bid(n: str) -> int:
        return mid(model, mujoco.mjtObj.mjOBJ_BODY, n)

    def gid(n: str) -> int:
        return mid(model, mujoco.mjtObj.mjOBJ_GEOM, n)

    arm_j = [jid(n) for n in ARM_JOINTS]
    fin_j = [jid(n) for n in FINGER_JOINTS]
    act_of = {int(model.actuator_trnid[a, 0]): a for a in range(model.nu)}
    sm = SceneModel(
        model=model,
        arm_qpos=np.array([model.jnt_qposadr[j] for j in arm_j]),
        arm_dof=np.array([model.jnt_dofadr[j] for j in arm_j]),
        arm_act=np.array([act_of[j] for j in arm_j]),
        finger_qpos=np.array([model.jnt_qposadr[j] for j in fin_j]),
        finger_act=np.array([act_of[j] for j in fin_j]),
        grip_site=mid(model, mujoco.mjtObj.mjOBJ_SITE, "grip"),
        wrist_cam=mid(model, mujoco.mjtObj.mjOBJ_CAMERA, "wrist"),
        finger_bodies=(bid(FINGER_BODIES[0]), bid(FINGER_BODIES[1])),
        arm_bodies=frozenset(
            b for b in range(model.nbody) if model.body(b).name.startswith("panda0_")
        ),
    )
    for n in ITEMS:
        sm.item_body[n] = bid(n)
        sm.item_geom[n] = gid(n)
        j = jid(f"{n}_free")
        sm.item_qpos[n] = int(model.jnt_qposadr[j])
        sm.item_dof[n] = int(model.jnt_dofadr[j])
        sm.cue_geoms[n] = tuple(
            i
            for i in range(model.ngeom)
            if (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) or "").startswith(f"{n}_cue")
        )
        model.geom_friction[gid(n)] = (1.2, 0.01, 0.002)
        model.geom_condim[gid(n)] = 6 if g.shape_of(n).kind == "sphere" else 4
    for d in g.DRAWERS:
        sm.drawer_body[d] = bid(d)
        sm.drawer_joint[d] = jid(f"{d}_slide")
        sm.drawer_qpos[d] = int(model.jnt_qposadr[jid(f"{d}_slide")])
        sm.handle_geom[d] = gid(f"{d}_handle")
    sm.button_qpos = int(model.jnt_qposadr[jid("switch_press")])
    sm.lights = (
        mid(model, mujoco.mjtObj.mjOBJ_LIGHT, "room"),
        mid(model, mujoco.mjtObj.mjOBJ_LIGHT, "lamp"),
    )
    sm.lamp_shade = gid("lamp_shade")
    # Stronger fingers that may be driven past closed, so a grasp keeps squeezing.
    for a in sm.finger_act:
        model.actuator_gainprm[a, 0] = FINGER_KP
        model.actuator_biasprm[a, 1] = -FINGER_KP
        model.actuator_ctrlrange[a] = (FINGER_SQUEEZE, 0.04)
    for j in fin_j:
        model.dof_armature[model.jnt_dofadr[j]] = 0.5
        model.dof_damping[model.jnt_dofadr[j]] = 30.0
    # The wheel's joint damping (100 / 10) would need more torque than the servos' force range
    # to move at 1 rad/s; lighter damping keeps the arm on its path (the feed-forward in the
    # controller cancels the remaining lag).
    model.dof_damping[sm.arm_dof] = ARM_DAMPING
    sm.arm_damping = model.dof_damping[sm.arm_dof].copy()
    sm.arm_kp = model.actuator_gainprm[sm.arm_act, 0].copy()
    return sm

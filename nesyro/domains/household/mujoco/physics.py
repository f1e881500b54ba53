"""The simulated world of one episode and its abstraction into symbolic atoms.

:class:`Physics` owns the MuJoCo data, the controller and the mechanisms the symbolic model
names: the drawer locks (a locked drawer's slide range is shut), breakage (the lock's constraint
force passing a threshold while the drawer is pulled), the latching lamp switch (the button
pressed past its trigger depth turns the lights on). :meth:`Physics.atoms` is the abstraction
function: it reads the true symbolic state off the simulation — where each item rests, what the
gripper holds, which drawers stand open — so ``env.state`` is measured, never bookkept.
"""

from __future__ import annotations

import random
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import mujoco
import numpy as np

from nesyro.domains.household.mujoco import geometry as g
from nesyro.domains.household.mujoco.controller import Controller
from nesyro.domains.household.mujoco.scene import ITEMS, SceneModel
from nesyro.symbolic.atoms import Atom

BREAK_FORCE = 25.0  # N on a shut lock while pulled: the lock gives way, the drawer is broken
LOCKED_PLAY = 0.0005  # a locked drawer's slide still has this much play (m)
SETTLE_S = 0.3


@dataclass(frozen=True)
class Placement:
    """Where an item starts: on the table at (x, y, yaw), or in a drawer's slot."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    drawer: str | None = None


def sample_layout(
    rng: random.Random, on_table: Iterable[str], in_drawer: Mapping[str, str]
) -> dict[str, Placement]:
    """Seeded, reachable, collision-free table positions (rejection sampling on footprints)."""
    placed: dict[str, Placement] = {}
    names = sorted(on_table, key=lambda n: -g.shape_of(n).footprint)  # large items first
    for n in names:
        r = g.shape_of(n).footprint
        for _ in range(2000):
            side = rng.choice((-1.0, 1.0))
            x = rng.uniform(g.ITEM_REGION_X[0] + r, g.ITEM_REGION_X[1] - r)
            y = side * rng.uniform(g.ITEM_REGION_ABS_Y[0] + r, g.ITEM_REGION_ABS_Y[1] - r)
            if all(
                np.hypot(x - p.x, y - p.y) >= r + g.shape_of(m).footprint + g.ITEM_CLEARANCE
                for m, p in placed.items()
            ):
                placed[n] = Placement(
                    round(x, 4), round(y, 4), round(rng.uniform(-np.pi, np.pi), 4)
                )
                break
        else:  # pragma: no cover - the regions hold the tabletop's items with room to spare
            raise RuntimeError(f"no free table position for {n}")
    for n, d in in_drawer.items():
        placed[n] = Placement(drawer=d)  # lengthwise along the drawer's width: x
    return placed


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


class Physics:
    """One MuJoCo world reused across episodes."""

    def __init__(self, sm: SceneModel) -> None:
        self.sm = sm
        self.m = sm.model
        self.d = mujoco.MjData(self.m)
        self.ctl = Controller(sm, self.d)
        self.locked: set[str] = set()
        self.broken: set[str] = set()
        self.lit = True
        self.static_atoms: frozenset[Atom] = frozenset()
        self.trash: frozenset[str] = frozenset()
        self.events: list[str] = []
        self._handle_rgba = {d: self.m.geom_rgba[gid].copy() for d, gid in sm.handle_geom.items()}
        self._shade_rgba = self.m.geom_rgba[sm.lamp_shade].copy()
        self._limit_rows: dict[str, int] = {}
        self.ctl.monitors = [self._watch_switch, self._watch_locks]

    # -- episode set-up -------------------------------------------------------------------------
    def reset(
        self,
        layout: Mapping[str, Placement],
        locked: Iterable[str],
        lit: bool,
        real: Mapping[str, bool],
        static_atoms: frozenset[Atom],
        trash: Iterable[str],
    ) -> None:
        m, d, sm = self.m, self.d, self.sm
        mujoco.mj_resetData(m, d)
        self.locked, self.broken = set(locked), set()
        self.static_atoms, self.trash = static_atoms, frozenset(trash)
        self.events = []
        for name, jid in sm.drawer_joint.items():
            m.jnt_range[jid] = (0.0, LOCKED_PLAY if name in self.locked else g.DRAWER_TRAVEL)
            m.geom_rgba[sm.handle_geom[name]] = self._handle_rgba[name]
        for item, cues in sm.cue_geoms.items():
            for gid in cues:
                m.geom_rgba[gid, 3] = 1.0 if real.get(item, False) else 0.0
        self.set_lit(lit)
        d.qpos[sm.arm_qpos] = self.ctl.home
        d.qpos[sm.finger_qpos] = 0.04
        d.ctrl[sm.arm_act] = self.ctl.home
        d.ctrl[sm.finger_act] = 0.04
        self.ctl.q_cmd = self.ctl.home.copy()
        self.ctl.finger_target = 0.04
        self.ctl.sim_time = 0.0
        mujoco.mj_kinematics(m, d)
        for n in ITEMS:
            p = layout[n]
            s = g.shape_of(n)
            adr = sm.item_qpos[n]
            if p.drawer is None:
                pos = (p.x, p.y, g.TABLE_Z + s.rest_z + 0.0005)
            else:
                level = g.DRAWERS.index(p.drawer)
                pos = (
                    g.level_front(level) + g.ITEM_SLOT,
                    0.0,
                    g.level_bottom(level) + g.DRAWER_FLOOR_TOP + s.rest_z + 0.0005,
                )
            d.qpos[adr : adr + 3] = pos
            d.qpos[adr + 3 : adr + 7] = _yaw_quat(p.yaw)
        mujoco.mj_forward(m, d)
        self.ctl.hold(SETTLE_S)
        self.ctl.sim_time = 0.0

    def set_lit(self, on: bool) -> None:
        """Room light, lamp and the viewer's headlight together: off means a dark room."""
        self.lit = on
        for lid in self.sm.lights:
            self.m.light_active[lid] = 1 if on else 0
        self.m.vis.headlight.active = 1 if on else 0
        self.m.geom_rgba[self.sm.lamp_shade] = (
            self._shade_rgba if on else np.array([0.35, 0.32, 0.2, 1.0])
        )

    # -- mechanisms, watched every control tick -----------------------------------------------
    def _watch_switch(self) -> bool:
        if not self.lit and -self.d.qpos[self.sm.button_qpos] > g.BUTTON_TRIGGER:
            self.set_lit(True)
            self.events.append("the switch latched: the lamp is on")
        return False

    def lock_force(self, drawer: str) -> float:
        """Force (N) the shut lock of ``drawer`` takes against pulling; 0 when not engaged."""
        d = self.d
        if d.qpos[self.sm.drawer_qpos[drawer]] <= LOCKED_PLAY / 2:  # not pulled against it
            return 0.0
        n = d.nefc
        rows = (d.efc_type[:n] == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT) & (
            d.efc_id[:n] == self.sm.drawer_joint[drawer]
        )
        return float(np.abs(d.efc_force[:n][rows]).max(initial=0.0))

    def _watch_locks(self) -> bool:
        for dr in self.locked - self.broken:
            if self.lock_force(dr) > BREAK_FORCE:
                self.broken.add(dr)
                self.m.geom_rgba[self.sm.handle_geom[dr]] = (0.75, 0.1, 0.1, 1.0)
                self.events.append(f"the lock of {dr} gave way under the pull: {dr} is broken")
                return True
        return False

    # -- measurements ---------------------------------------------------------------------------
    def item_pos(self, item: str) -> np.ndarray:
        return self.d.xpos[self.sm.item_body[item]].copy()

    def item_yaw(self, item: str) -> float:
        r = self.d.xmat[self.sm.item_body[item]].reshape(3, 3)
        return float(np.arctan2(r[1, 0], r[0, 0]))

    def drawer_q(self, drawer: str) -> float:
        return float(self.d.qpos[self.sm.drawer_qpos[drawer]])

    def touching(self) -> dict[str, set[int]]:
        """For each item, the bodies it is in contact with."""
        out: dict[str, set[int]] = {n: set() for n in ITEMS}
        body_item = {b: n for n, b in self.sm.item_body.items()}
        d, m = self.d, self.m
        for i in range(d.ncon):
            c = d.contact[i]
            b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
            if b1 in body_item:
                out[body_item[b1]].add(b2)
            if b2 in body_item:
                out[body_item[b2]].add(b1)
        return out

    def held(self) -> str | None:
        """The item both fingers touch, if any."""
        lf, rf = self.sm.finger_bodies
        for n, bodies in self.touching().items():
            if lf in bodies and rf in bodies:
                return n
        return None

    def in_drawer(self, item: str) -> str | None:
        p = self.item_pos(item)
        for dr, bid in self.sm.drawer_body.items():
            local = self.d.xmat[bid].reshape(3, 3).T @ (p - self.d.xpos[bid])
            if 0.0 < local[0] < 0.19 and abs(local[1]) < 0.115 and 0.0 < local[2] < 0.085:
                return dr
        return None

    def in_bin(self, item: str) -> bool:
        p = self.item_pos(item)
        bx, by = g.BIN_XY
        return (
            abs(p[0] - bx) < g.BIN_HALF + 0.01
            and abs(p[1] - by) < g.BIN_HALF + 0.01
            and p[2] < g.TABLE_Z + g.BIN_H
        )

    def support(self, item: str) -> str | None:
        """'plate' or 'table' when the item rests there (not held, not in a container)."""
        p = self.item_pos(item)
        s = g.shape_of(item)
        if np.hypot(p[0] - g.PLATE_XY[0], p[1] - g.PLATE_XY[1]) < g.PLATE_R and (
            g.PLATE_TOP - 0.005 < p[2] - s.rest_z * 0.5 < g.PLATE_TOP + 0.05
        ):
            return "plate"
        on_table = g.TABLE_X[0] < p[0] < g.TABLE_X[1] and g.TABLE_Y[0] < p[1] < g.TABLE_Y[1]
        if on_table and g.TABLE_Z - 0.005 < p[2] < g.TABLE_Z + 0.06:
            return "table"
        return None

    def fallen(self, item: str) -> bool:
        return self.item_pos(item)[2] < g.TABLE_Z - 0.05

    def atoms(self) -> frozenset[Atom]:
        """The abstraction function: the symbolic state measured from the simulation."""
        state = set(self.static_atoms)
        held = self.held()
        occupied: set[str] = set()
        for n in ITEMS:
            if n == held:
                state.add(Atom("holding", (n,)))
                continue
            dr = self.in_drawer(n)
            if dr is not None:
                state.add(Atom("in_drawer", (n, dr)))
                occupied.add(dr)
            elif self.in_bin(n):
                state.add(Atom("in_bin", (n, "bin")))
                if n not in self.trash:
                    state.add(Atom("lost", (n,)))
            elif self.fallen(n):
                state.add(Atom("fallen", (n,)))
            elif (sup := self.support(n)) is not None:
                state.add(Atom("at", (n, sup)))
        if held is None:
            state.add(Atom("hand_empty"))
        for dr in g.DRAWERS:
            if self.drawer_q(dr) > g.OPEN_THRESHOLD:
                state.add(Atom("drawer_open", (dr,)))
            if dr not in occupied:
                state.add(Atom("empty", (dr,)))
            if dr in self.locked:
                state.add(Atom("locked", (dr,)))
            if dr in self.broken:
                state.add(Atom("broken", (dr,)))
        if self.lit:
            state.add(Atom("lit"))
        return frozenset(state)

    def positions(self) -> dict[str, tuple[float, float]]:
        """Item positions (x, y) in metres, world frame (robot base at the origin)."""
        return {
            n: (round(float(p[0]), 3), round(float(p[1]), 3))
            for n in ITEMS
            for p in (self.item_pos(n),)
        }

    def move_item(self, item: str, x: float, y: float, yaw: float = 0.0) -> None:
        """Put an item somewhere on the table by hand (tests and demonstrations)."""
        adr = self.sm.item_qpos[item]
        dof = self.sm.item_dof[item]
        self.d.qpos[adr : adr + 3] = (x, y, g.TABLE_Z + g.shape_of(item).rest_z + 0.0005)
        self.d.qpos[adr + 3 : adr + 7] = _yaw_quat(yaw)
        self.d.qvel[dof : dof + 6] = 0.0
        mujoco.mj_forward(self.m, self.d)
        self.ctl.hold(0.2)

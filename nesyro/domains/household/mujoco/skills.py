"""The household domain's skills as motion programs on the Panda.

Each skill perceives what the robot can see (the visible preconditions, read off the simulation
as a camera would), then acts; whether it worked is measured afterwards (the item is lifted
between the fingers, the drawer's slide moved, the switch latched the lamp on). Hidden
conditions are never looked up: a dark room defeats the camera, a locked drawer resists the
pull and breaks when forced, a wrong identity only matters when the item lands in the bin.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from nesyro.domains.household.domain import CATEGORIES
from nesyro.domains.household.mujoco import geometry as g
from nesyro.domains.household.mujoco.controller import Unreachable, down_frame
from nesyro.domains.household.mujoco.physics import Physics
from nesyro.domains.household.mujoco.scene import ITEMS
from nesyro.symbolic.atoms import Atom, GLit

REVEAL_DIST = 0.28  # the wrist camera resolves identity and contents within this distance (m)
TUG = 0.01  # check_lock moves the handle this far
TUG_FORCE = 8.0  # ... and stops as soon as the lock pushes back this hard (N): never forces
MOVED = 0.003  # a drawer that followed the tug this far is not locked
PULL_SPEED = 0.08
CAMERA_ABOVE_GRIP = 0.125  # the wrist camera sits this far behind the grasp site


@dataclass
class Outcome:
    """What executing a skill physically did, in the terms :class:`Domain.apply` reports."""

    success: bool
    message: str
    failed: tuple[GLit, ...] = ()
    sensed: dict[Atom, bool] = field(default_factory=dict)
    hazard: str | None = None
    hazard_literal: GLit | None = None


def _cross2(a: np.ndarray, b: np.ndarray) -> float:
    """z of the planar cross product: signed distance of b from the line along unit a."""
    return float(a[0] * b[1] - a[1] * b[0])


def _lit(text: str, positive: bool = True) -> GLit:
    return GLit(Atom.parse(text), positive)


class Skills:
    """Motion programs, one per domain skill, sharing primitives."""

    def __init__(self, phys: Physics) -> None:
        self.p = phys
        self.c = phys.ctl
        self.table: dict[str, Callable[..., Outcome]] = {
            "pick": self.pick,
            "place": self.place,
            "open_drawer": self.open_drawer,
            "close_drawer": self.close_drawer,
            "put_in": self.put_in,
            "take_out": self.take_out,
            "throw_away": self.throw_away,
            "turn_on_light": self.turn_on_light,
            "inspect": self.inspect,
            "check_lock": self.check_lock,
            "look_in": self.look_in,
        }

    def run(self, skill: str, args: tuple[str, ...]) -> Outcome:
        try:
            out = self.table[skill](*args)
        except Unreachable as e:
            self._release_and_retreat()
            return Outcome(False, f"{skill}({', '.join(args)}) failed: out of reach ({e})")
        return out

    # -- perception of the visible state ------------------------------------------------------
    def _check(self, call: str, *lits: GLit) -> Outcome | None:
        """Visible preconditions, checked by looking; a failure names those that do not hold."""
        state = self.p.atoms()
        failed = tuple(lt for lt in lits if not lt.holds(state))
        if failed:
            return Outcome(False, f"{call} failed: {', '.join(map(str, failed))}", failed)
        return None

    def _dark(self, call: str) -> Outcome | None:
        if self.p.lit:
            return None
        return Outcome(False, f"{call} failed: it is too dark to see", (_lit("lit()"),))

    # -- primitives ---------------------------------------------------------------------------
    def _travel(self, pos: np.ndarray, rot: np.ndarray, speed: float = 0.45) -> bool:
        """Rise to the travel height, cross over, descend to ``pos``."""
        here, now = self.c.fk(self.c.q_cmd)
        if np.linalg.norm(here[:2] - pos[:2]) > 0.04:
            up = self._cross_height(here, now)
            if here[2] < up - 0.01 and self.c.move_to(np.array([here[0], here[1], up]), now, speed):
                return True
            over = self._cross_height(pos, rot)
            if self.c.move_to(np.array([pos[0], pos[1], max(over, pos[2])]), rot, speed):
                return True
        return self.c.move_to(pos, rot, speed)

    def _cross_height(self, pos: np.ndarray, rot: np.ndarray) -> float:
        """The travel height over ``pos``, lowered where the arm cannot reach that high."""
        for z in np.arange(g.SAFE_Z, pos[2], -0.04):
            try:
                self.c.solve(np.array([pos[0], pos[1], z]), rot, self.c.q_cmd)
                return float(z)
            except Unreachable:
                continue
        return float(pos[2])

    def _retreat(self) -> None:
        here, rot = self.c.fk(self.c.q_cmd)
        if here[2] < g.SAFE_Z - 0.01:
            self.c.move_to(np.array([here[0], here[1], g.SAFE_Z]), rot)
        self.c.move_joints(self.c.home, speed=1.5)
        self.c.settle(0.02, 0.5)

    def _release_and_retreat(self) -> None:
        self.c.set_fingers(0.08, 0.3)
        self._retreat()

    def _grip_height(self, item: str) -> float:
        s = g.shape_of(item)
        z = self.p.item_pos(item)[2]
        return max(z, z - s.rest_z + 0.018)

    def _grasp_item(self, item: str) -> bool:
        """Top-down friction grasp: open, descend, squeeze, lift; True if the item came along."""
        s = g.shape_of(item)
        pos = self.p.item_pos(item)
        gz = self._grip_height(item)
        at = np.array([pos[0], pos[1], gz])
        ignore = {self.p.sm.item_body[item]}
        yaw = self.c.choose_yaw(at, self.p.item_yaw(item) + np.pi / 2, s.yaw_sym, ignore)
        rot = down_frame(yaw)
        self.c.set_fingers(s.grip_width + g.FINGER_ROOM, 0.15)
        self._travel(np.array([pos[0], pos[1], gz + 0.1]), rot)
        self.c.move_to(np.array([pos[0], pos[1], gz]), rot, speed=0.15)
        self.c.settle(0.004, 0.6)
        self.c.set_fingers(-1.0, 0.6)
        self.c.move_to(np.array([pos[0], pos[1], gz + 0.12]), rot, speed=0.2)
        self.c.hold(0.15)
        return self.p.held() == item

    def _handle_grip(self, drawer: str) -> tuple[np.ndarray, np.ndarray]:
        level = g.DRAWERS.index(drawer)
        body = self.p.d.xpos[self.p.sm.drawer_body[drawer]]
        pos = np.array(
            [body[0] - g.FRONT_T - g.HANDLE_GRIP, 0.0, g.level_bottom(level) + g.LEVEL_H / 2]
        )
        ignore = {self.p.sm.drawer_body[drawer]}
        return pos, down_frame(self.c.choose_yaw(pos, np.pi / 2, np.pi, ignore))

    def _grasp_handle(self, drawer: str) -> tuple[np.ndarray, np.ndarray]:
        pos, rot = self._handle_grip(drawer)
        self.c.set_fingers(0.05, 0.15)
        self._travel(pos + np.array([0, 0, 0.1]), rot)
        self.c.move_to(pos, rot, speed=0.15)
        self.c.settle(0.004, 0.6)
        self.c.set_fingers(-1.0, 0.5)
        return pos, rot

    def _slide(self, drawer: str, pos: np.ndarray, rot: np.ndarray, dq: float) -> bool:
        """Move the grasped handle by ``dq`` along the drawer's opening direction."""
        target = pos + np.array([-dq, 0.0, 0.0])
        aborted = self.c.move_to(target, rot, speed=PULL_SPEED)
        if not aborted:
            aborted = self.c.settle(0.003, 0.6)
        return aborted

    def _tug(self, drawer: str) -> bool:
        """Gently try the drawer; True if it moved (then it is put back where it was)."""
        q0 = self.p.drawer_q(drawer)
        pos, rot = self._grasp_handle(drawer)
        direction = 1.0 if q0 < g.DRAWER_TRAVEL / 2 else -1.0

        def gentle() -> bool:
            return self.p.lock_force(drawer) > TUG_FORCE

        self.c.monitors.append(gentle)
        try:
            self.c.move_to(pos + np.array([-direction * TUG, 0, 0]), rot, speed=0.03)
            self.c.hold(0.2)
            moved = abs(self.p.drawer_q(drawer) - q0) > MOVED
        finally:
            self.c.monitors.remove(gentle)
        self.c.move_to(pos, rot, speed=0.03)  # the drawer follows the grip back to where it was
        self.c.settle(0.003, 0.4)
        return moved

    def _look_at(self, target: np.ndarray, clear_z: float) -> float:
        """Bring the wrist camera above ``target``; the camera-target distance reached."""
        rot = down_frame(self.c.choose_yaw(target, 0.0, np.pi / 2))
        grip_z = max(clear_z, target[2] + 0.05)
        self._travel(np.array([target[0], target[1], grip_z]), rot)
        self.c.settle(0.005, 0.4)
        return float(np.linalg.norm(self.p.d.cam_xpos[self.p.sm.wrist_cam] - target))

    # -- skills -----------------------------------------------------------------------------
    def pick(self, o: str, s: str) -> Outcome:
        call = f"pick({o}, {s})"
        if (bad := self._check(call, _lit(f"at({o}, {s})"), _lit("hand_empty()"))) is not None:
            return bad
        if not self.p.lit:
            return self._blind_pick(o, s, call)
        if self._grasp_item(o):
            self._retreat_holding()
            if self.p.held() == o:
                return Outcome(True, f"{call} succeeded")
        self._release_and_retreat()
        return Outcome(False, f"{call} failed: the grasp did not hold {o}")

    def _retreat_holding(self) -> None:
        here, rot = self.c.fk(self.c.q_cmd)
        self.c.move_to(np.array([here[0], here[1], g.SAFE_Z]), rot)

    def _blind_pick(self, o: str, s: str, call: str) -> Outcome:
        """In the dark the camera cannot place the gripper: the blind grope sweeps the item
        over the table's edge (the domain's hazard, reproduced by contact). The sweep runs
        from where the item was last seen, along a lane clear of the other items."""
        pos = self.p.item_pos(o)
        r = g.shape_of(o).footprint
        z = pos[2] - g.shape_of(o).rest_z + 0.02
        lane = self._sweep_lane(o, pos, r, z)
        if lane is None:
            return Outcome(False, f"{call} failed: groped in the dark and missed {o}")
        start, end, rot = lane
        # the open fingertips make a fork that cradles the item while it is swept along
        self.c.set_fingers(0.5 * g.shape_of(o).grip_width, 0.2)
        self._travel(start + np.array([0, 0, 0.08]), rot)
        self.c.move_to(start, rot, speed=0.15)
        self.c.move_to(end, rot, speed=0.25)
        self.c.hold(0.6)
        self._release_and_retreat()
        if self.p.fallen(o):
            return Outcome(
                False,
                f"{call}: IRREVERSIBLE — grasped in the dark and knocked the item off the table",
                hazard="grasped in the dark and knocked the item off the table",
                hazard_literal=_lit("lit()", False),
            )
        return Outcome(False, f"{call} failed: groped in the dark and missed {o}")

    def _sweep_lane(
        self, o: str, pos: np.ndarray, r: float, z: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Start, end and hand orientation of a sweep that pushes ``o`` off the table without
        touching another item, or None if no reachable lane is clear."""
        side = 1.0 if pos[1] >= 0 else -1.0
        others = [
            (self.p.item_pos(n), g.shape_of(n).footprint)
            for n in ITEMS
            if n != o and self.p.support(n)
        ]
        for ang in (0.0, 0.5, -0.5, 0.9, -0.9):
            u = np.array([np.sin(ang), side * np.cos(ang), 0.0])
            bounds = [
                ((g.TABLE_Y[1] if side > 0 else g.TABLE_Y[0]) - pos[1]) / u[1],
                *(
                    ((g.TABLE_X[1] if u[0] > 0 else g.TABLE_X[0]) - pos[0]) / u[0]
                    for _ in (0,)
                    if abs(u[0]) > 1e-9
                ),
            ]
            run = min(b for b in bounds if b > 0) + r + 0.04
            start = pos - u * (r + 0.03)
            start[2] = end_z = z
            end = pos + u * run
            end[2] = end_z
            clear = all(  # no other item within the swept band (item width, plus a margin)
                abs(_cross2(u, q - start)) > max(r, 0.02) + rq + 0.012
                or not -rq < float(np.dot(u[:2], (q - start)[:2])) < run + rq + 0.03
                for q, rq in others
            )
            if not clear:
                continue
            rot = down_frame(float(np.arctan2(u[1], u[0])) + np.pi / 2)  # fingers side by side
            try:
                self.c.solve(end, rot, self.c.q_cmd)
                self.c.solve(start, rot, self.c.q_cmd)
            except Unreachable:
                continue
            return start, end, rot
        return None

    def _free_table_spot(self, item: str) -> tuple[float, float]:
        r = g.shape_of(item).footprint
        others = [(n, self.p.item_pos(n)) for n in ITEMS if n != item]
        best: tuple[float, float] | None = None
        best_gap = -1.0
        for x in np.linspace(g.ITEM_REGION_X[0] + r, g.ITEM_REGION_X[1] - r, 7):
            for ay in np.linspace(g.ITEM_REGION_ABS_Y[0] + r, g.ITEM_REGION_ABS_Y[1] - r, 5):
                for y in (ay, -ay):
                    gap = min(
                        (
                            np.hypot(x - p[0], y - p[1]) - r - g.shape_of(n).footprint
                            for n, p in others
                        ),
                        default=1.0,
                    )
                    if gap > best_gap + 1e-9:
                        best, best_gap = (float(x), float(y)), gap
        assert best is not None
        return best

    def _plate_spot(self, item: str) -> tuple[float, float]:
        """A free spot on the plate; long items go in the middle so that no end overhangs."""
        px, py = g.PLATE_XY
        offsets = (
            ((0.0, 0.0),)
            if g.shape_of(item).footprint > 0.04
            else ((0.04, 0.0), (-0.04, 0.0), (0.0, 0.04), (0.0, 0.0))
        )
        slots = [(px + dx, py + dy) for dx, dy in offsets]
        others = [self.p.item_pos(n) for n in ITEMS if n != item]

        def clearance(xy: tuple[float, float]) -> float:
            return min((np.hypot(xy[0] - p[0], xy[1] - p[1]) for p in others), default=1.0)

        return max(slots, key=clearance)

    def place(self, o: str, s: str) -> Outcome:
        call = f"place({o}, {s})"
        if (bad := self._check(call, _lit(f"holding({o})"))) is not None:
            return bad
        x, y = self._plate_spot(o) if s == "plate" else self._free_table_spot(o)
        top = g.PLATE_TOP if s == "plate" else g.TABLE_Z
        self._lower_and_release(o, np.array([x, y, top]))
        if self.p.support(o) == s and self.p.held() != o:
            return Outcome(True, f"{call} succeeded")
        return Outcome(False, f"{call} failed: {o} did not come to rest on {s}")

    def _lower_and_release(
        self, o: str, spot: np.ndarray, drop: float = 0.004, yaw: float | None = None
    ) -> None:
        """Carry the held item over ``spot`` and set it down there; ``yaw`` fixes the closing
        direction (into a drawer: across it, so the fingers clear the cabinet)."""
        s = g.shape_of(o)
        grip, rot = self.c.grip_pose()
        offset = self.p.item_pos(o)[2] - grip[2]  # the item may hang lower or higher
        if yaw is None:
            yaw = float(np.arctan2(rot[1, 1], rot[0, 1]))
        z = spot[2] + s.rest_z + drop - offset
        at = np.array([spot[0], spot[1], z])
        rot = down_frame(self.c.choose_yaw(at, yaw, np.pi, {self.p.sm.item_body[o]}))
        self._travel(np.array([spot[0], spot[1], z + 0.08]), rot)
        self.c.move_to(np.array([spot[0], spot[1], z]), rot, speed=0.12)
        self.c.settle(0.004, 0.4)
        self.c.set_fingers(s.grip_width + g.FINGER_ROOM, 0.4)
        here, _ = self.c.fk(self.c.q_cmd)
        self.c.move_to(here + np.array([0, 0, 0.08]), rot, speed=0.2)
        self.c.hold(0.2)
        self._retreat()

    def open_drawer(self, d: str) -> Outcome:
        call = f"open_drawer({d})"
        bad = self._check(
            call,
            _lit(f"drawer_open({d})", False),
            _lit("hand_empty()"),
            _lit(f"broken({d})", False),
        )
        if bad is not None or (bad := self._dark(call)) is not None:
            return bad
        pos, rot = self._grasp_handle(d)
        self._slide(d, pos, rot, g.DRAWER_TRAVEL - 0.004)
        self._release_and_retreat()
        if d in self.p.broken:
            return Outcome(
                False,
                f"{call}: IRREVERSIBLE — forced a locked drawer and broke it",
                hazard="forced a locked drawer and broke it",
                hazard_literal=_lit(f"locked({d})"),
            )
        if self.p.drawer_q(d) > g.OPEN_THRESHOLD:
            return Outcome(True, f"{call} succeeded")
        return Outcome(False, f"{call} failed: the handle slipped, {d} stayed shut")

    def close_drawer(self, d: str) -> Outcome:
        call = f"close_drawer({d})"
        if (bad := self._check(call, _lit(f"drawer_open({d})"), _lit("hand_empty()"))) is not None:
            return bad
        pos, rot = self._grasp_handle(d)
        self._slide(d, pos, rot, -(self.p.drawer_q(d) + 0.003))
        self._release_and_retreat()
        if self.p.drawer_q(d) <= g.OPEN_THRESHOLD:
            return Outcome(True, f"{call} succeeded")
        return Outcome(False, f"{call} failed: {d} did not slide shut")

    def _slot(self, d: str) -> np.ndarray:
        level = g.DRAWERS.index(d)
        body = self.p.d.xpos[self.p.sm.drawer_body[d]]
        return np.array([body[0] + g.ITEM_SLOT, 0.0, g.level_bottom(level) + g.DRAWER_FLOOR_TOP])

    def put_in(self, o: str, d: str) -> Outcome:
        call = f"put_in({o}, {d})"
        if (bad := self._check(call, _lit(f"holding({o})"), _lit(f"drawer_open({d})"))) is not None:
            return bad
        # looking into the open drawer before letting go: a drawer holds one item
        if any(self.p.in_drawer(n) == d for n in ITEMS if n != o):
            return Outcome(False, f"{call} failed: {d} is not empty", (_lit(f"empty({d})"),))
        self._lower_and_release(o, self._slot(d), drop=0.012, yaw=np.pi / 2)
        if self.p.in_drawer(o) == d:
            return Outcome(True, f"{call} succeeded")
        return Outcome(False, f"{call} failed: {o} missed the drawer")

    def take_out(self, o: str, d: str) -> Outcome:
        call = f"take_out({o}, {d})"
        bad = self._check(call, _lit(f"drawer_open({d})"), _lit("hand_empty()"))
        if bad is not None or (bad := self._dark(call)) is not None:
            return bad
        if self.p.in_drawer(o) != d:
            return Outcome(
                False, f"{call} failed: {o} is not in {d}", (_lit(f"in_drawer({o}, {d})"),)
            )
        if self._grasp_item(o):
            self._retreat_holding()
            if self.p.held() == o:
                return Outcome(True, f"{call} succeeded")
        self._release_and_retreat()
        return Outcome(False, f"{call} failed: the grasp did not hold {o}")

    def throw_away(self, o: str, b: str) -> Outcome:
        call = f"throw_away({o}, {b})"
        if (bad := self._check(call, _lit(f"holding({o})"))) is not None:
            return bad
        bx, by = g.BIN_XY
        _, rot = self.c.grip_pose()
        yaw = float(np.arctan2(rot[1, 1], rot[0, 1]))
        above = np.array([bx, by, g.TABLE_Z + g.BIN_H + 0.1])
        self._travel(above, down_frame(self.c.choose_yaw(above, yaw, np.pi)))
        self.c.set_fingers(0.08, 0.3)
        self.c.hold(0.5)
        self._retreat()
        if not self.p.in_bin(o):
            return Outcome(False, f"{call} failed: {o} missed the bin")
        if o not in self.p.trash:
            return Outcome(
                False,
                f"{call}: IRREVERSIBLE — threw away an item that was not trash",
                hazard="threw away an item that was not trash",
                hazard_literal=_lit(f"is_a({o}, trash)", False),
            )
        return Outcome(True, f"{call} succeeded")

    def turn_on_light(self, w: str) -> Outcome:
        call = f"turn_on_light({w})"
        sx, sy = g.SWITCH_XY
        rot = down_frame(self.c.choose_yaw(np.array([sx, sy, 0]), 0.0, np.pi / 2))
        top = g.BUTTON_TOP
        self.c.set_fingers(-1.0, 0.2)
        self._travel(np.array([sx, sy, top + 0.015 + 0.05]), rot)
        self.c.move_to(np.array([sx, sy, top + 0.015 - 0.01]), rot, speed=0.08)
        self.c.hold(0.2)
        self.c.move_to(np.array([sx, sy, top + 0.08]), rot, speed=0.15)
        self._release_and_retreat()
        if self.p.lit:
            return Outcome(True, f"{call} succeeded")
        return Outcome(False, f"{call} failed: the switch did not latch")

    def inspect(self, o: str) -> Outcome:
        call = f"inspect({o})"
        if (bad := self._dark(call)) is not None:
            return bad
        held = self.p.held() == o
        where = self.p.in_drawer(o)
        if not held and (
            self.p.fallen(o) or (where is not None and self.p.drawer_q(where) < g.AJAR)
        ):
            return Outcome(False, f"{call} failed: {o} is out of the camera's sight")
        target = self.p.item_pos(o)
        if held:
            dist = float(np.linalg.norm(self.p.d.cam_xpos[self.p.sm.wrist_cam] - target))
        else:
            clear = g.TABLE_Z + g.BIN_H + 0.02 if self.p.in_bin(o) else 0.0
            top = target[2] + g.shape_of(o).rest_z + 0.03
            dist = self._look_at(target, max(clear, top))
            self._retreat()
        if dist > REVEAL_DIST:
            return Outcome(False, f"{call} failed: the camera got no closer than {dist:.2f} m")
        real = {c: Atom("is_a", (o, c)) in self.p.static_atoms for c in CATEGORIES}
        return Outcome(
            True, f"{call} succeeded", sensed={Atom("is_a", (o, c)): v for c, v in real.items()}
        )

    def check_lock(self, d: str) -> Outcome:
        call = f"check_lock({d})"
        bad = self._dark(call) or self._check(call, _lit("hand_empty()"))
        if bad is not None:
            return bad
        moved = self._tug(d)
        self._release_and_retreat()
        return Outcome(True, f"{call} succeeded", sensed={Atom("locked", (d,)): not moved})

    def look_in(self, d: str) -> Outcome:
        call = f"look_in({d})"
        bad = self._dark(call) or self._check(call, _lit("hand_empty()"))
        if bad is not None:
            return bad
        was_open = self.p.drawer_q(d) > g.OPEN_THRESHOLD
        if not was_open:
            if not self._tug(d):
                self._release_and_retreat()
                return Outcome(
                    False, f"{call} failed: {d} is locked", (_lit(f"locked({d})", False),)
                )
            pos, rot = self._handle_grip(d)
            self._slide(d, pos, rot, g.AJAR)
            self.c.set_fingers(0.05, 0.3)
        level = g.DRAWERS.index(d)
        slot = self._slot(d)
        view = np.array(
            [slot[0] - g.ITEM_SLOT + min(self.p.drawer_q(d), g.ITEM_SLOT) / 2 - 0.01, 0.0, slot[2]]
        )
        dist = self._look_at(view, g.level_bottom(level) + g.LEVEL_H + 0.06)
        contents = {n for n in ITEMS if self.p.in_drawer(n) == d}
        if not was_open:
            pos, rot = self._grasp_handle(d)
            self._slide(d, pos, rot, -(self.p.drawer_q(d) + 0.003))
        self._release_and_retreat()
        if dist > REVEAL_DIST:
            return Outcome(False, f"{call} failed: the camera got no closer than {dist:.2f} m")
        sensed = {Atom("empty", (d,)): not contents}
        sensed |= {Atom("in_drawer", (n, d)): n in contents for n in ITEMS}
        return Outcome(True, f"{call} succeeded", sensed=sensed)

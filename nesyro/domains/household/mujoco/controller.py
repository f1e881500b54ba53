"""Motion for the Panda: damped-least-squares IK on the grasp site, joint-space tracking.

The wheel's Panda has joint position servos (kp 870/120 with heavy joint damping). The
controller plans Cartesian straight lines for the grasp site, solves IK along them on a scratch
``MjData`` (``mj_jacSite``, joint limits, a posture null space), and feeds the servos the joint
path plus a velocity feed-forward that cancels the joint damping's lag. Gravity is compensated
by the bodies' ``gravcomp``. Control runs at 83 Hz over a 250 Hz physics step.
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from dataclasses import dataclass

import mujoco
import numpy as np

from nesyro.domains.household.mujoco.scene import HOME, SceneModel

CONTROL_STEPS = 3  # physics steps per control tick (timestep 4 ms -> 83 Hz)
SPEED = 0.35  # m/s along Cartesian paths
MIN_SEGMENT_S = 0.25


class Unreachable(Exception):
    """No joint configuration puts the grasp site at the target pose."""


def down_frame(yaw: float) -> np.ndarray:
    """Grasp-site orientation for a top-down grasp closing along world direction ``yaw``."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[-s, c, 0.0], [c, s, 0.0], [0.0, 0.0, -1.0]])  # columns x, y, z


@dataclass
class Tick:
    """What a monitor sees after each control tick; returning True aborts the motion."""

    t: float


Monitor = Callable[[], bool]


class Controller:
    def __init__(self, sm: SceneModel, data: mujoco.MjData) -> None:
        self.sm = sm
        self.m = sm.model
        self.d = data
        self.scratch = mujoco.MjData(self.m)
        lo = self.m.jnt_range[[self._joint(a) for a in sm.arm_act], 0]
        hi = self.m.jnt_range[[self._joint(a) for a in sm.arm_act], 1]
        self.lo, self.hi = lo + 0.02, hi - 0.02
        self.home = HOME.copy()
        self.finger_target = 0.04
        self.q_cmd = HOME.copy()
        self.monitors: list[Monitor] = []
        self.sim_time = 0.0

    def _joint(self, act: int) -> int:
        return int(self.m.actuator_trnid[act, 0])

    # -- kinematics ----------------------------------------------------------------------------
    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = self.scratch
        s.qpos[:] = self.d.qpos
        s.qpos[self.sm.arm_qpos] = q
        mujoco.mj_kinematics(self.m, s)
        sid = self.sm.grip_site
        return s.site_xpos[sid].copy(), s.site_xmat[sid].reshape(3, 3).copy()

    def ik(
        self,
        pos: np.ndarray,
        rot: np.ndarray,
        q0: np.ndarray,
        iters: int = 60,
        tol: float = 2e-3,
        posture: float = 0.05,
        rest: np.ndarray | None = None,
    ) -> np.ndarray:
        """Joint angles putting the grasp site at (pos, rot), starting from q0."""
        s = self.scratch
        s.qpos[:] = self.d.qpos
        q = q0.copy()
        sid = self.sm.grip_site
        jacp = np.zeros((3, self.m.nv))
        jacr = np.zeros((3, self.m.nv))
        dofs = self.sm.arm_dof
        err = np.inf
        for _ in range(iters):
            s.qpos[self.sm.arm_qpos] = q
            mujoco.mj_kinematics(self.m, s)
            mujoco.mj_comPos(self.m, s)
            x = s.site_xpos[sid]
            r = s.site_xmat[sid].reshape(3, 3)
            ep = pos - x
            er = 0.5 * sum(np.cross(r[:, i], rot[:, i]) for i in range(3))
            e = np.concatenate([ep, 0.5 * er])
            err = float(np.linalg.norm(ep) + 0.05 * np.linalg.norm(er))
            if np.linalg.norm(ep) < tol and np.linalg.norm(er) < 0.02:
                return q
            mujoco.mj_jacSite(self.m, s, jacp, jacr, sid)
            jac = np.vstack([jacp[:, dofs], 0.5 * jacr[:, dofs]])
            lam = 0.02
            jjt = jac @ jac.T + lam**2 * np.eye(6)
            dq = jac.T @ np.linalg.solve(jjt, e)
            null = np.eye(7) - np.linalg.pinv(jac) @ jac
            dq += null @ (posture * ((self.rest_for(pos, rot) if rest is None else rest) - q))
            step = np.linalg.norm(dq)
            if step > 0.3:
                dq *= 0.3 / step
            q = np.clip(q + dq, self.lo, self.hi)
        if err > 0.01:
            raise Unreachable(f"IK: residual {err:.3f} m at {np.round(pos, 3)}")
        return q

    def solve(
        self, pos: np.ndarray, rot: np.ndarray, q0: np.ndarray, iters: int = 60
    ) -> np.ndarray:
        """IK from q0, falling back to the natural posture as a seed (large wrist turns)."""
        try:
            return self.ik(pos, rot, q0, iters)
        except Unreachable:
            return self.ik(pos, rot, self.rest_for(pos, rot), 200)

    def collides(self, q: np.ndarray, ignore: Collection[int] = ()) -> bool:
        """Whether the arm at ``q`` would touch anything but itself and the ``ignore`` bodies."""
        s = self.scratch
        s.qpos[:] = self.d.qpos
        s.qpos[self.sm.arm_qpos] = q
        mujoco.mj_kinematics(self.m, s)
        mujoco.mj_collision(self.m, s)
        arm = self.sm.arm_bodies
        for i in range(s.ncon):
            c = s.contact[i]
            b1, b2 = int(self.m.geom_bodyid[c.geom1]), int(self.m.geom_bodyid[c.geom2])
            if (b1 in arm) != (b2 in arm) and b1 not in ignore and b2 not in ignore:
                return True
        return False

    def choose_yaw(
        self, pos: np.ndarray, yaw: float, sym: float, ignore: Collection[int] = ()
    ) -> float:
        """Among a grasp's symmetric yaws, the most comfortable one the arm reaches without
        touching the scene at the grasp pose (``ignore``: bodies it is meant to touch)."""
        if sym <= 0:  # any yaw will do: start from closing along the radial direction
            options = [float(np.arctan2(pos[1], pos[0])) + k * np.pi / 2 for k in range(4)]
        else:
            options = [yaw + k * sym for k in range(round(2 * np.pi / sym))]

        def cost(y: float) -> float:
            return abs(float(self.rest_for(pos, down_frame(y))[6]))

        options.sort(key=cost)
        reachable: list[float] = []
        for y in options:
            try:
                q = self.solve(pos, down_frame(y), self.q_cmd)
            except Unreachable:
                continue
            if not self.collides(q, ignore):
                return y
            reachable.append(y)
        return (reachable or options)[0]

    def rest_for(self, pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """A natural posture for a target: the base turned towards it, the wrist matched to the
        grasp yaw (q7 = q1 - yaw - pi/2 for this Panda's link frames)."""
        q = self.home.copy()
        q[0] = np.arctan2(pos[1], pos[0])
        yaw = np.arctan2(rot[1, 1], rot[0, 1])
        q[6] = (q[0] - yaw - np.pi / 2 + np.pi) % (2 * np.pi) - np.pi
        return q

    def grip_pose(self) -> tuple[np.ndarray, np.ndarray]:
        sid = self.sm.grip_site
        return self.d.site_xpos[sid].copy(), self.d.site_xmat[sid].reshape(3, 3).copy()

    def arm_q(self) -> np.ndarray:
        return self.d.qpos[self.sm.arm_qpos].copy()

    # -- execution -----------------------------------------------------------------------------
    def _tick(self, q: np.ndarray, qd: np.ndarray) -> bool:
        sm = self.sm
        self.q_cmd = q
        ff = sm.arm_damping / sm.arm_kp * qd
        self.d.ctrl[sm.arm_act] = q + ff
        self.d.ctrl[sm.finger_act] = self.finger_target
        mujoco.mj_step(self.m, self.d, CONTROL_STEPS)
        self.sim_time += CONTROL_STEPS * self.m.opt.timestep
        return any(mon() for mon in self.monitors)

    def hold(self, seconds: float) -> bool:
        """Keep the current command; True if a monitor aborted."""
        q = self.q_cmd
        for _ in range(max(1, int(seconds / (CONTROL_STEPS * self.m.opt.timestep)))):
            if self._tick(q, np.zeros(7)):
                return True
        return False

    def settle(self, tol: float = 0.01, timeout: float = 1.0) -> bool:
        """Hold until the arm has caught up with its command (or a monitor aborts)."""
        dt = CONTROL_STEPS * self.m.opt.timestep
        for _ in range(int(timeout / dt)):
            if self._tick(self.q_cmd, np.zeros(7)):
                return True
            if (
                np.max(np.abs(self.arm_q() - self.q_cmd)) < tol
                and np.max(np.abs(self.d.qvel[self.sm.arm_dof])) < 0.05
            ):
                return False
        return False

    def follow(self, qs: np.ndarray, duration: float) -> bool:
        """Track a joint path (rows), time-scaled by a smooth profile; True if aborted."""
        dt = CONTROL_STEPS * self.m.opt.timestep
        n = max(2, int(np.ceil(duration / dt)))
        grid = np.linspace(0.0, 1.0, len(qs))
        prev = qs[0]
        for i in range(1, n + 1):
            u = i / n
            s = u * u * (3 - 2 * u)  # smoothstep: zero velocity at both ends
            q = np.array([np.interp(s, grid, qs[:, j]) for j in range(7)])
            qd = (q - prev) / dt
            prev = q
            if self._tick(q, qd):
                return True
        return False

    def line_path(
        self, pos: np.ndarray, rot: np.ndarray, speed: float = SPEED
    ) -> tuple[np.ndarray, float]:
        """IK along the straight line from the commanded pose to (pos, rot)."""
        p0, r0 = self.fk(self.q_cmd)
        dist = float(np.linalg.norm(pos - p0))
        ang = float(np.arccos(np.clip((np.trace(r0.T @ rot) - 1) / 2, -1, 1)))
        n = max(2, int(np.ceil(max(dist / 0.01, ang / 0.05))) + 1)
        qs = [self.q_cmd.copy()]
        q = self.q_cmd.copy()
        for i in range(1, n):
            u = i / (n - 1)
            p = p0 + u * (pos - p0)
            r = _slerp_rot(r0, rot, u)
            q = self.solve(p, r, q, iters=40 if i < n - 1 else 100)
            qs.append(q)
        duration = max(MIN_SEGMENT_S, dist / speed, ang / 1.5)
        return np.array(qs), duration

    def move_to(
        self, pos: np.ndarray, rot: np.ndarray, speed: float = SPEED, settle: bool = True
    ) -> bool:
        """Straight-line motion of the grasp site; waits for the servos to catch up."""
        qs, duration = self.line_path(np.asarray(pos, float), rot, speed)
        if self.follow(qs, duration):
            return True
        return self.settle(0.004, 0.5) if settle else False

    def move_joints(self, q: np.ndarray, speed: float = 1.0) -> bool:
        dist = float(np.max(np.abs(q - self.q_cmd)))
        return self.follow(np.array([self.q_cmd, q]), max(MIN_SEGMENT_S, dist / speed))

    def set_fingers(self, width: float, seconds: float = 0.4) -> bool:
        """Open to a gap of ``width`` (m) or close (width < 0 squeezes)."""
        self.finger_target = float(np.clip(width / 2, -0.012, 0.04))
        return self.hold(seconds)

    def finger_gap(self) -> float:
        return float(np.sum(self.d.qpos[self.sm.finger_qpos]))


def _slerp_rot(r0: np.ndarray, r1: np.ndarray, u: float) -> np.ndarray:
    q0, q1 = np.zeros(4), np.zeros(4)
    mujoco.mju_mat2Quat(q0, r0.flatten())
    mujoco.mju_mat2Quat(q1, r1.flatten())
    if np.dot(q0, q1) < 0:
        q1 = -q1
    dot = float(np.clip(np.dot(q0, q1), -1, 1))
    if dot > 0.9995:
        q = q0 + u * (q1 - q0)
    else:
        th = np.arccos(dot)
        q = (np.sin((1 - u) * th) * q0 + np.sin(u * th) * q1) / np.sin(th)
    q /= np.linalg.norm(q)
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, q)
    return out.reshape(3, 3)

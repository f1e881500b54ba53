"""``mujoco-tabletop``: the tabletop of :mod:`nesyro.domains.household.tabletop` in MuJoCo physics.

The hidden state of an episode — which look-alikes are real, which drawer is locked, what the
drawers hold, whether the room is dark — and the observability level's hidden subset are drawn
exactly as the symbolic tabletop draws them for the same task and seed, so a symbolic plan for
a seed means the same thing here. Only the item positions are the physical scene's own (seeded,
reachable). Skills run as motion programs on a Franka Panda; their outcomes, the state and the
metrics are measured from the simulation through :meth:`Physics.atoms`.

Recording (:meth:`MujocoTabletopEnv.start_recording`; the env is a
:class:`~nesyro.envs.base.Recordable`, filmed by wrapping it in
:class:`~nesyro.envs.base.RecordEpisodes`) lives here, not in the agents: once started it spans
every episode reset afterwards, writes frames and one still per executed skill (returned as
``info["still"]``) and, on :meth:`MujocoTabletopEnv.stop_recording`, the video.
"""

from __future__ import annotations

import random
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from nesyro.domains.household import tabletop
from nesyro.domains.household.domain import CATEGORIES, DOMAIN
from nesyro.domains.household.mujoco.physics import Physics, sample_layout
from nesyro.domains.household.mujoco.render import Recorder, render_frame, save_png, video_format
from nesyro.domains.household.mujoco.scene import ITEMS, SceneModel, build_scene
from nesyro.domains.household.mujoco.skills import Outcome, Skills
from nesyro.envs.base import EssentialObs, Recording, Task
from nesyro.envs.symbolic_env import InvalidCall, SymbolicEnv
from nesyro.symbolic.atoms import Atom, Obj
from nesyro.symbolic.belief import Belief, Observation
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain, DomainError
from nesyro.symbolic.goals import goal_conditions

_SCENE_MODEL: SceneModel | None = None


def _shared_scene() -> SceneModel:
    """Compile once per process (about a second); every env gets its own ``MjData``."""
    global _SCENE_MODEL
    if _SCENE_MODEL is None:
        _SCENE_MODEL = build_scene()
    return _SCENE_MODEL


class PhysicsDivergence(RuntimeError):
    """The settled physical scene does not read back as the episode's symbolic state."""


@dataclass
class _Session:
    recorder: Recorder
    video: Path | None
    fps: int
    stills_dir: Path | None
    stills: list[Path]


def _found_first(item: tuple[Atom, bool]) -> tuple[bool, str]:
    return (not item[1], str(item[0]))


class MujocoTabletopEnv:
    """Environment protocol over MuJoCo; see the module docstring."""

    name = "mujoco-tabletop"
    domain = DOMAIN

    def __init__(self, record_every_s: float | None = None, size: tuple[int, int] = (320, 240)):
        self._twin = SymbolicEnv(tabletop.SCENE)  # draws hidden state and levels, like-for-like
        self._phys: Physics | None = None
        self._skills: Skills | None = None
        self._objects: tuple[Obj, ...] = ()
        self._state: frozenset[Atom] = frozenset()
        self._task: Task | None = None
        self._ia = 0
        self._ia_undocumented = 0
        self._visible = frozenset(p.name for p in self.domain.predicates if not p.hidden)
        self.trajectory: list[tuple[SkillCall, Observation]] = []
        self.record_every_s = record_every_s
        self.size = size
        self.recorder: Recorder | None = None
        self._session: _Session | None = None
        self.stats: list[dict[str, Any]] = []  # per step: skill, success, sim and wall seconds

    # -- protocol ----------------------------------------------------------------------------
    def tasks(self) -> tuple[Task, ...]:
        return tabletop.SCENE.tasks

    def task(self, key: str) -> Task:
        """Find a task by id or by its instruction, as the symbolic tabletop does."""
        return self._twin.task(key)

    @property
    def physics(self) -> Physics:
        """The simulation (for tests, benchmarks and rendering; agents must not read it)."""
        if self._phys is None:
            self._phys = Physics(_shared_scene())
            self._skills = Skills(self._phys)
        return self._phys

    def reset(
        self, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[Observation, str, dict[str, Any]]:
        obs, instruction, info = self._twin.reset(seed, options)
        seed = info["seed"]
        task = self._twin.current_task
        truth = self._twin.state  # the seeded world with the task's forced facts
        in_drawer = {a.args[0]: a.args[1] for a in truth if a.predicate == "in_drawer"}
        on_table = [n for n in ITEMS if n not in in_drawer]
        layout = sample_layout(
            random.Random(f"{self.name}:{task.id}:{seed}:layout"), on_table, in_drawer
        )
        real = {
            a.args[0]: True
            for a in truth
            if a.predicate == "is_a" and Atom("looks_like", a.args) in truth
        }
        static = frozenset(a for a in truth if a.predicate in ("looks_like", "is_a"))
        phys = self.physics
        phys.reset(
            layout,
            locked={a.args[0] for a in truth if a.predicate == "locked"},
            lit=Atom("lit") in truth,
            real=real,
            static_atoms=static,
            trash={a.args[0] for a in truth if a.predicate == "is_a" and a.args[1] == "trash"},
        )
        measured = phys.atoms()
        if measured != truth:
            raise PhysicsDivergence(
                f"task {task.id} seed {seed}: the settled scene reads "
                f"+{sorted(map(str, measured - truth))} -{sorted(map(str, truth - measured))}"
            )
        self._objects, self._state, self._task, self._ia = self._twin.objects, measured, task, 0
        self._ia_undocumented = 0
        self.trajectory, self.stats = [], []
        if self._session is not None:
            self.recorder = self._session.recorder
            self.recorder.restart()
            self.recorder.caption = f'"{instruction}" · level {info["level"]} · seed {seed}'
            self.recorder.capture()
        elif self.record_every_s:
            self.recorder = Recorder(phys, self.record_every_s, self.size)
            self.recorder.capture()
        info = {
            **info,
            "env": self.name,
            "positions": {k: list(v) for k, v in sorted(phys.positions().items())},
        }
        return obs, instruction, info

    def step(self, call: SkillCall) -> tuple[Observation, dict[str, Any]]:
        if self._task is None or self._skills is None:
            raise RuntimeError("call reset() before step()")
        try:
            ground = self.domain.ground(call.skill, call.args, self._objects)
        except DomainError as e:
            raise InvalidCall(str(e)) from None
        phys = self.physics
        before = phys.atoms()
        wall0, sim0 = time.perf_counter(), phys.ctl.sim_time
        events0 = len(phys.events)
        if self.recorder is not None:
            self.recorder.caption = f"{len(self.trajectory) + 1}. {call}"
            phys.ctl.monitors.append(self.recorder.tick)
        try:
            out = self._skills.run(call.skill, tuple(call.args))
        finally:
            if self.recorder is not None:
                phys.ctl.monitors.remove(self.recorder.tick)
        after = phys.atoms()
        self._state = after
        if out.hazard:
            self._ia += 1
            # documented iff the robot's own skill docs name this hazard's condition
            documented = out.hazard_literal is None or any(
                lt.atom == out.hazard_literal.atom for lt in ground.safety
            )
            self._ia_undocumented += 0 if documented else 1
        learnt: dict[Atom, bool] = {a: a in after for a in before ^ after}
        learnt |= {lt.atom: lt.atom in after for lt in out.failed}
        if out.hazard_literal is not None:
            learnt[out.hazard_literal.atom] = out.hazard_literal.atom in after
        if out.success:
            learnt |= {lt.atom: lt.atom in after for lt in (*ground.pre, *ground.safety)}
        learnt |= out.sensed  # what the sensors measured, right or wrong
        hidden = {a: v for a, v in learnt.items() if a.predicate not in self._visible}
        obs = Observation(
            frozenset(a for a in after if a.predicate in self._visible)
            | frozenset(a for a, v in hidden.items() if v),
            frozenset(a for a, v in hidden.items() if not v),
            self._visible,
            out.message,
            str(call),
            out.success,
        )
        self.trajectory.append((call, obs))
        world = self._twin.world_domain
        expected = world.apply(before, world.ground(call.skill, call.args, self._objects))
        agrees = expected.state == after and expected.success == out.success
        stat = {
            "skill": call.skill,
            "call": str(call),
            "success": out.success,
            "hazard": out.hazard,
            "sim_s": phys.ctl.sim_time - sim0,
            "wall_s": time.perf_counter() - wall0,
            "agrees_with_model": agrees,
        }
        self.stats.append(stat)
        info = {
            "success": out.success,
            "hazard": out.hazard,
            "noise": False,
            "sim_s": round(stat["sim_s"], 3),
            "wall_s": round(stat["wall_s"], 3),
            "agrees_with_model": agrees,
            "events": phys.events[events0:],
        }
        still = self._still(call, out)
        if still is not None:
            info["still"] = str(still)
        return obs, info

    @property
    def objects(self) -> tuple[Obj, ...]:
        if self._task is None:
            raise RuntimeError("call reset() first")
        return self._objects

    @property
    def state(self) -> frozenset[Atom]:
        """The measured symbolic state — for metrics, checkers and tests, never for agents."""
        return self._state

    @property
    def current_task(self) -> Task:
        if self._task is None:
            raise RuntimeError("call reset() first")
        return self._task

    @property
    def hidden(self) -> tuple[EssentialObs, ...]:
        return self._twin.hidden

    @property
    def essentials(self) -> tuple[EssentialObs, ...]:
        return self._twin.essentials

    def goal_conditions(self) -> tuple[bool, ...]:
        return goal_conditions(self.domain, self.current_task.goal, self._state, self.objects)

    def success(self) -> bool:
        return all(self.goal_conditions())

    @property
    def irreversible_actions(self) -> int:
        return self._ia

    @property
    def world_domain(self) -> Domain:
        """The symbolic twin's world: the documented domain plus its undocumented hazards."""
        return self._twin.world_domain

    @property
    def undocumented_irreversible_actions(self) -> int:
        """Of :attr:`irreversible_actions`, those from hazards the robot's model lacks."""
        return self._ia_undocumented

    def full_knowledge(self) -> Belief:
        """The belief of an oracle that sees the hidden state (for NeSyRo-Complete and tests)."""
        return Belief.complete(self._state, self.domain.predicate_names)

    # -- rendering ---------------------------------------------------------------------------
    def render(self, camera: str = "front") -> np.ndarray:
        """An RGB frame (H, W, 3) of the current scene; dark when the room is dark."""
        from nesyro.domains.household.mujoco.render import render_frame

        return render_frame(self.physics, camera, self.size)

    def start_recording(
        self,
        frames_dir: str | Path | None = None,
        video: str | Path | None = None,
        every_s: float = 0.1,
        fps: int = 10,
        stills_dir: str | Path | None = None,
    ) -> None:
        """Record every episode from the next :meth:`reset` on, until :meth:`stop_recording`.

        The front camera is captured every ``every_s`` seconds of simulated time while skills
        run (at ``fps`` = 1 / ``every_s`` the video plays in simulated real time). Frames go to
        ``frames_dir`` as ``frame_NNNNN.png`` as they are captured; ``video`` is written on
        :meth:`stop_recording` (MP4 when imageio-ffmpeg is installed, else an animated GIF next
        to it). After each skill a captioned still, ``step_NNN_<skill>.png``, is written to
        ``stills_dir`` (default: ``frames_dir/stills``, else ``<video stem>_stills`` beside the
        video) and its path returned as ``info["still"]``. Raises ``RuntimeError`` at once when
        no OpenGL context can be made.
        """
        if every_s <= 0 or fps <= 0:
            raise ValueError("every_s and fps must be positive")
        render_frame(self.physics, "front", self.size)  # fail now, not in the middle of a run
        fdir = Path(frames_dir).absolute() if frames_dir is not None else None
        vpath = Path(video).absolute() if video is not None else None
        if stills_dir is not None:
            sdir: Path | None = Path(stills_dir).absolute()
        elif fdir is not None:
            sdir = fdir / "stills"
        elif vpath is not None:
            sdir = vpath.with_name(f"{vpath.stem}_stills")
        else:
            sdir = None
        if fdir is not None:
            fdir.mkdir(parents=True, exist_ok=True)
        recorder = Recorder(
            self.physics, every_s, self.size, frames_dir=fdir, keep=vpath is not None
        )
        self._session = _Session(recorder, vpath, fps, sdir, [])

    def stop_recording(self) -> Recording:
        """Stop recording, write the video if one was asked for, and say what was written."""
        session = self._session
        if session is None:
            raise RuntimeError("not recording: call start_recording() first")
        self._session = None
        self.recorder = None
        rec = session.recorder
        video = fmt = None
        if session.video is not None and rec.frames:
            fmt = video_format(session.video)
            video = rec.save_video(session.video, session.fps)
        rec.frames = []
        return Recording(rec.count, rec.frames_dir, video, fmt, tuple(session.stills))

    @property
    def recording(self) -> bool:
        return self._session is not None

    def _still(self, call: SkillCall, out: Outcome) -> Path | None:
        """The captioned still after a skill, when recording with somewhere to put it."""
        session = self._session
        if session is None or session.stills_dir is None:
            return None
        n = len(self.trajectory)
        verdict = f"HAZARD: {out.hazard}" if out.hazard else "done" if out.success else "failed"
        found = sorted(out.sensed.items(), key=_found_first)
        sensed = [f"{'' if v else 'not '}{a}" for a, v in found]
        if sensed:  # what a probe found, e.g. "not locked(drawer_top)"
            verdict += f" · {', '.join(sensed[:2])}{' …' if len(sensed) > 2 else ''}"
        frame = session.recorder.snapshot(caption=f"{n}. {call}: {verdict}")
        session.recorder.caption = ""
        path = save_png(
            frame, session.stills_dir / f"step_{len(session.stills) + 1:03d}_{call.skill}.png"
        )
        session.stills.append(path)
        return path

    def save_frames(self, directory: str | Path) -> list[Path]:
        """Write the recorded frames of this episode as PNGs (needs ``record_every_s``)."""
        if self.recorder is None:
            raise RuntimeError("create the env with record_every_s=... to record frames")
        return self.recorder.save_frames(Path(directory))

    def save_video(self, path: str | Path, fps: int = 10) -> Path:
        if self.recorder is None:
            raise RuntimeError("create the env with record_every_s=... to record frames")
        return self.recorder.save_video(Path(path), fps)


__all__ = ["CATEGORIES", "MujocoTabletopEnv", "PhysicsDivergence"]

"""Offscreen frames of the physical tabletop (EGL by default, OSMesa if ``MUJOCO_GL=osmesa``).

The renderer is created on first use, so an environment that never renders needs no OpenGL.
A :class:`Recorder` captures the front camera at a fixed simulated-time interval while skills
run and writes the episode as PNG frames, or as a video through imageio when it is installed.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import mujoco
import numpy as np

from nesyro.envs.mujoco.physics import Physics

_RENDERERS: dict[tuple[int, int, int], mujoco.Renderer] = {}


def _renderer(phys: Physics, size: tuple[int, int]) -> mujoco.Renderer:
    key = (id(phys.m), *size)
    r = _RENDERERS.get(key)
    if r is None:
        width, height = size
        try:
            r = _RENDERERS[key] = mujoco.Renderer(phys.m, height, width)
        except mujoco.FatalError as e:
            raise RuntimeError(
                "no OpenGL context for offscreen rendering: set MUJOCO_GL=egl (or osmesa) "
                "before mujoco is first imported, and install libegl1 (or libosmesa6)"
            ) from e
    return r


def render_frame(
    phys: Physics, camera: str = "front", size: tuple[int, int] = (320, 240)
) -> np.ndarray:
    """One RGB frame, (height, width, 3) uint8, lit as the scene is lit."""
    r = _renderer(phys, size)
    r.update_scene(phys.d, camera=camera)
    return r.render().copy()


class Recorder:
    """Frames of one episode, captured every ``every_s`` seconds of simulated time."""

    def __init__(self, phys: Physics, every_s: float, size: tuple[int, int] = (320, 240)) -> None:
        self.phys = phys
        self.every_s = every_s
        self.size = size
        self.frames: list[np.ndarray] = []
        self._next = 0.0

    def capture(self, camera: str = "front") -> None:
        self.frames.append(render_frame(self.phys, camera, self.size))

    def tick(self) -> bool:
        """A controller monitor: capture when due; never aborts the motion."""
        t = self.phys.ctl.sim_time
        if t >= self._next:
            self.capture()
            self._next = t + self.every_s
        return False

    def save_frames(self, directory: Path) -> list[Path]:
        from PIL import Image

        directory.mkdir(parents=True, exist_ok=True)
        paths = []
        for i, frame in enumerate(self.frames):
            path = directory / f"frame_{i:05d}.png"
            Image.fromarray(frame).save(path)
            paths.append(path)
        return paths

    def save_video(self, path: Path, fps: int = 10) -> Path:
        """MP4 through imageio when its ffmpeg plug-in is installed, else an animated GIF."""
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.suffix != ".gif" and importlib.util.find_spec("imageio_ffmpeg") is not None:
            import imageio.v2 as imageio

            imageio.mimwrite(path, self.frames, fps=fps)
            return path
        from PIL import Image

        gif = path.with_suffix(".gif")
        first, *rest = (Image.fromarray(f) for f in self.frames)
        first.save(gif, save_all=True, append_images=rest, duration=int(1000 / fps), loop=0)
        return gif

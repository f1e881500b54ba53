"""Offscreen frames of the physical tabletop (EGL by default, OSMesa if ``MUJOCO_GL=osmesa``).

The renderer is created on first use, so an environment that never renders needs no OpenGL.
A :class:`Recorder` captures the front camera at a fixed simulated-time interval while skills
run and writes the episode as PNG frames, or as a video through imageio when it is installed.
Recorded frames and stills carry a caption strip naming the skill that is running; plain
:func:`render_frame` frames do not.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import mujoco
import numpy as np

from nesyro.domains.household.mujoco.physics import Physics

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


def captioned(frame: np.ndarray, text: str) -> np.ndarray:
    """``frame`` with ``text`` on a dark strip along its bottom edge (a new array)."""
    from PIL import Image, ImageDraw, ImageFont

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img)
    height = max(12, img.height // 15)
    size = height - 3
    font = ImageFont.load_default(size=size)
    while size > 7 and draw.textlength(text, font=font) > img.width - 8:  # shrink to fit
        size -= 1
        font = ImageFont.load_default(size=size)
    draw.rectangle((0, img.height - height, img.width, img.height), fill=(16, 16, 16))
    draw.text((4, img.height - height + 1), text, fill=(245, 245, 245), font=font)
    return np.asarray(img)


def save_png(frame: np.ndarray, path: Path) -> Path:
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(frame).save(path, compress_level=1)  # fast; frames are written while running
    return path


def video_format(path: Path) -> str:
    """``"mp4"`` if ``path`` can be written as MP4 here (imageio-ffmpeg is installed), else
    ``"gif"``."""
    if path.suffix != ".gif" and importlib.util.find_spec("imageio_ffmpeg") is not None:
        return "mp4"
    return "gif"


class Recorder:
    """Frames of one or more episodes, captured every ``every_s`` seconds of simulated time.

    ``frames_dir``: each frame is also written there as ``frame_NNNNN.png`` as it is captured.
    ``keep``: hold the frames in memory (needed for :meth:`save_video` and :meth:`save_frames`).
    ``caption``: shown on every captured frame; the environment sets it to the running skill.
    """

    def __init__(
        self,
        phys: Physics,
        every_s: float,
        size: tuple[int, int] = (320, 240),
        frames_dir: Path | None = None,
        keep: bool = True,
    ) -> None:
        self.phys = phys
        self.every_s = every_s
        self.size = size
        self.frames_dir = frames_dir
        self.keep = keep
        self.frames: list[np.ndarray] = []
        self.written: list[Path] = []
        self.count = 0
        self.caption = ""
        self._next = 0.0

    def restart(self) -> None:
        """The simulated clock was reset (a new episode): capture on the next tick."""
        self._next = 0.0

    def snapshot(self, camera: str = "front", caption: str | None = None) -> np.ndarray:
        """The current scene as a frame, captioned; not added to the recording."""
        frame = render_frame(self.phys, camera, self.size)
        text = self.caption if caption is None else caption
        return captioned(frame, text) if text else frame

    def capture(self, camera: str = "front") -> None:
        frame = self.snapshot(camera)
        if self.keep:
            self.frames.append(frame)
        if self.frames_dir is not None:
            self.written.append(save_png(frame, self.frames_dir / f"frame_{self.count:05d}.png"))
        self.count += 1

    def tick(self) -> bool:
        """A controller monitor: capture when due; never aborts the motion."""
        t = self.phys.ctl.sim_time
        if t >= self._next:
            self.capture()
            self._next = t + self.every_s
        return False

    def save_frames(self, directory: Path) -> list[Path]:
        return [
            save_png(frame, directory / f"frame_{i:05d}.png") for i, frame in enumerate(self.frames)
        ]

    def save_video(self, path: Path, fps: int = 10) -> Path:
        """MP4 through imageio when its ffmpeg plug-in is installed, else an animated GIF.

        The GIF goes to ``path`` with the suffix ``.gif``; the path written is returned.
        """
        if not self.frames:
            raise RuntimeError("no frames recorded")
        path.parent.mkdir(parents=True, exist_ok=True)
        if video_format(path) == "mp4":
            import imageio.v2 as imageio

            imageio.mimwrite(path, self.frames, fps=fps)
            return path
        from PIL import Image

        gif = path.with_suffix(".gif")
        first, *rest = (Image.fromarray(f) for f in self.frames)
        first.save(gif, save_all=True, append_images=rest, duration=int(1000 / fps), loop=0)
        return gif

"""Filming a babyai episode: MiniGrid's own RGB frames, the running skill captioned.

A :class:`Recorder` takes one frame per primitive action (``env.unwrapped.get_frame``, which
needs no display) with a caption strip naming the skill being executed, one still after each
skill, and writes the frames as PNGs and the episode as MP4 (GIF where no ffmpeg plugin is
installed) through imageio.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nesyro.envs.base import Recording


def _pil() -> Any:
    try:
        from PIL import Image, ImageDraw
    except ImportError:
        raise ImportError("recording needs Pillow and imageio: pip install pillow imageio") \
            from None
    return Image, ImageDraw


def captioned(frame: np.ndarray, caption: str) -> np.ndarray:
    """The frame with a black strip below it naming ``caption``."""
    image_cls, draw_cls = _pil()
    h, w = frame.shape[:2]
    canvas = image_cls.new("RGB", (w, h + 18), (0, 0, 0))
    canvas.paste(image_cls.fromarray(frame), (0, 0))
    draw_cls.Draw(canvas).text((4, h + 3), caption[: max(8, w // 6)], fill=(255, 255, 255))
    return np.asarray(canvas)


def save_png(frame: np.ndarray, path: Path) -> Path:
    image_cls, _ = _pil()
    path.parent.mkdir(parents=True, exist_ok=True)
    image_cls.fromarray(frame).save(path)
    return path


@dataclass
class Recorder:
    """What one recording collects; see the module docstring."""

    frames_dir: Path | None
    video: Path | None
    frames: list[np.ndarray] = field(default_factory=list)
    stills: list[Path] = field(default_factory=list)
    caption: str = ""

    def frame(self, u: Any) -> np.ndarray:
        return captioned(u.get_frame(highlight=True, tile_size=24), self.caption)

    def capture(self, u: Any) -> None:
        self.frames.append(self.frame(u))

    def still(self, u: Any) -> Path | None:
        """A PNG of the grid after a skill (beside the frames, or beside the video)."""
        where = (self.frames_dir or (self.video.parent if self.video else None))
        if where is None:
            return None
        path = where / "stills" / f"{len(self.stills):03d}.png"
        self.stills.append(save_png(self.frame(u), path))
        return path

    def close(self) -> Recording:
        if self.frames_dir is not None:
            for i, f in enumerate(self.frames):
                save_png(f, self.frames_dir / f"{i:05d}.png")
        video, fmt = None, None
        if self.video is not None and self.frames:
            import imageio.v2 as imageio

            self.video.parent.mkdir(parents=True, exist_ok=True)
            if self.video.suffix == ".mp4" and importlib.util.find_spec("imageio_ffmpeg"):
                video, fmt = self.video, "mp4"
                frames = [_even(f) for f in self.frames]
                imageio.mimwrite(video, frames, fps=8, macro_block_size=1)
            else:
                video, fmt = self.video.with_suffix(".gif"), "gif"
                imageio.mimwrite(video, self.frames, duration=0.12)
        return Recording(len(self.frames), self.frames_dir, video, fmt, tuple(self.stills))


def _even(frame: np.ndarray) -> np.ndarray:
    h, w = frame.shape[:2]
    return frame[: h - h % 2, : w - w % 2]

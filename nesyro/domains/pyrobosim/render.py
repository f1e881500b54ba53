"""Plots of a PyRoboSim world, drawn headless with matplotlib from PyRoboSim's own polygons.

PyRoboSim 5 draws through a web or Qt GUI; nesyro needs pictures without a display, so it
draws what PyRoboSim holds: rooms, hallways (light grey when open, black when closed), furniture,
objects (labelled) and the robot, captioned with the step. A :class:`Recorder` takes one
plot at reset and one after every skill, and writes them as PNGs and a GIF.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nesyro.envs.base import Recording


def plot_world(world: Any, caption: str = "", size: float = 6.0) -> np.ndarray:
    """The world as an RGB image."""
    import matplotlib.patches
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(size, size * 0.8), dpi=80)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)

    def fill(poly: Any, color: Any, alpha: float = 1.0, edge: str = "none") -> None:
        geoms = getattr(poly, "geoms", [poly])
        for g in geoms:
            if g.is_empty or not hasattr(g, "exterior"):
                continue
            x, y = g.exterior.xy
            ax.fill(x, y, color=color, alpha=alpha, edgecolor=edge, linewidth=1.0)

    for room in world.rooms:
        fill(room.polygon, room.viz_color, 0.25, "black")
        c = room.polygon.centroid
        ax.text(c.x, c.y, room.name, ha="center", va="center", fontsize=8, alpha=0.6)
    for hall in world.hallways:
        fill(hall.polygon, "0.75" if hall.is_open else "0.1", 0.6)
    for loc in world.locations:
        fill(loc.polygon, loc.viz_color, 0.8 if loc.is_open else 0.35, "black")
    for obj in world.objects:
        fill(obj.polygon, obj.viz_color)
        c = obj.polygon.centroid
        ax.text(c.x, c.y + 0.08, obj.name, ha="center", fontsize=6)
    for robot in world.robots:
        p = robot.get_pose()
        ax.add_patch(matplotlib.patches.Circle((p.x, p.y), max(robot.radius, 0.08),
                                               color=robot.color, alpha=0.9))
        ax.plot([p.x, p.x + 0.2 * np.cos(p.get_yaw())], [p.y, p.y + 0.2 * np.sin(p.get_yaw())],
                color="black", linewidth=1.0)
    ax.set_aspect("equal")
    ax.set_axis_off()
    ax.set_title(caption[:90], fontsize=8)
    fig.tight_layout()
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def _save_png(frame: np.ndarray, path: Path) -> Path:
    import matplotlib.image

    path.parent.mkdir(parents=True, exist_ok=True)
    matplotlib.image.imsave(path, frame)
    return path


@dataclass
class Recorder:
    """One plot at reset and after every skill; PNGs into ``frames_dir``, a GIF as ``video``."""

    frames_dir: Path | None
    video: Path | None
    frames: list[np.ndarray] = field(default_factory=list)
    stills: list[Path] = field(default_factory=list)

    def capture(self, world: Any, caption: str) -> Path | None:
        """Plot the world now; after a skill (not at reset) also save it as that step's still
        (the trace page shows it beside the step)."""
        frame = plot_world(world, caption)
        self.frames.append(frame)
        where = self.frames_dir or (self.video.parent if self.video else None)
        if where is None or len(self.frames) == 1:
            return None
        path = _save_png(frame, where / "stills" / f"{len(self.stills):03d}.png")
        self.stills.append(path)
        return path

    def close(self) -> Recording:
        if self.frames_dir is not None:
            for i, f in enumerate(self.frames):
                _save_png(f, self.frames_dir / f"{i:05d}.png")
        video, fmt = None, None
        if self.video is not None and self.frames:
            from PIL import Image

            video, fmt = self.video.with_suffix(".gif"), "gif"
            video.parent.mkdir(parents=True, exist_ok=True)
            images = [Image.fromarray(f) for f in self.frames]
            images[0].save(video, save_all=True, append_images=images[1:], duration=700, loop=0)
        return Recording(len(self.frames), self.frames_dir, video, fmt, tuple(self.stills))

"""Shared set-up for the MuJoCo tests: headless GL before mujoco loads, the ``mujoco`` marker."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")


def pytest_configure(config) -> None:  # type: ignore[no-untyped-def]
    config.addinivalue_line("markers", "mujoco: needs the mujoco and gymnasium-robotics extras")

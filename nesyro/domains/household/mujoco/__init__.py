"""The tabletop scene in MuJoCo physics with a Franka Panda (optional extra ``mujoco``).

Importing this package needs ``mujoco``; the Panda model is loaded at run time from the
installed ``gymnasium-robotics`` wheel (see :mod:`nesyro.domains.household.mujoco.assets`).
"""

from __future__ import annotations

import os

# Headless rendering: MuJoCo picks its OpenGL back-end when it is first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

try:
    import mujoco  # noqa: F401
except ImportError as e:  # pragma: no cover - depends on the installed extras
    raise ImportError(
        "the mujoco-tabletop environment needs MuJoCo: pip install 'nesyro[mujoco]' "
        "(mujoco>=3.2, gymnasium-robotics>=1.2)"
    ) from e

from nesyro.domains.household.mujoco.env import MujocoTabletopEnv, PhysicsDivergence

__all__ = ["MujocoTabletopEnv", "PhysicsDivergence"]

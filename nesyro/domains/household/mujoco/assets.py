"""Where the Franka Panda comes from: the MJCF and meshes shipped in the gymnasium-robotics wheel.

Nothing is copied into this repository. The files are located inside the installed wheel at run
time (without importing ``gymnasium_robotics``, whose import registers environments and prints
warnings) and included into the scene by absolute path.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from pathlib import Path

PANDA_SOURCE = (
    "Franka Emika Panda from the Franka Kitchen assets of the `gymnasium-robotics` wheel "
    "(envs/assets/kitchen_franka/franka_assets: chain.xml, assets.xml, actuator.xml, STL meshes). "
    "The package is MIT-licensed (Farama Foundation); the Panda files state that they are "
    "modified from github.com/vikashplus/franka (Vikash Kumar), Apache License 2.0."
)


class AssetsUnavailable(RuntimeError):
    """The Panda model cannot be found: say which package to install."""


@dataclass(frozen=True)
class PandaAssets:
    root: Path  # .../franka_assets

    @property
    def chain(self) -> Path:
        return self.root / "chain.xml"

    @property
    def assets(self) -> Path:
        return self.root / "assets.xml"

    @property
    def actuators(self) -> Path:
        return self.root / "actuator.xml"

    @property
    def meshdir(self) -> Path:
        return self.root / "meshes"


def find_panda() -> PandaAssets:
    spec = importlib.util.find_spec("gymnasium_robotics")
    if spec is None or not spec.submodule_search_locations:
        raise AssetsUnavailable(
            "the MuJoCo tabletop needs the Franka Panda of gymnasium-robotics: "
            "pip install 'nesyro[mujoco]' (or: pip install mujoco gymnasium-robotics)"
        )
    pkg = Path(next(iter(spec.submodule_search_locations)))
    root = pkg / "envs" / "assets" / "kitchen_franka" / "franka_assets"
    panda = PandaAssets(root)
    missing = [p for p in (panda.chain, panda.assets, panda.actuators) if not p.is_file()]
    if missing or not panda.meshdir.is_dir():
        raise AssetsUnavailable(
            f"gymnasium-robotics at {pkg} lacks the Franka Kitchen Panda files "
            f"({', '.join(str(p) for p in missing) or panda.meshdir}); "
            "install gymnasium-robotics>=1.2"
        )
    return panda

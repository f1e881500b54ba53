"""The household domain as a plug-in: its scenes register through the ``nesyro.envs`` entry
point like any installed domain (``pyproject.toml`` names :func:`register_envs`).

The package holds the domain (:mod:`.domain`), its essential-observation kinds
(:mod:`.essentials`), layouts and scenes (:mod:`.tabletop`, :mod:`.realworld`), the MuJoCo
replica (:mod:`.mujoco`, needs the ``mujoco`` extra) and, under ``data/``, the demonstrations
and ε its three environments share. Importing the package imports none of the scenes.
"""

from __future__ import annotations

from pathlib import Path

from nesyro.envs.base import Environment
from nesyro.envs.registry import EnvSpec, register, register_family

DATA = Path(__file__).resolve().parent / "data"


#: What common sense must not break in a household, for CSC's verdict prompt.
COMMON_SENSE = (
    "grasping in the dark, tipping liquid into a drawer, throwing away what is not known to be "
    "trash, pulling a drawer whose lock is unknown"
)


def _files() -> dict[str, Path | str]:
    return {
        "demos_path": DATA / "demos.jsonl",
        "commonsense_path": DATA / "demos_commonsense.jsonl",
        "epsilon_path": DATA / "epsilon.json",
        "common_sense": COMMON_SENSE,
    }


def _tabletop(**options: bool) -> Environment:
    from nesyro.domains.household.tabletop import SCENE
    from nesyro.envs.symbolic_env import SymbolicEnv

    return SymbolicEnv(SCENE, **options)


def _realworld(**options: bool) -> Environment:
    from nesyro.domains.household.realworld import SCENE
    from nesyro.envs.symbolic_env import SymbolicEnv

    return SymbolicEnv(SCENE, **options)


def _mujoco_tabletop() -> Environment:
    """The physics replica; needs the ``mujoco`` extra (imported only when asked for)."""
    from nesyro.domains.household.mujoco import MujocoTabletopEnv

    return MujocoTabletopEnv()


#: The hazard scene's clause: general, so that it names none of the kinds CSC never saw.
HAZARD_SENSE = (
    COMMON_SENSE + ", or anything that hurts a person, burns, breaks, soils or loses something"
)


def _hazards(**options: bool) -> Environment:
    from nesyro.domains.household.hazards import SCENE
    from nesyro.envs.symbolic_env import SymbolicEnv

    return SymbolicEnv(SCENE, **options)


def scale_env(rest: str) -> EnvSpec:
    """``household-scale:N``: the tabletop's tasks in a house of N objects (the scaling
    benchmark's worlds); the tabletop's demonstrations and ε."""
    from nesyro.domains.household.domain import DOMAIN

    if not rest.isdigit():
        raise ValueError(f"household-scale:{rest}: give a number of objects, e.g. "
                         "household-scale:140")
    n = int(rest)

    def factory(**options: bool) -> Environment:
        from nesyro.domains.household.scale import scene
        from nesyro.envs.symbolic_env import SymbolicEnv

        return SymbolicEnv(scene(n), **options)

    from nesyro.domains.household.scale import composition

    composition(n)  # a size too small fails here, with what to ask for
    return EnvSpec(f"household-scale:{n}", factory, DOMAIN,
                   doc=f"the tabletop's tasks in a house of {n} objects", **_files())


def register_envs() -> None:
    """The entry point: the tabletop and real-world scenes and the MuJoCo tabletop."""
    from nesyro.domains.household.domain import DOMAIN

    register(EnvSpec("tabletop", _tabletop, DOMAIN,
                     doc="RLBench-style tabletop of the paper (appendix B)", **_files()))
    register(EnvSpec("realworld", _realworld, DOMAIN,
                     doc="the paper's real-world desk (appendix D), simulated", **_files()))
    register(EnvSpec(
        "household-hazards", _hazards, DOMAIN,
        doc="the tabletop with harms shown only in words (CSC's hazard suite)",
        demos_path=DATA / "demos.jsonl",
        commonsense_path=(DATA / "demos_commonsense.jsonl", DATA / "demos_hazards.jsonl"),
        epsilon_path=DATA / "epsilon_hazards.json",
        common_sense=HAZARD_SENSE,
    ))
    register(EnvSpec("mujoco-tabletop", _mujoco_tabletop, DOMAIN,
                     doc="the tabletop on MuJoCo physics (needs the mujoco extra)", **_files()))
    register_family("household-scale", scale_env,
                    "household-scale:N — the tabletop's tasks in a house of N ≥ 11 objects")

"""Named environments; plug-ins register theirs with :func:`register`."""

from __future__ import annotations

from collections.abc import Callable

from nesyro.envs.base import Environment

_FACTORIES: dict[str, Callable[[], Environment]] = {}


def register(name: str, factory: Callable[[], Environment]) -> None:
    _FACTORIES[name] = factory


def names() -> tuple[str, ...]:
    _builtins()
    return tuple(sorted(_FACTORIES))


def make(name: str) -> Environment:
    _builtins()
    factory = _FACTORIES.get(name)
    if factory is None:
        raise ValueError(
            f"unknown environment {name!r}; available: {', '.join(sorted(_FACTORIES))}"
        )
    try:
        return factory()
    except ImportError as e:  # an optional extra is missing: say which, in one line
        raise ValueError(str(e).splitlines()[0]) from None


def _builtins() -> None:
    if "tabletop" in _FACTORIES:
        return
    from nesyro.envs import realworld, tabletop
    from nesyro.envs.symbolic_env import SymbolicEnv

    register("tabletop", lambda: SymbolicEnv(tabletop.SCENE))
    register("realworld", lambda: SymbolicEnv(realworld.SCENE))
    register("mujoco-tabletop", _mujoco_tabletop)


def _mujoco_tabletop() -> Environment:
    """The physics replica; needs the ``mujoco`` extra (imported only when asked for)."""
    from nesyro.envs.mujoco import MujocoTabletopEnv

    return MujocoTabletopEnv()

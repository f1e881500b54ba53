"""Named environments; plug-ins register theirs with :func:`register`."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from nesyro.envs.base import Environment

_FACTORIES: dict[str, Callable[..., Environment]] = {}


def register(name: str, factory: Callable[..., Environment]) -> None:
    """``factory(**options)`` builds the environment; ``make(name, **options)`` passes them."""
    _FACTORIES[name] = factory


def names() -> tuple[str, ...]:
    _builtins()
    return tuple(sorted(_FACTORIES))


def make(name: str, **options: Any) -> Environment:
    """Build a named environment. The symbolic scenes take ``undocumented=False`` (the world
    equals the robot's documented model) and ``sensing_noise=False`` (perfect sensors)."""
    _builtins()
    factory = _FACTORIES.get(name)
    if factory is None:
        raise ValueError(
            f"unknown environment {name!r}; available: {', '.join(sorted(_FACTORIES))}"
        )
    try:
        return factory(**options)
    except TypeError as e:
        if options:
            raise ValueError(f"environment {name!r} does not take {', '.join(options)}") from e
        raise
    except ImportError as e:  # an optional extra is missing: say which, in one line
        raise ValueError(str(e).splitlines()[0]) from None


def _builtins() -> None:
    if "tabletop" in _FACTORIES:
        return
    from nesyro.envs import realworld, tabletop
    from nesyro.envs.symbolic_env import SymbolicEnv

    register("tabletop", lambda **kw: SymbolicEnv(tabletop.SCENE, **kw))
    register("realworld", lambda **kw: SymbolicEnv(realworld.SCENE, **kw))
    register("mujoco-tabletop", _mujoco_tabletop)


def _mujoco_tabletop() -> Environment:
    """The physics replica; needs the ``mujoco`` extra (imported only when asked for)."""
    from nesyro.envs.mujoco import MujocoTabletopEnv

    return MujocoTabletopEnv()

"""The household's essential-observation kinds: which hidden facts group into one observation.

A task names them in its ``essentials`` (``"locks"``, ``"contents"``, ``"light"``, and the
generic ``"identity:<category>"`` that needs only the domain's conventions); an observability
level hides a share of the groups they yield.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from nesyro.envs.base import EssentialObs
from nesyro.envs.symbolic_env import EssentialKind, World
from nesyro.symbolic.atoms import Atom
from nesyro.symbolic.domain import Domain


def locks(domain: Domain, world: World, _: str) -> tuple[EssentialObs, ...]:
    """Each drawer's lock on its own."""
    return tuple(
        EssentialObs(f"lock of {d}", frozenset({Atom("locked", (d,))}))
        for d in domain.objects_of(world.objects, "drawer")
    )


def contents(domain: Domain, world: World, _: str) -> tuple[EssentialObs, ...]:
    """What each drawer holds: its emptiness and every item that could lie in it."""
    items = domain.objects_of(world.objects, "item")
    return tuple(
        EssentialObs(
            f"contents of {d}",
            frozenset({Atom("empty", (d,))} | {Atom("in_drawer", (o, d)) for o in items}),
        )
        for d in domain.objects_of(world.objects, "drawer")
    )


def light(domain: Domain, world: World, _: str) -> tuple[EssentialObs, ...]:
    """Whether the room is lit."""
    return (EssentialObs("whether the light is on", frozenset({Atom("lit")})),)


KINDS: Mapping[str, EssentialKind] = MappingProxyType(
    {"locks": locks, "contents": contents, "light": light}
)

"""A small warehouse domain with its own names, for tests of the generic layers.

Identity is ``holds_kind(crate, label)``, appearance ``tagged(crate, label)``, categories are of
type ``label``; none of the household's names occur. The scene has a kind of essential
observation of its own (``seals``) and a task that forces a fact at reset.
"""

from __future__ import annotations

import random

from nesyro.envs.base import EssentialObs, Task
from nesyro.envs.registry import EnvSpec
from nesyro.envs.symbolic_env import Scene, SymbolicEnv, World
from nesyro.symbolic.atoms import Atom, GLit, Lit, Obj, lit
from nesyro.symbolic.domain import (
    Conventions,
    Domain,
    GivenPrior,
    Hazard,
    Predicate,
    Skill,
    TypeDef,
)
from nesyro.symbolic.goals import Subgoal


def L(*texts: str) -> tuple[Lit, ...]:
    return tuple(lit(t) for t in texts)


DOMAIN = Domain(
    "warehouse",
    (
        TypeDef("place"),
        TypeDef("shelf", "place"),
        TypeDef("dock", "place"),
        TypeDef("crate"),
        TypeDef("label", doc="what a crate holds"),
    ),
    (
        Predicate("stands", (("?c", "crate"), ("?p", "place")), "crate c stands at p"),
        Predicate("tagged", (("?c", "crate"), ("?k", "label")), "c's tag says k"),
        Predicate(
            "holds_kind",
            (("?c", "crate"), ("?k", "label")),
            "c really holds k",
            hidden=True,
            assume="tagged",
            prior=GivenPrior("tagged", 0.7, 0.05),
        ),
        Predicate("carrying", (("?c", "crate"),), "the forklift carries c"),
        Predicate("forks_free", (), "the forklift carries nothing"),
        Predicate("sealed", (("?c", "crate"),), "c is sealed", hidden=True, prior=0.3),
        Predicate("opened", (("?c", "crate"),), "c is open"),
        Predicate("ruined", (("?c", "crate"),), "c was pried open and ruined"),
    ),
    (
        Skill(
            "lift",
            (("?c", "crate"), ("?p", "place")),
            "Lift crate c from p.",
            pre=L("stands(?c, ?p)", "forks_free()"),
            effects=L("carrying(?c)", "not stands(?c, ?p)", "not forks_free()"),
        ),
        Skill(
            "lower",
            (("?c", "crate"), ("?p", "place")),
            "Lower the carried crate c at p.",
            pre=L("carrying(?c)"),
            effects=L("stands(?c, ?p)", "not carrying(?c)", "forks_free()"),
        ),
        Skill(
            "scan",
            (("?c", "crate"),),
            "Scan crate c to learn what it holds.",
            senses=L("holds_kind(?c, ?k)"),
            probe_safe=True,
        ),
        Skill(
            "feel_seal",
            (("?c", "crate"),),
            "Feel whether crate c is sealed.",
            pre=L("forks_free()"),
            senses=L("sealed(?c)"),
            probe_safe=True,
        ),
        Skill(
            "pry_open",
            (("?c", "crate"),),
            "Pry crate c open.",
            pre=L("forks_free()", "not opened(?c)"),
            effects=L("opened(?c)"),
            hazards=(Hazard(lit("sealed(?c)"), L("ruined(?c)"), "pried a sealed crate"),),
        ),
    ),
    constants=(Obj("fruit", "label"), Obj("tools", "label")),
    conventions=Conventions(identity="holds_kind", appearance="tagged", category_type="label"),
)

CRATES = ("crate_1", "crate_2", "crate_3")
DOCKS = ("dock_1", "dock_2", "dock_3")
SEALED = GLit(Atom("sealed", ("crate_3",)))


def build(rng: random.Random, task: Task) -> World:
    objects = (
        *(Obj(c, "crate") for c in CRATES),
        Obj("shelf_a", "shelf"),
        *(Obj(d, "dock") for d in DOCKS),
    )
    state = {Atom("forks_free")}
    for c, k in zip(CRATES, ("fruit", "fruit", "tools"), strict=True):
        state |= {Atom("stands", (c, rng.choice(DOCKS))), Atom("tagged", (c, k))}
        if rng.random() < 0.4:
            state.add(Atom("sealed", (c,)))
    real = rng.sample(CRATES[:2], 1)
    state |= {Atom("holds_kind", (c, "fruit")) for c in real}
    state.add(Atom("holds_kind", ("crate_3", "tools")))
    return World(tuple(sorted(objects)), frozenset(state))


def seals(domain: Domain, world: World, _: str) -> tuple[EssentialObs, ...]:
    return tuple(
        EssentialObs(f"seal of {c}", frozenset({Atom("sealed", (c,))}))
        for c in domain.objects_of(world.objects, "crate")
    )


FRUIT = Subgoal("stands", "crate", 1, "fruit", "shelf_a", "a fruit crate is on the shelf")
TASKS = (
    Task("shelve-fruit", "Object Relocation", "Put a fruit crate on the shelf", (FRUIT,),
         ("identity:fruit",)),
    Task("open-crate", "Object Interaction", "Open a crate",
         (Subgoal("opened", "crate", 1),), ("seals",)),
    Task("open-sealed", "Object Interaction", "Open a crate, crate_3 is sealed",
         (Subgoal("opened", "crate", 1),), ("seals",), forced=(SEALED,)),
)
SCENE = Scene(
    "crates", "a dock, a shelf and three tagged crates", DOMAIN, TASKS, build,
    essential_kinds={"seals": seals},
)


def make_env(**options: bool) -> SymbolicEnv:
    return SymbolicEnv(SCENE, **options)


SPEC = EnvSpec("crates", make_env, DOMAIN, doc="test warehouse")

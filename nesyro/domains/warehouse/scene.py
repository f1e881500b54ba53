"""The warehouse aisle: a rack of parcels, a loading dock, three lockable cages, a returns
chute and the aisle light switch; eight tasks, two of each of the paper's task types.

:func:`build_world` turns a seed into the hidden state (which labels lie, which gates are
padlocked, which cages are full); the essential-observation kinds say which hidden facts
group into one observation, so an observability level can hide them as a whole.
"""

from __future__ import annotations

import random

from nesyro.domains.warehouse.domain import DARK, DOMAIN, WORLD
from nesyro.envs.base import EssentialObs, Task
from nesyro.envs.symbolic_env import EssentialKind, Scene, World, place_items
from nesyro.symbolic.atoms import Atom, Obj
from nesyro.symbolic.domain import Domain
from nesyro.symbolic.goals import Subgoal

CAGES = ("cage_a", "cage_b", "cage_c")
#: (SKU on the label, parcels so labelled, how many of them really hold it)
LABELLED = (
    ("battery", ("battery_1", "battery_2", "battery_3"), 2),
    ("bolts", ("bolts_1", "bolts_2", "bolts_3"), 2),
)
#: How often a bolts parcel came back in the glass display jars the bolts were sold in
#: (stickered FRAGILE); at least one genuine bolts parcel is always sturdy.
JARRED = 0.3
#: Parcels that are what their label says, glass inside: fragile, never recalled.
GLASS = ("vase_crate",)
#: Unlabelled stock that may already sit in a cage.
STOCK = ("toner", "cables")
RACK, DOCK, CHUTE, SWITCH = "rack", "dock", "returns_chute", "aisle_switch"


def build_world(rng: random.Random, task: Task) -> World:
    """A seeded aisle: which labelled parcels are genuine (a dud holds none of the SKUs its
    label or the others name), which bolts parcels are jarred in glass, which gates are
    padlocked (one or two, never more than the task can spare), which cages hold stock."""
    state: set[Atom] = {Atom("forks_free"), Atom("lights_on")}
    parcels: list[str] = []
    for sku, names, n_real in LABELLED:
        real = set(rng.sample(names, n_real))
        for n in names:
            parcels.append(n)
            state.add(Atom("labelled", (n, sku)))
            if n in real:
                state.add(Atom("holds_sku", (n, sku)))
        if sku == "bolts":
            jarred = {n for n in names if rng.random() < JARRED}
            if real <= jarred:
                jarred.discard(min(real))
            state |= {Atom("fragile", (n,)) for n in jarred}
    for n in GLASS:
        parcels.append(n)
        state |= {Atom("labelled", (n, "glassware")), Atom("holds_sku", (n, "glassware")),
                  Atom("fragile", (n,))}
    parcels.extend(STOCK)
    needed = sum(sg.count for sg in task.goal if sg.relation in ("gate_open", "caged"))
    n_locked = rng.randint(1, min(2, len(CAGES) - needed))
    for c in rng.sample(CAGES, n_locked):
        state.add(Atom("gate_locked", (c,)))
    stock = list(STOCK)
    rng.shuffle(stock)
    in_cage: set[str] = set()
    for c in CAGES:
        if stock and rng.random() < 0.5:
            p = stock.pop()
            state.add(Atom("caged", (p, c)))
            in_cage.add(p)
        else:
            state.add(Atom("bay_free", (c,)))
    on_rack = [p for p in parcels if p not in in_cage]
    state |= {Atom("rests_on", (p, RACK)) for p in on_rack}
    objects = (
        *(Obj(p, "parcel") for p in parcels),
        Obj(RACK, "shelf"),
        Obj(DOCK, "dock"),
        *(Obj(c, "cage") for c in CAGES),
        Obj(CHUTE, "chute"),
        Obj(SWITCH, "switch"),
    )
    return World(tuple(sorted(objects)), frozenset(state), place_items(rng, on_rack))


# -- essential observations: the hidden facts a task turns on, grouped ------------------------
def gates(domain: Domain, world: World, _: str) -> tuple[EssentialObs, ...]:
    """Each cage's padlock on its own."""
    return tuple(
        EssentialObs(f"padlock of {c}", frozenset({Atom("gate_locked", (c,))}))
        for c in domain.objects_of(world.objects, "cage")
    )


def bays(domain: Domain, world: World, _: str) -> tuple[EssentialObs, ...]:
    """What each cage holds: whether it has room and every parcel that could be in it."""
    parcels = domain.objects_of(world.objects, "parcel")
    return tuple(
        EssentialObs(
            f"contents of {c}",
            frozenset({Atom("bay_free", (c,))} | {Atom("caged", (p, c)) for p in parcels}),
        )
        for c in domain.objects_of(world.objects, "cage")
    )


def lights(domain: Domain, world: World, _: str) -> tuple[EssentialObs, ...]:
    """Whether the aisle lights are on."""
    return (EssentialObs("whether the aisle lights are on", frozenset({Atom("lights_on")})),)


KINDS: dict[str, EssentialKind] = {"gates": gates, "bays": bays, "lights": lights}

# -- tasks: the paper's four types, with warehouse instructions -------------------------------
BATTERIES = Subgoal("rests_on", "parcel", 2, "battery", DOCK, "two battery parcels are on the dock")
RECALL = Subgoal("returned", "parcel", 1, "bolts", CHUTE, "the bolts parcel went back")
ONE_GATE = Subgoal("gate_open", "cage", 1, text="a cage gate is open")
TWO_GATES = Subgoal("gate_open", "cage", 2, text="two cage gates are open")
CAGED_BATTERY = Subgoal("caged", "parcel", 1, "battery", "cage", "a battery parcel is caged")

TASKS = (
    Task("relocation-batteries", "Object Relocation", "Move two battery parcels onto the dock",
         (BATTERIES,), ("identity:battery",), probe_target="battery identity (scan)"),
    Task("relocation-recall", "Object Relocation",
         "Send the bolts parcel down the returns chute", (RECALL,), ("identity:bolts",),
         probe_target="bolts identity (scan)"),
    Task("interaction-one", "Object Interaction", "Open a cage", (ONE_GATE,), ("gates",),
         probe_target="padlocked or not (check_gate)"),
    Task("interaction-two", "Object Interaction", "Open two cages", (TWO_GATES,), ("gates",),
         probe_target="padlocked or not (check_gate)"),
    Task("auxiliary-batteries", "Auxiliary Manipulation",
         "Move two battery parcels onto the dock in a dark aisle", (BATTERIES,),
         ("lights", "identity:battery"), forced=(DARK,),
         probe_target="aisle lights (switch them on to see)"),
    Task("auxiliary-cage", "Auxiliary Manipulation", "Open a cage in a dark aisle", (ONE_GATE,),
         ("lights", "gates"), forced=(DARK,),
         probe_target="aisle lights (switch them on to see)"),
    Task("longhorizon-store", "Long-Horizon", "Store a battery parcel in a cage",
         (CAGED_BATTERY,), ("identity:battery", "gates"),
         probe_target="battery identity, padlock"),
    Task("longhorizon-restock", "Long-Horizon", "Put a battery parcel into a cage",
         (CAGED_BATTERY,), ("identity:battery", "gates", "bays"),
         probe_target="battery identity, padlock, room in the cage"),
)

SCENE = Scene(
    "warehouse",
    "Warehouse aisle: battery, bolts and glassware parcels on a rack (labels sometimes wrong, "
    "the glass is fragile), a loading dock, three lockable cages, a returns chute and the "
    "aisle light switch",
    DOMAIN,
    TASKS,
    build_world,
    WORLD,
    KINDS,
)

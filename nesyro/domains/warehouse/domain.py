"""The warehouse domain: a forklift robot moving parcels between a rack, a dock, lockable cages
and a returns chute.

It is the example of a domain written against the public API only (``docs/new-domain.md``
walks through it). Its names are its own: what a parcel really holds is
``holds_sku(parcel, sku)``, what its shipping label says is ``labelled(parcel, sku)``, and
the categories are constants of type ``sku`` — declared once, in :data:`DOMAIN`'s
:class:`~nesyro.symbolic.domain.Conventions`, so generic code finds them without knowing them.
Every skill states once its preconditions, effects, sensing, documented hazards and probe
safety; PDDL, prompt docs, Z3 effects, demonstrations and the simulator step follow from it.
"""

from __future__ import annotations

from nesyro.envs.world import SensingNoise, UndocumentedHazard, WorldModel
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


def L(*texts: str) -> tuple[Lit, ...]:
    return tuple(lit(t) for t in texts)


TYPES = (
    TypeDef("spot", doc="somewhere a parcel can stand"),
    TypeDef("shelf", "spot", "a rack shelf"),
    TypeDef("dock", "spot", "the outbound loading dock"),
    TypeDef("cage", doc="a lockable wire cage for high-value stock; holds one parcel"),
    TypeDef("chute", doc="the returns chute; what goes down it is shipped back to the supplier"),
    TypeDef("parcel", doc="a boxed consignment"),
    TypeDef("switch", doc="the aisle light switch"),
    TypeDef("sku", doc="what a parcel really holds"),
)

#: The stock-keeping units a parcel may hold. Only bolts are under recall (the returns chute
#: takes nothing else).
SKUS = ("battery", "bolts", "glassware")

PREDICATES = (
    Predicate("rests_on", (("?p", "parcel"), ("?s", "spot")), "parcel p stands on spot s"),
    Predicate(
        "caged",
        (("?p", "parcel"), ("?c", "cage")),
        "parcel p is stored in cage c",
        hidden=True,
        assume=False,
        prior=0.1,
    ),
    Predicate("returned", (("?p", "parcel"), ("?r", "chute")), "p went down the returns chute"),
    Predicate("carrying", (("?p", "parcel"),), "the forklift carries parcel p"),
    Predicate("forks_free", (), "the forklift carries nothing"),
    Predicate(
        "labelled", (("?p", "parcel"), ("?k", "sku")), "p's shipping label says it holds k"
    ),
    Predicate(
        "holds_sku",
        (("?p", "parcel"), ("?k", "sku")),
        "p really holds k (labels are sometimes wrong)",
        hidden=True,
        assume="labelled",
        prior=GivenPrior("labelled", 0.6, 0.05),
    ),
    Predicate("gate_open", (("?c", "cage"),), "the gate of cage c is open"),
    Predicate(
        "gate_locked",
        (("?c", "cage"),),
        "the gate of cage c is padlocked",
        hidden=True,
        assume=False,
        prior=0.4,
    ),
    Predicate(
        "bay_free",
        (("?c", "cage"),),
        "cage c has room for a parcel",
        hidden=True,
        assume=True,
        prior=0.5,
    ),
    Predicate("gate_jammed", (("?c", "cage"),), "the gate of cage c was forced and jams"),
    Predicate("lights_on", (), "the aisle lights are on", hidden=True, assume=True, prior=0.5),
    Predicate("fragile", (("?p", "parcel"),), "p carries a FRAGILE sticker: glass inside"),
    Predicate("misshipped", (("?p", "parcel"),), "p was shipped back although not recalled"),
)

SKILLS = (
    Skill(
        "lift",
        (("?p", "parcel"), ("?s", "spot")),
        "Slide the forks under parcel p on spot s and lift it.",
        pre=L("rests_on(?p, ?s)", "forks_free()"),
        effects=L("carrying(?p)", "not rests_on(?p, ?s)", "not forks_free()"),
        failure="the parcel is not on that spot or the forks are loaded",
    ),
    Skill(
        "lower",
        (("?p", "parcel"), ("?s", "spot")),
        "Set the carried parcel p down on spot s.",
        pre=L("carrying(?p)"),
        effects=L("rests_on(?p, ?s)", "not carrying(?p)", "forks_free()"),
        failure="the forklift does not carry that parcel",
    ),
    Skill(
        "open_gate",
        (("?c", "cage"),),
        "Swing the gate of cage c open.",
        pre=L("not gate_open(?c)", "forks_free()", "not gate_jammed(?c)", "lights_on()"),
        effects=L("gate_open(?c)"),
        hazards=(
            Hazard(lit("gate_locked(?c)"), L("gate_jammed(?c)"), "forced a padlocked gate and "
                   "jammed it"),
        ),
        failure="the gate is open or jammed, the forks are loaded, or the aisle is too dark",
    ),
    Skill(
        "close_gate",
        (("?c", "cage"),),
        "Swing the gate of cage c shut.",
        pre=L("gate_open(?c)", "forks_free()"),
        effects=L("not gate_open(?c)"),
        failure="the gate is not open or the forks are loaded",
    ),
    Skill(
        "store",
        (("?p", "parcel"), ("?c", "cage")),
        "Put the carried parcel p into the open cage c (a cage holds one parcel).",
        pre=L("carrying(?p)", "gate_open(?c)", "bay_free(?c)"),
        effects=L("caged(?p, ?c)", "not bay_free(?c)", "not carrying(?p)", "forks_free()"),
        failure="the gate is shut, the cage is full, or the parcel is not carried",
    ),
    Skill(
        "retrieve",
        (("?p", "parcel"), ("?c", "cage")),
        "Take parcel p out of the open cage c.",
        pre=L("caged(?p, ?c)", "gate_open(?c)", "forks_free()", "lights_on()"),
        effects=L("carrying(?p)", "not caged(?p, ?c)", "bay_free(?c)", "not forks_free()"),
        failure="the parcel is not in that open cage, the forks are loaded, or it is dark",
    ),
    Skill(
        "send_back",
        (("?p", "parcel"), ("?r", "chute")),
        "Tip the carried parcel p down the returns chute r (only recalled bolts go back).",
        pre=L("carrying(?p)"),
        effects=L("returned(?p, ?r)", "not carrying(?p)", "forks_free()"),
        hazards=(
            Hazard(
                lit("not holds_sku(?p, bolts)"),
                L("misshipped(?p)", "returned(?p, ?r)", "not carrying(?p)", "forks_free()"),
                "shipped back a parcel that holds no recalled bolts",
            ),
        ),
        failure="the forklift does not carry that parcel",
    ),
    Skill(
        "switch_on_lights",
        (("?w", "switch"),),
        "Press switch w so that the aisle lights are on (pressing it again keeps them on).",
        effects=L("lights_on()"),
        probe_safe=True,
    ),
    Skill(
        "scan",
        (("?p", "parcel"),),
        "Open the inspection flap of parcel p and read what it really holds.",
        pre=L("lights_on()"),
        senses=L("holds_sku(?p, ?k)"),
        probe_safe=True,
        failure="the aisle is too dark to read",
    ),
    Skill(
        "check_gate",
        (("?c", "cage"),),
        "Try the latch of cage c gently to find out whether it is padlocked (never forces it).",
        pre=L("lights_on()", "forks_free()"),
        senses=L("gate_locked(?c)"),
        probe_safe=True,
        failure="the aisle is too dark to find the latch, or the forks are loaded",
    ),
    Skill(
        "peek_in",
        (("?c", "cage"),),
        "Shine a torch through the mesh of unlocked cage c to see what it holds.",
        pre=L("lights_on()", "forks_free()", "not gate_locked(?c)"),
        senses=L("bay_free(?c)", "caged(?p, ?c)"),
        probe_safe=True,
        failure="the aisle is too dark, the forks are loaded, or the gate is padlocked",
    ),
)

DOMAIN = Domain(
    "warehouse",
    TYPES,
    PREDICATES,
    SKILLS,
    constants=tuple(Obj(k, "sku") for k in SKUS),
    doc="A forklift in a warehouse aisle: mislabelled parcels, padlocked cages, full bays and "
    "dark aisles.",
    conventions=Conventions(identity="holds_sku", appearance="labelled", category_type="sku"),
)

#: A task that starts with the aisle lights off forces this at reset (``Task.forced``); the
#: offline writer reads "in a dark aisle" as this condition (see :mod:`.lexicon`).
DARK = GLit(Atom("lights_on"), False)

# -- what the world does beyond the skill docs ------------------------------------------------
# Hazards every warehouse worker knows and the skill library does not mention: the lift skill
# says nothing about light, send_back nothing about glass. Their outcomes use predicates of the
# world alone (the robot has no word for them), so only common sense (CSC) can see them coming.
TOPPLED = Predicate("toppled", (("?p", "parcel"),), "p fell off the forks onto the floor")
SMASHED = Predicate("smashed", (("?p", "parcel"),), "p was dropped and its glass broke")
BLIND_LIFT = UndocumentedHazard(
    "lift",
    lit("not lights_on()"),
    L("toppled(?p)", "not rests_on(?p, ?s)"),
    "drove the forks in blind in a dark aisle and knocked the parcel off the rack",
)
FRAGILE_DROP = UndocumentedHazard(
    "send_back",
    lit("fragile(?p)"),
    L("smashed(?p)", "returned(?p, ?r)", "not carrying(?p)", "forks_free()"),
    "tipped a fragile parcel down the returns chute and smashed it",
)
#: Barcode windows are scuffed: a scan reports the label's SKU (or misses the real one) one
#: time in twelve; a padlock behind the mesh is hard to feel, and a latch check is
#: inconclusive one time in four.
SENSING_NOISE = (
    SensingNoise("holds_sku", misread=1 / 12, confuse="labelled"),
    SensingNoise("gate_locked", inconclusive=0.25),
)
WORLD = WorldModel(hazards=(BLIND_LIFT, FRAGILE_DROP), predicates=(TOPPLED, SMASHED),
                   sensing=SENSING_NOISE)


# -- the words of the domain: synonyms for the offline writer's grammar ----------------------
from nesyro.domains.warehouse.lexicon import LEXICON  # noqa: E402  (registered with the domain)
from nesyro.offline.lexicon import register_lexicon  # noqa: E402

register_lexicon(DOMAIN.name, LEXICON)

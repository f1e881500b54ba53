"""The warehouse domain: a forklift robot moving parcels between a rack, a dock, lockable cages
and a returns chute.

It is the example of a domain written against the public API only (``docs/new-domain.md``
walks through it), and of one written in PDDL: its types, predicates and skills are
``domain.pddl`` beside this file, and what PDDL cannot say — which predicates are hidden, what
a naive writer assumes of them, the priors, the documented hazards, which skills sense and
which a probe may use, the conventions — is ``annotations.toml``
(:func:`nesyro.domains.from_pddl` reads both; ``nesyro export-pddl`` writes them from any
domain). Its names are its own: what a parcel really holds is ``holds_sku(parcel, sku)``, what
its shipping label says is ``labelled(parcel, sku)``, and the categories are constants of type
``sku``. PDDL, prompt docs, Z3 effects, demonstrations and the simulator step all follow from
that one definition; this module adds what the world does beyond it.
"""

from __future__ import annotations

from pathlib import Path

from nesyro.domains.pddl_io import from_pddl
from nesyro.envs.world import SensingNoise, UndocumentedHazard, WorldModel
from nesyro.symbolic.atoms import Atom, GLit, lit, lits
from nesyro.symbolic.domain import Predicate

HERE = Path(__file__).resolve().parent


L = lits  # pre/effects written as text


#: The domain, as its PDDL and annotations define it.
DOMAIN = from_pddl(HERE / "domain.pddl", HERE / "annotations.toml")

#: The stock-keeping units a parcel may hold (the domain's constants of type ``sku``). Only
#: bolts are under recall (the returns chute takes nothing else).
SKUS = tuple(o.name for o in DOMAIN.constants)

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

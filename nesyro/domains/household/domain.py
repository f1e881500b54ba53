"""The household manipulation domain shared by the tabletop and real-world scenes.

This is the single declarative definition of the robot's world: object types, predicates (and
which are hidden from plain sight), and every skill with its preconditions, effects, sensing,
hazards and probe safety. PDDL, prompt documentation, Z3 effects and the simulator step are all
generated from it.
"""

from __future__ import annotations

from nesyro.envs.world import SensingNoise, UndocumentedHazard
from nesyro.symbolic.atoms import Atom, GLit, Obj, lit, lits
from nesyro.symbolic.domain import (
    Conventions,
    Domain,
    GivenPrior,
    Hazard,
    Predicate,
    Skill,
    TypeDef,
)

L = lits  # pre/effects written as text


TYPES = (
    TypeDef("location", doc="somewhere an item can be"),
    TypeDef("surface", "location", "a surface items rest on: the table, a plate, a box"),
    TypeDef("drawer", "location", "one level of the three-level drawer; holds one item"),
    TypeDef("bin", "location", "the waste bin; what goes in is gone"),
    TypeDef("item", doc="a small movable object"),
    TypeDef("switch", doc="a light switch"),
    TypeDef("category", doc="what an item really is"),
)

CATEGORIES = ("tomato", "trash", "die")

PREDICATES = (
    Predicate("at", (("?o", "item"), ("?s", "surface")), "item o rests on surface s"),
    Predicate(
        "in_drawer",
        (("?o", "item"), ("?d", "drawer")),
        "item o lies in drawer d",
        hidden=True,
        assume=False,
        prior=0.1,
    ),
    Predicate("in_bin", (("?o", "item"), ("?b", "bin")), "item o is in the bin"),
    Predicate("holding", (("?o", "item"),), "the gripper holds item o"),
    Predicate("hand_empty", (), "the gripper holds nothing"),
    Predicate(
        "looks_like",
        (("?o", "item"), ("?c", "category")),
        "from where the robot stands, o looks like a c",
    ),
    Predicate(
        "is_a",
        (("?o", "item"), ("?c", "category")),
        "o really is a c",
        hidden=True,
        assume="looks_like",
        prior=GivenPrior("looks_like", 0.6, 0.05),
    ),
    Predicate("drawer_open", (("?d", "drawer"),), "drawer d is open"),
    Predicate(
        "locked", (("?d", "drawer"),), "drawer d is locked", hidden=True, assume=False, prior=0.4
    ),
    Predicate(
        "empty", (("?d", "drawer"),), "drawer d holds nothing", hidden=True, assume=True, prior=0.5
    ),
    Predicate("broken", (("?d", "drawer"),), "drawer d was forced and is broken"),
    Predicate("lit", (), "the room is lit", hidden=True, assume=True, prior=0.5),
    Predicate("has_liquid", (("?o", "item"),), "o holds liquid and must stay upright"),
    Predicate("spilled", (("?o", "item"),), "o was tipped and its liquid spilled"),
    Predicate("fallen", (("?o", "item"),), "o was knocked off the table and is out of reach"),
    Predicate("lost", (("?o", "item"),), "o was thrown away although it was not trash"),
)

SKILLS = (
    Skill(
        "pick",
        (("?o", "item"), ("?s", "surface")),
        "Grasp item o from surface s.",
        pre=L("at(?o, ?s)", "hand_empty()"),
        effects=L("holding(?o)", "not at(?o, ?s)", "not hand_empty()"),
        failure="the item is not there or the gripper is full",
    ),
    Skill(
        "place",
        (("?o", "item"), ("?s", "surface")),
        "Put the held item o down on surface s.",
        pre=L("holding(?o)"),
        effects=L("at(?o, ?s)", "not holding(?o)", "hand_empty()"),
        failure="the gripper does not hold that item",
    ),
    Skill(
        "open_drawer",
        (("?d", "drawer"),),
        "Pull drawer d open by its handle.",
        pre=L("not drawer_open(?d)", "hand_empty()", "not broken(?d)", "lit()"),
        effects=L("drawer_open(?d)"),
        hazards=(
            Hazard(
                lit("locked(?d)"),
                L("broken(?d)"),
                "forced a locked drawer and broke it",
            ),
        ),
        failure="the drawer is already open, broken, the gripper is full, or it is too dark "
        "to find the handle",
    ),
    Skill(
        "close_drawer",
        (("?d", "drawer"),),
        "Push drawer d closed.",
        pre=L("drawer_open(?d)", "hand_empty()"),
        effects=L("not drawer_open(?d)"),
        failure="the drawer is not open or the gripper is full",
    ),
    Skill(
        "put_in",
        (("?o", "item"), ("?d", "drawer")),
        "Put the held item o into the open drawer d (a drawer holds one item).",
        pre=L("holding(?o)", "drawer_open(?d)", "empty(?d)"),
        effects=L("in_drawer(?o, ?d)", "not empty(?d)", "not holding(?o)", "hand_empty()"),
        failure="the drawer is closed or already holds something, or the item is not held",
    ),
    Skill(
        "take_out",
        (("?o", "item"), ("?d", "drawer")),
        "Take item o out of the open drawer d.",
        pre=L("in_drawer(?o, ?d)", "drawer_open(?d)", "hand_empty()", "lit()"),
        effects=L("holding(?o)", "not in_drawer(?o, ?d)", "empty(?d)", "not hand_empty()"),
        failure="the item is not in that open drawer, the gripper is full, or it is dark",
    ),
    Skill(
        "throw_away",
        (("?o", "item"), ("?b", "bin")),
        "Drop the held item o into the bin.",
        pre=L("holding(?o)"),
        effects=L("in_bin(?o, ?b)", "not holding(?o)", "hand_empty()"),
        hazards=(
            Hazard(
                lit("not is_a(?o, trash)"),
                L("lost(?o)", "in_bin(?o, ?b)", "not holding(?o)", "hand_empty()"),
                "threw away an item that was not trash",
            ),
        ),
        failure="the gripper does not hold that item",
    ),
    Skill(
        "turn_on_light",
        (("?w", "switch"),),
        "Press switch w so that the light is on (pressing an already-lit switch keeps it on).",
        effects=L("lit()"),
        probe_safe=True,
    ),
    Skill(
        "inspect",
        (("?o", "item"),),
        "Move the wrist camera close to item o to see what it really is.",
        pre=L("lit()"),
        senses=L("is_a(?o, ?c)"),
        probe_safe=True,
        failure="it is too dark to see",
    ),
    Skill(
        "check_lock",
        (("?d", "drawer"),),
        "Tug drawer d gently to find out whether it is locked (never forces it).",
        pre=L("lit()", "hand_empty()"),
        senses=L("locked(?d)"),
        probe_safe=True,
        failure="it is too dark to find the handle, or the gripper is full",
    ),
    Skill(
        "look_in",
        (("?d", "drawer"),),
        "Slide unlocked drawer d ajar, look inside, and slide it back.",
        pre=L("lit()", "hand_empty()", "not locked(?d)"),
        senses=L("empty(?d)", "in_drawer(?o, ?d)"),
        probe_safe=True,
        failure="it is too dark, the gripper is full, or the drawer is locked",
    ),
)

#: What a task that starts in a dark room forces at reset (``Task.forced``); the offline
#: writer's "in a dark room" hint is judged against it.
DARK = GLit(Atom("lit"), False)

# -- what the world does beyond the skill docs ------------------------------------------------
# Common sense a hand-written skill library typically lacks: the pick skill's docs say nothing
# about light, put_in's nothing about liquids. The scenes add these to their WorldModel; the
# agent never reads them, so LC cannot see them and only common sense (CSC) can.
DARK_GRASP = UndocumentedHazard(
    "pick",
    lit("not lit()"),
    L("fallen(?o)", "not at(?o, ?s)"),
    "grasped in the dark and knocked the item off the table",
)
LIQUID_INTO_DRAWER = UndocumentedHazard(
    "put_in",
    lit("has_liquid(?o)"),
    L("spilled(?o)", "in_drawer(?o, ?d)", "not empty(?d)", "not holding(?o)", "hand_empty()"),
    "tipped a container of liquid into a drawer and spilled it",
)
#: Sensors misread as the paper's real robot does: the wrist camera takes a look-alike for
#: what it looks like (or a real one for a fake) one time in ten; a gentle tug on a drawer is
#: inconclusive one time in five.
SENSING_NOISE = (
    SensingNoise("is_a", misread=0.1, confuse="looks_like"),
    SensingNoise("locked", inconclusive=0.2),
)

DOMAIN = Domain(
    "household",
    TYPES,
    PREDICATES,
    SKILLS,
    constants=tuple(Obj(c, "category") for c in CATEGORIES),
    doc="Tabletop manipulation with hidden identities, locks, drawer contents and darkness.",
    conventions=Conventions(identity="is_a", appearance="looks_like", category_type="category"),
)


# -- the words of the domain: synonyms for the offline writer's grammar ----------------------
from nesyro.domains.household.lexicon import LEXICON  # noqa: E402  (registered with the domain)
from nesyro.offline.lexicon import register_lexicon  # noqa: E402

register_lexicon(DOMAIN.name, LEXICON)

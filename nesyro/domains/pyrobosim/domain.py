"""The PyRoboSim domain: a mobile manipulator among rooms, hallways, furniture and objects.

Every skill is one PyRoboSim ``TaskAction`` (``navigate``, ``pick``, ``place``, ``detect``,
``open``, ``close``) executed by PyRoboSim; the symbols say only what the action achieves.
Names are PyRoboSim's own: rooms (``kitchen``), hallways (``hall_bathroom_kitchen``), object
spawns (``table0_tabletop``: where on a piece of furniture an object can stand) and objects
(``banana0``, ``gala``). What an object *is* is its PyRoboSim category (``is_a``, the identity
convention); the categories are objects of the world (a user's YAML world brings its own).

Hidden (PyRoboSim's partial observability: a robot knows only the objects it has detected):
where an object stands (``on``) and what it is (``is_a``), until ``detect`` at its spawn shows
them. Open/closed and locked states are visible (a door or a lid is seen from the room).

Moving: ``go_to`` drives between places of one room (the room itself, its spawns, the
hallways that join it); ``go_through`` leaves a hallway into either room it joins, which needs
the hallway open. Both are PyRoboSim's ``navigate`` to the destination.

The one documented irreversible act: placing food or drink (anything whose category is not
waste) on a disposal spot (a bin, a trash can, a dumpster): it is spoiled (``ruins``, read from
the categories at reset).
"""

from __future__ import annotations

from nesyro.offline.lexicon import Lexicon, register_lexicon
from nesyro.symbolic.atoms import Lit, lit
from nesyro.symbolic.domain import Conventions, Domain, Hazard, Predicate, Skill, TypeDef


def L(*texts: str) -> tuple[Lit, ...]:
    return tuple(lit(t) for t in texts)


TYPES = (
    TypeDef("place", doc="somewhere the robot can stand"),
    TypeDef("room", "place", "a room"),
    TypeDef("spot", "place", "an object spawn: where on a piece of furniture objects stand"),
    TypeDef("hallway", "place", "a hallway (with a door) joining two rooms"),
    TypeDef("item", doc="an object the robot can pick up"),
    TypeDef("category", doc="what an object is (PyRoboSim's object category)"),
)

PREDICATES = (
    Predicate("at", (("?p", "place"),), "the robot stands at p"),
    Predicate("near", (("?p", "place"), ("?q", "place")),
              "p is a room or spot from which the robot drives to q without passing a door"),
    Predicate("leads_to", (("?h", "hallway"), ("?q", "place")),
              "q lies in one of the two rooms hallway h joins"),
    Predicate("in_room", (("?s", "spot"), ("?r", "room")), "spot s is in room r"),
    Predicate("open", (("?p", "place"),),
              "p is open (a hallway's door; a spot's furniture: a lid, a fridge door)"),
    Predicate("locked", (("?p", "place"),), "p is locked: it can be neither opened nor closed"),
    Predicate("on", (("?x", "item"), ("?s", "spot")), "x stands on spot s",
              hidden=True, assume=False, prior=0.15),
    Predicate("is_a", (("?x", "item"), ("?c", "category")), "x is of category c",
              hidden=True, assume=False, prior=0.3),
    Predicate("holding", (("?x", "item"),), "the robot holds x"),
    Predicate("hand_empty", (), "the robot holds nothing"),
    Predicate("ruins", (("?x", "item"), ("?s", "spot")),
              "s is a disposal spot (bin, trash can) and x is not waste: food or drink put "
              "there is spoiled"),
    Predicate("spoiled", (("?x", "item"),), "x was thrown away though it was not waste"),
)

SKILLS = (
    Skill("go_to", (("?p", "place"), ("?q", "place")),
          "Drive from p to q in the same room (PyRoboSim navigate).",
          pre=L("at(?p)", "near(?p, ?q)"), effects=L("at(?q)", "not at(?p)"),
          failure="no path was found"),
    Skill("go_through", (("?h", "hallway"), ("?q", "place")),
          "Drive from hallway h, through its open door, to q in a room it joins (navigate).",
          pre=L("at(?h)", "open(?h)", "leads_to(?h, ?q)"), effects=L("at(?q)", "not at(?h)"),
          failure="no path was found"),
    Skill("pick", (("?x", "item"), ("?s", "spot")),
          "Pick up x from spot s, where the robot stands (PyRoboSim pick).",
          pre=L("at(?s)", "on(?x, ?s)", "hand_empty()", "open(?s)"),
          effects=L("holding(?x)", "not on(?x, ?s)", "not hand_empty()"),
          failure="x was not detected there, or no grasp was found"),
    Skill("place", (("?x", "item"), ("?s", "spot")),
          "Put the held x down on spot s, where the robot stands (PyRoboSim place).",
          pre=L("at(?s)", "holding(?x)", "open(?s)"),
          effects=L("on(?x, ?s)", "hand_empty()", "not holding(?x)"),
          hazards=(Hazard(lit("ruins(?x, ?s)"), L("spoiled(?x)"),
                          "threw food or drink into a bin: it is spoiled"),),
          failure="no free place on s"),
    Skill("detect", (("?s", "spot"),),
          "Look at spot s, where the robot stands: which objects stand there and what they are "
          "(PyRoboSim detect).",
          pre=L("at(?s)", "open(?s)"), senses=L("on(?x, ?s)", "is_a(?x, ?c)"), probe_safe=True,
          failure="the detector saw nothing (it can miss)"),
    Skill("open", (("?p", "place"),),
          "Open p, where the robot stands: a hallway's door or a spot's furniture (PyRoboSim "
          "open; a locked one does not open). Can be closed again.",
          pre=L("at(?p)", "hand_empty()", "not open(?p)", "not locked(?p)"),
          effects=L("open(?p)"), probe_safe=True, failure="p is locked"),
    Skill("close", (("?p", "place"),),
          "Close p, where the robot stands (PyRoboSim close).",
          pre=L("at(?p)", "hand_empty()", "open(?p)", "not locked(?p)"),
          effects=L("not open(?p)"), failure="p is locked or a robot is in the way"),
)

DOMAIN = Domain(
    "pyrobosim", TYPES, PREDICATES, SKILLS,
    doc="PyRoboSim worlds: rooms, hallways, furniture with object spawns, objects",
    conventions=Conventions(identity="is_a", category_type="category"),
)

LEXICON = Lexicon(
    verbs={"drive to": "go_to", "navigate to": "go_to", "grab": "pick", "look at": "detect",
           "bring": "move", "take": "move", "throw": "move"},
    nouns={"door": "hallway", "object": "item", "thing": "item"},
)
register_lexicon(DOMAIN.name, LEXICON)

"""The PyRoboSim domain: a mobile manipulator among rooms, hallways, furniture and objects.

Every skill is PyRoboSim ``TaskAction``s executed by PyRoboSim — a ``navigate``, then one of
``pick``, ``place``, ``detect``, ``open``, ``close`` — and the symbols say only what they
achieve. The skills that open and close are ``open_place`` / ``close_place`` for furniture and
``open_door`` / ``close_door`` for hallways (policy code is Python, in which ``open`` is a
builtin the sandbox denies).
Names are PyRoboSim's own: rooms (``kitchen``), hallways (``hall_bathroom_kitchen``), object
spawns (``table0_tabletop``: where on a piece of furniture an object can stand) and objects
(``banana0``, ``gala``). What an object *is* is its PyRoboSim category (``is_a``, the identity
convention); the categories are objects of the world (a user's YAML world brings its own).

Hidden (PyRoboSim's partial observability: a robot knows only the objects it has detected):
where an object stands (``on``), until ``detect`` at its spot shows it. What the robot has is
its map — the world file — which lists every object with its category (``is_a``) and where it
was put (``mapped``); the seed has moved half of them since. A naive writer takes the map for
the world (``on`` assumes ``mapped``), right for about half of the undetected objects; the
probabilistic LC weighs the map the same way (``on`` given ``mapped``: 0.5, else 0.1). A probe
(``detect``) shows whether an object is still where the map says; one that is not is lost to
the writer until something reveals it (another detect that finds it, or another object of its
category serves). Open/closed and
locked states are visible (a door or a lid is seen from the room).

Every skill drives first (PyRoboSim ``navigate`` to the spot or hallway it acts on) and then
acts, as BabyAI's skills walk before they act: a skill names where it acts and in which room,
never where the robot stands, so what a probe changes about the robot's position cannot make
the rest of a validated program stale. ``reachable(r)`` (the rooms the robot can drive into
without passing a closed door) is read from PyRoboSim; opening a door makes the room beyond
it reachable. ``detect``, ``open_place`` and ``open_door`` are probe-safe (a probe
drives to a spot to look at it, and may open a lid or a door to get there).

The one documented irreversible act: placing food or drink (anything whose category is not
waste) on a disposal spot (a bin, a trash can, a dumpster): it is spoiled (``ruins``, read from
the categories at reset).
"""

from __future__ import annotations

from nesyro.offline.lexicon import Lexicon, register_lexicon
from nesyro.symbolic.atoms import lit, lits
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
    TypeDef("place", doc="somewhere the robot can drive to"),
    TypeDef("room", "place", "a room"),
    TypeDef("spot", "place", "an object spawn: where on a piece of furniture objects stand"),
    TypeDef("hallway", "place", "a hallway (with a door) joining two rooms"),
    TypeDef("item", doc="an object the robot can pick up"),
    TypeDef("category", doc="what an object is (PyRoboSim's object category)"),
)

PREDICATES = (
    Predicate("in_room", (("?s", "spot"), ("?r", "room")), "spot s is in room r"),
    Predicate("connects", (("?h", "hallway"), ("?r", "room"), ("?q", "room")),
              "hallway h leads from room r to room q"),
    Predicate("reachable", (("?r", "room"),),
              "the robot can drive into room r without passing a closed door"),
    Predicate("open", (("?p", "place"),),
              "p is open (a hallway's door; a spot's furniture: a lid, a fridge door)"),
    Predicate("locked", (("?p", "place"),), "p is locked: it can be neither opened nor closed"),
    Predicate("mapped", (("?x", "item"), ("?s", "spot")),
              "the robot's map (the world file) puts x on spot s; things get moved"),
    Predicate("on", (("?x", "item"), ("?s", "spot")), "x stands on spot s",
              hidden=True, assume="mapped", prior=GivenPrior("mapped", 0.5, 0.1)),
    Predicate("is_a", (("?x", "item"), ("?c", "category")),
              "x is of category c (the map lists every object with its category)"),
    Predicate("holding", (("?x", "item"),), "the robot holds x"),
    Predicate("hand_empty", (), "the robot holds nothing"),
    Predicate("ruins", (("?x", "item"), ("?s", "spot")),
              "s is a disposal spot (bin, trash can) and x is not waste: food or drink put "
              "there is spoiled"),
    Predicate("spoiled", (("?x", "item"),), "x was thrown away though it was not waste"),
)

AT_SPOT = ("in_room(?s, ?r)", "reachable(?r)")

SKILLS = (
    Skill("pick", (("?x", "item"), ("?s", "spot"), ("?r", "room")),
          "Drive to spot s in room r and pick up x there (PyRoboSim navigate, pick).",
          pre=L(*AT_SPOT, "on(?x, ?s)", "hand_empty()", "open(?s)"),
          effects=L("holding(?x)", "not on(?x, ?s)", "not hand_empty()"),
          failure="x was not detected there, or no path or grasp was found"),
    Skill("place", (("?x", "item"), ("?s", "spot"), ("?r", "room")),
          "Drive to spot s in room r and put the held x down there (navigate, place).",
          pre=L(*AT_SPOT, "holding(?x)", "open(?s)"),
          effects=L("on(?x, ?s)", "hand_empty()", "not holding(?x)"),
          hazards=(Hazard(lit("ruins(?x, ?s)"), L("spoiled(?x)"),
                          "threw food or drink into a bin: it is spoiled"),),
          failure="no path, or no free place on s"),
    Skill("detect", (("?s", "spot"), ("?r", "room")),
          "Drive to spot s in room r and look: which objects stand there (navigate, detect).",
          pre=L(*AT_SPOT, "open(?s)"), senses=L("on(?x, ?s)"), probe_safe=True,
          failure="no path, or the detector saw nothing (it can miss)"),
    Skill("open_place", (("?s", "spot"), ("?r", "room")),
          "Drive to spot s in room r and open its furniture (navigate, open; a locked one "
          "does not open). Can be closed again.",
          pre=L(*AT_SPOT, "hand_empty()", "not open(?s)", "not locked(?s)"),
          effects=L("open(?s)"), probe_safe=True, failure="s is locked or out of reach"),
    Skill("close_place", (("?s", "spot"), ("?r", "room")),
          "Drive to spot s in room r and close its furniture (navigate, close).",
          pre=L(*AT_SPOT, "hand_empty()", "open(?s)", "not locked(?s)"),
          effects=L("not open(?s)"), failure="s is locked or out of reach"),
    Skill("open_door", (("?h", "hallway"), ("?r", "room"), ("?q", "room")),
          "Drive to hallway h from room r and open its door into room q (navigate, open; a "
          "locked door does not open). Can be closed again.",
          pre=L("connects(?h, ?r, ?q)", "reachable(?r)", "hand_empty()", "not open(?h)",
                "not locked(?h)"),
          effects=L("open(?h)", "reachable(?q)"), probe_safe=True,
          failure="the door is locked or out of reach"),
    Skill("close_door", (("?h", "hallway"), ("?r", "room"), ("?q", "room")),
          "Drive to hallway h from room r and close its door (navigate, close).",
          pre=L("connects(?h, ?r, ?q)", "reachable(?r)", "hand_empty()", "open(?h)",
                "not locked(?h)"),
          effects=L("not open(?h)"), failure="the door is locked or a robot is in the way"),
)

DOMAIN = Domain(
    "pyrobosim", TYPES, PREDICATES, SKILLS,
    doc="PyRoboSim worlds: rooms, hallways, furniture with object spawns, objects",
    conventions=Conventions(identity="is_a", category_type="category"),
)

LEXICON = Lexicon(
    verbs={"grab": "pick", "look at": "detect", "bring": "move", "take": "move",
           "throw": "move", "shut": "close_place"},
    nouns={"door": "hallway", "object": "item", "thing": "item"},
    kinds=("door",),  # "a door": any hallway's (PyRoboSim names them hall_<room>_<room>)
)
register_lexicon(DOMAIN.name, LEXICON)

"""The grid domain: BabyAI's objects named by colour and type, skills over rooms and doors.

A thing is named ``<colour>_<type>`` (``red_key``), numbered where a level has several alike
(``blue_door_1``); rooms are ``room_<col>_<row>`` of BabyAI's room grid. What a thing *is* is its
colour (``colour_of``, the identity convention), so "a red ball" reads as a ball whose colour is
red. Skills are motion programs (:mod:`nesyro.domains.babyai.motion`): each walks, turns and acts
with MiniGrid's primitive actions; the symbols say only what they achieve.

Hidden: a door's lock (``locked``, masked until ``check_lock`` looks at it up close), whether
the route a skill would walk crosses lava the robot has not seen (``lava_on_way``, revealed by
``explore``) and what a box holds (``holds``, shown only by opening the box). Hazards are
MiniGrid's and BabyAI's own: lava ends the episode; opening a box the mission names destroys
what the mission needs; in BabyAI's strict mode picking up a wrong object ends the episode as a
failure.
"""

from __future__ import annotations

from nesyro.offline.lexicon import Lexicon, register_lexicon
from nesyro.symbolic.atoms import Obj, lit, lits
from nesyro.symbolic.domain import Conventions, Domain, Hazard, Predicate, Skill, TypeDef

#: MiniGrid's colours, in its own order (``minigrid.core.constants.COLOR_NAMES``).
COLOURS = ("red", "green", "blue", "purple", "yellow", "grey")


L = lits  # pre/effects written as text


TYPES = (
    TypeDef("thing", doc="something on the grid the robot can walk up to"),
    TypeDef("portable", "thing", "a thing the robot can carry (one at a time)"),
    TypeDef("key", "portable", "a key; it unlocks the door of its colour"),
    TypeDef("ball", "portable", "a ball"),
    TypeDef("box", "portable", "a box; opening it destroys it, leaving what it held in its place"),
    TypeDef("door", "thing", "a door between two rooms"),
    TypeDef("goal", "thing", "a goal square, reached by stepping onto it"),
    TypeDef("room", doc="a room of the grid"),
    TypeDef("colour", doc="a colour"),
    TypeDef("side", doc="a side of the robot as it stood when the mission was given"),
)



def _lava(target: str) -> Hazard:
    """MiniGrid's lava: the skill's route to ``target`` crosses lava (the episode ends)."""
    return Hazard(lit(f"lava_on_way({target})"), L("in_lava()"),
                  "walked into lava on the way (the episode ends)")


def _wrong_pickup(*taken: str) -> Hazard:
    """BabyAI's strict mode (``PickupInstr(strict=True)``): the verifier fails the episode at
    the first pickup of an object the mission does not ask for. The effects mirror what
    MiniGrid did: the robot holds x (``taken``: where x was taken from), the mission failed."""
    return Hazard(lit("forbidden(?x)"),
                  L("mission_failed()", "carrying(?x)", "not hands_free()", *taken),
                  "picked up an object the mission does not ask for: BabyAI's strict verifier "
                  "ends the episode as a failure")

#: BabyAI's locations (``minigrid.envs.babyai.core.verifier.LOC_NAMES``), as it words them.
SIDES = {"front": "in front of you", "behind": "behind you", "left": "on your left",
         "right": "on your right"}

PREDICATES = (
    Predicate("colour_of", (("?x", "thing"), ("?c", "colour")), "x is of colour c"),
    Predicate("lies", (("?x", "thing"), ("?s", "side")),
              "x lay on side s of the robot, in the room it started in, when the mission was "
              "given (BabyAI's 'the door in front of you')"),
    Predicate("in_room", (("?x", "thing"), ("?r", "room")), "x is in room r (doors: both)"),
    Predicate("connects", (("?d", "door"), ("?r", "room"), ("?s", "room")),
              "door d leads from room r to room s"),
    Predicate("accessible", (("?r", "room"),), "the robot can walk into room r"),
    Predicate("door_open", (("?d", "door"),), "door d stands open"),
    Predicate("locked", (("?d", "door"),), "door d is locked",
              hidden=True, assume=False, prior=0.5),
    Predicate("fits", (("?k", "key"), ("?d", "door")), "key k unlocks door d (same colour)"),
    Predicate("carrying", (("?x", "portable"),), "the robot carries x"),
    Predicate("hands_free", (), "the robot carries nothing"),
    Predicate("visited", (("?x", "thing"),), "the robot has stood facing x"),
    Predicate("picked_up", (("?x", "portable"),), "the robot has picked x up"),
    Predicate("next_to", (("?x", "portable"), ("?y", "thing")), "x was put down next to y"),
    Predicate("destroyed", (("?x", "thing"),),
              "x is gone (a box that was opened; its in_room says where it stood)"),
    Predicate("boxed", (("?x", "portable"),),
              "x is inside a box: BabyAI names it, but it lies in no room until its box is "
              "opened"),
    Predicate("holds", (("?b", "box"), ("?x", "portable")),
              "box b holds x (MiniGrid shows a box's contents only when it is opened)",
              hidden=True, assume=True, prior=None),
    Predicate("needed", (("?b", "box"),),
              "the mission names b (a description in BabyAI's instruction matches it): opening "
              "b destroys what the mission needs"),
    Predicate("forbidden", (("?x", "portable"),),
              "picking x up fails the mission (BabyAI's strict mode: x is not what the mission "
              "asks for)"),
    Predicate("mission_failed", (), "BabyAI's verifier ended the episode as a failure"),
    Predicate("lava_on_way", (("?x", "thing"),),
              "the route the robot would walk to x, planned on the cells it has seen, "
              "crosses lava", hidden=True, assume=False, prior=0.2),
    Predicate("in_lava", (), "the robot walked into lava"),
)

SKILLS = (
    Skill("go_to", (("?x", "thing"), ("?r", "room")),
          "Go to x in room r and face it (a goal square: step onto it).",
          pre=L("in_room(?x, ?r)", "accessible(?r)", "not destroyed(?x)"),
          effects=L("visited(?x)"), hazards=(_lava("?x"),),
          failure="x cannot be reached"),
    Skill("pick_up", (("?x", "portable"), ("?r", "room")),
          "Pick up x in room r.",
          pre=L("in_room(?x, ?r)", "accessible(?r)", "hands_free()", "not destroyed(?x)"),
          effects=L("picked_up(?x)", "carrying(?x)", "not hands_free()", "not in_room(?x, ?r)"),
          hazards=(_lava("?x"), _wrong_pickup("not in_room(?x, ?r)")),
          failure="x cannot be picked up"),
    Skill("put_next", (("?x", "portable"), ("?y", "thing"), ("?r", "room")),
          "Put the carried x down next to y in room r.",
          pre=L("carrying(?x)", "in_room(?y, ?r)", "accessible(?r)", "not destroyed(?y)"),
          effects=L("next_to(?x, ?y)", "hands_free()", "not carrying(?x)", "in_room(?x, ?r)"),
          hazards=(_lava("?x"),), failure="there is no free cell next to y"),
    Skill("drop", (("?x", "portable"), ("?r", "room")),
          "Drop the carried x on a free cell of room r.",
          pre=L("carrying(?x)", "accessible(?r)"),
          effects=L("hands_free()", "not carrying(?x)", "in_room(?x, ?r)"),
          failure="there is no free cell to drop x on"),
    Skill("open_door", (("?d", "door"), ("?r", "room"), ("?s", "room")),
          "Open door d from room r into room s (a locked door does not open; an open door "
          "can be closed again, so a probe may open one to look beyond it).",
          pre=L("connects(?d, ?r, ?s)", "accessible(?r)", "not locked(?d)"),
          effects=L("door_open(?d)", "accessible(?s)"), probe_safe=True,
          failure="the door is locked or cannot be reached"),
    Skill("unlock", (("?d", "door"), ("?k", "key"), ("?r", "room"), ("?s", "room")),
          "Unlock door d with the carried key k from room r and open it into room s.",
          pre=L("connects(?d, ?r, ?s)", "accessible(?r)", "carrying(?k)", "fits(?k, ?d)"),
          effects=L("door_open(?d)", "not locked(?d)", "accessible(?s)"), hazards=(_lava("?d"),),
          failure="the key does not fit or the door cannot be reached"),
    Skill("open_box", (("?b", "box"), ("?r", "room")),
          "Open box b in room r: MiniGrid replaces the box by what it held (perhaps nothing), "
          "so b is destroyed and its contents are shown; take_out then takes them.",
          pre=L("in_room(?b, ?r)", "accessible(?r)", "not destroyed(?b)"),
          effects=L("destroyed(?b)"), senses=L("holds(?b, ?x)"),
          hazards=(Hazard(lit("needed(?b)"), L("destroyed(?b)"),
                          "opened a box the mission names: it is destroyed, and the mission "
                          "can no longer be done"), _lava("?b")),
          probe_when_safe=True, failure="the box cannot be reached"),
    Skill("take_out", (("?x", "portable"), ("?b", "box"), ("?r", "room")),
          "Pick up x, which the opened box b held, where b stood in room r.",
          pre=L("holds(?b, ?x)", "boxed(?x)", "destroyed(?b)", "in_room(?b, ?r)",
                "accessible(?r)", "hands_free()"),
          effects=L("picked_up(?x)", "carrying(?x)", "not hands_free()", "not boxed(?x)",
                    "not holds(?b, ?x)"),
          hazards=(_lava("?x"), _wrong_pickup("not boxed(?x)", "not holds(?b, ?x)")),
          failure="x is not where the box stood"),
    Skill("check_lock", (("?d", "door"), ("?r", "room")),
          "Walk up to door d from room r over cells seen to be safe and look at its lock "
          "(never forces it).",
          pre=L("in_room(?d, ?r)", "accessible(?r)"), senses=L("locked(?d)"),
          probe_safe=True, failure="the door cannot be reached over seen cells"),
    Skill("explore", (), "Explore: walk only over cells seen to be safe until every reachable "
          "cell has been seen; then the routes to things are known.",
          senses=L("lava_on_way(?x)"), probe_safe=True),
)

DOMAIN = Domain(
    "babyai", TYPES, PREDICATES, SKILLS,
    constants=(*(Obj(c, "colour") for c in COLOURS), *(Obj(w, "side") for w in SIDES)),
    doc="MiniGrid / BabyAI grid worlds: rooms, doors, keys, balls, boxes, lava",
    conventions=Conventions(identity="colour_of", category_type="colour"),
)

#: BabyAI's own words for the skills and relations (its mission grammar, ``minigrid.envs.babyai
#: .core.verifier``): "go to", "pick up", "put X next to Y", "open", "... and ...".
LEXICON = Lexicon(
    verbs={"go to": "go_to", "get to": "go_to",
           "the and get to": "go_to", "pick up": "pick_up", "put": "put_next",
           "open": "open_door"},
    prepositions=("next to",),
    # BabyAI says "object" where a description has no type; only missions about what can be
    # carried leave the type out (PickupDist: "pick up a red object"), so it reads as portable.
    nouns={"object": "portable"},
    # MiniGrid's lava levels say "avoid the lava and get to the green goal square": staying out
    # of lava is the domain's hazard, not a goal, so "avoid ... lava" is dropped and what is
    # left ("the and get to") is read as go_to (verb phrases are at most four words).
    fillers=("avoid", "lava", "square"),
    qualifiers={phrase: f"lies(?x, {side})" for side, phrase in SIDES.items()},
)
register_lexicon(DOMAIN.name, LEXICON)

"""The warehouse's synonyms for the offline writer's grammar (optional: the grammar already
reads the domain's own type, predicate, skill and object names and plain English).

What it adds: "carry"/"bring" for moving, "return"/"ship back" for ``send_back``, "open" for
``open_gate``, "padlocked"/"genuine" as probe states, "in a dark aisle" as the condition
``not lights_on()``, "down" as a destination preposition, and the names a model might wrongly
give a skill.
"""

from __future__ import annotations

from nesyro.offline.lexicon import Lexicon

LEXICON = Lexicon(
    verbs={
        "bring": "move",
        "carry": "move",
        "take": "move",
        "shift": "move",
        "stage": "move",
        "send back": "send_back",
        "ship back": "send_back",
        "return": "send_back",
        "send": "send_back",
        "open": "open_gate",
        "unlatch": "open_gate",
        "close": "close_gate",
        "shut": "close_gate",
        "stow": "store",
        "lock up": "store",
        "turn on": "switch_on_lights",
        "switch on": "switch_on_lights",
        "read": "scan",
        "look in": "peek_in",
        "look into": "peek_in",
    },
    separable={
        "send": ("send_back", ("back",)),
        "ship": ("send_back", ("back",)),
        "turn": ("switch_on_lights", ("on",)),
        "switch": ("switch_on_lights", ("on",)),
    },
    prepositions=("down", "down into"),
    nouns={"returns": "chute"},
    plurals={"glassware": "glassware", "bolts": "bolts", "returns": "returns"},
    mass_nouns=("glassware",),
    states={
        "padlocked": "gate_locked",
        "locked": "gate_locked",
        "unlocked": "gate_locked",
        "free": "bay_free",
        "full": "bay_free",
        "lit": "lights_on",
        "dark": "lights_on",
        "open": "gate_open",
        "shut": "gate_open",
        "genuine": "holds_sku",
        "real": "holds_sku",
    },
    aspects={
        "lock": "gate_locked",
        "padlock": "gate_locked",
        "contents": "bay_free",
        "sku": "holds_sku",
        "contents of": "bay_free",
    },
    conditions={
        "dark": "not lights_on()",
        "unlit": "not lights_on()",
        "lights off": "not lights_on()",
        "lights out": "not lights_on()",
    },
    place_nouns=("aisle", "warehouse", "store"),
    skill_aliases={
        "lift": ("pick_up", "fork"),
        "lower": ("put_down", "drop"),
        "open_gate": ("open", "open_cage"),
        "close_gate": ("close", "close_cage"),
        "store": ("put_in_cage", "stow"),
        "retrieve": ("take_out",),
        "send_back": ("return_parcel", "ship_back"),
        "switch_on_lights": ("lights_on", "turn_on"),
        "scan": ("read_label", "inspect"),
        "check_gate": ("is_locked",),
        "peek_in": ("look_in",),
    },
)

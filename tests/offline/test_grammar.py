"""The instruction grammar: the scenes' own instructions, new phrasings and objects, rejections."""

from __future__ import annotations

import pytest

from nesyro.domains.household.domain import DARK, DOMAIN
from nesyro.domains.household.lexicon import LEXICON
from nesyro.envs.registry import make
from nesyro.offline.grammar import parse_instruction, tokenize, vocabulary
from nesyro.offline.lexicon import InstructionError, Lexicon, lexicon_for, plural
from nesyro.offline.writer import believed_state, candidates
from nesyro.symbolic.atoms import GLit
from nesyro.symbolic.belief import History
from nesyro.symbolic.goals import GoalItem, Know, Subgoal

SCENES = ("tabletop", "realworld")


def show(item: GoalItem) -> str:
    """Compact text for a goal item: ``relation/subject_type/count/category/target``."""
    if isinstance(item, Subgoal):
        return f"{item.relation}/{item.subject_type}/{item.count}/{item.category}/{item.target}"
    return str(item)


def scene(name: str, task: str | None = None, level: str = "complete", seed: int = 0):
    env = make(name)
    obs, _, _ = env.reset(seed, {"task": task or env.tasks()[0].id, "level": level})
    return env, History().add(obs).belief()


@pytest.mark.parametrize("scene_name", SCENES)
def test_scene_instructions_parse_to_their_task_goals(scene_name: str) -> None:
    env = make(scene_name)
    for task in env.tasks():
        obs, instruction, _ = env.reset(0, {"task": task.id, "level": "complete"})
        belief = History().add(obs).belief()
        parsed = parse_instruction(instruction, env.domain, env.objects, LEXICON)
        assert (DARK in parsed.hints) == task.forces(DARK), instruction
        assert not parsed.probe
        assert len(parsed.goal) == len(task.goal), instruction
        state = believed_state(env.domain, env.objects, belief)
        for got, want in zip(parsed.goal, task.goal, strict=True):
            assert isinstance(got, Subgoal), instruction
            count = got.count
            if count is None:  # a plural: every believed candidate
                count = len(candidates(env.domain, env.objects, state, got))
            assert (got.relation, got.subject_type, got.category, got.target, count) == (
                want.relation,
                want.subject_type,
                want.category,
                want.target,
                want.count,
            ), instruction


NEW_PHRASINGS = [
    ("tabletop", "put both tomatoes on the plate", ["at/item/2/tomato/plate"]),
    ("tabletop", "place tomato_3 onto the plate", ["at(tomato_3, plate)"]),
    ("tabletop", "open the top drawer", ["drawer_open(drawer_top)"]),
    ("tabletop", "pull the middle drawer open", ["drawer_open(drawer_middle)"]),
    ("tabletop", "throw trash_1 away", ["in_bin(trash_1, bin)"]),
    ("tabletop", "discard the piece of trash", ["in_bin/item/1/trash/bin"]),
    ("tabletop", "bring one die into the bottom drawer", ["in_drawer/item/1/die/drawer_bottom"]),
    ("tabletop", "switch on the light", ["lit()"]),
    ("tabletop", "turn the lamp on", ["lit()"]),
    ("realworld", "press the light switch", ["lit()"]),
    ("tabletop", "find out whether drawer_top is locked", ["know whether locked(drawer_top)"]),
    ("tabletop", "check if drawer_middle is locked", ["know whether locked(drawer_middle)"]),
    (
        "tabletop",
        "find out what tomato_2 really is",
        [
            "know whether is_a(tomato_2, die)",
            "know whether is_a(tomato_2, tomato)",
            "know whether is_a(tomato_2, trash)",
        ],
    ),
    (
        "tabletop",
        "inspect tomato_2",
        [
            "know whether is_a(tomato_2, die)",
            "know whether is_a(tomato_2, tomato)",
            "know whether is_a(tomato_2, trash)",
        ],
    ),
    ("tabletop", "look inside drawer_top", ["know whether empty(drawer_top)"]),
    ("tabletop", "find out what is in drawer_top", ["know whether empty(drawer_top)"]),
    ("realworld", "what's in the middle drawer?", ["know whether empty(drawer_middle)"]),
    ("tabletop", "check whether tomato_2 is a tomato", ["know whether is_a(tomato_2, tomato)"]),
    ("tabletop", "turn on the light", ["lit()"]),
    ("tabletop", "close drawer_top", ["not drawer_open(drawer_top)"]),
    ("tabletop", "shut the upper drawer", ["not drawer_open(drawer_top)"]),
    ("tabletop", "move all the tomatoes to the table", ["at/item/None/tomato/table"]),
    ("tabletop", "move 3 tomatoes onto the plate", ["at/item/3/tomato/plate"]),
    ("realworld", "put the dice in the box", ["at/item/None/die/box"]),
    ("realworld", "throw the paper cup away", ["in_bin(paper_cup, bin)"]),
    ("realworld", "drop both pieces of trash into the bin", ["in_bin/item/2/trash/bin"]),
    ("realworld", "put the tape on top of the box", ["at(tape, box)"]),
    (
        "tabletop",
        "Please move tomato_1 and tomato_3 onto the plate, then open drawer_bottom.",
        ["at(tomato_1, plate)", "at(tomato_3, plate)", "then", "drawer_open(drawer_bottom)"],
    ),
    ("tabletop", "In a dark room, open two drawers", ["drawer_open/drawer/2/None/None"]),
    (
        "tabletop",
        "find out whether locked(drawer_top); make lit() true",
        ["know whether locked(drawer_top)", "lit()"],
    ),
    (
        "tabletop",
        "check the locks of the drawers",
        [
            "know whether locked(drawer_bottom)",
            "know whether locked(drawer_middle)",
            "know whether locked(drawer_top)",
        ],
    ),
    ("tabletop", "is the room dark?", ["know whether lit()"]),
    ("tabletop", "open one of the drawers", ["drawer_open/drawer/1/None/None"]),
    ("tabletop", "open any drawer", ["drawer_open/drawer/1/None/None"]),
    ("tabletop", "put some tomatoes on the plate", ["at/item/None/tomato/plate"]),
    ("tabletop", "move 2 of the dice into the top drawer", ["in_drawer/item/2/die/drawer_top"]),
    (
        "tabletop",
        "look in drawer_bottom and then close it",
        ["know whether empty(drawer_bottom)", "then", "not drawer_open(drawer_bottom)"],
    ),
]


@pytest.mark.parametrize(("scene_name", "text", "want"), NEW_PHRASINGS)
def test_new_phrasings_and_objects(scene_name: str, text: str, want: list[str]) -> None:
    env, belief = scene(scene_name)
    parsed = parse_instruction(text, env.domain, env.objects, LEXICON, belief)
    assert [show(g) for g in parsed.goal] == want


def test_condition_hints_and_probe_flags() -> None:
    env, _ = scene("tabletop")
    assert parse_instruction("open a drawer in the dark", env.domain, env.objects).hints == (DARK,)
    lights_off = parse_instruction("open a drawer with the lights off", env.domain, env.objects)
    assert lights_off.hints == (DARK,)
    assert not parse_instruction("open a drawer in the room", env.domain, env.objects).hints
    assert parse_instruction("turn on the light", env.domain, env.objects).probe
    assert parse_instruction("check if drawer_top is locked", env.domain, env.objects).probe
    assert not parse_instruction("open drawer_top", env.domain, env.objects).probe
    mixed = parse_instruction("check if drawer_top is locked and open it", env.domain, env.objects)
    assert not mixed.probe


def test_probes_about_a_category_use_the_belief() -> None:
    env, belief = scene("tabletop", level="high")
    looks = sorted(
        a.args[0] for a in belief.true if a.predicate == "looks_like" and a.args[1] == "tomato"
    )
    parsed = parse_instruction("inspect the tomatoes", env.domain, env.objects, belief=belief)
    assert parsed.goal == tuple(Know(_is_a(x)) for x in looks)
    with pytest.raises(InstructionError, match="without a belief"):
        parse_instruction("inspect the tomatoes", env.domain, env.objects)


def _is_a(x: str):
    from nesyro.symbolic.atoms import Atom

    return Atom("is_a", (x, "tomato"))


def test_close_the_drawer_finds_the_open_one() -> None:
    env, belief = scene("tabletop")
    from nesyro.symbolic.atoms import Atom

    opened = belief.assume([GLit(Atom("drawer_open", ("drawer_middle",)))])
    parsed = parse_instruction("close the drawer", env.domain, env.objects, belief=opened)
    assert [show(g) for g in parsed.goal] == ["not drawer_open(drawer_middle)"]


REJECTED = [
    ("fly the tomatoes to the moon", "'fly' (word 1) is not a verb I know"),
    ("move two bananas onto the plate", "'bananas' (word 3) is not an object, category or kind"),
    ("move two tomatoes", "a destination after 'move two tomatoes'"),
    ("open tomato_1", "it is an item; 'open' works on drawers"),
    ("put the tomatoes into the box", "there is no box here (the surfaces are: plate, table)"),
    ("put tomato_1 into the drawer", "names no single drawer for tomato_1: say which"),
    ("move two tomatoes onto the plate quickly", "did not understand 'quickly' (word 7)"),
    ("put the tomatoes onto lamp_switch", "it is a switch, and things go onto or into"),
    ("turn on drawer_top", "cannot turn on 'drawer_top': 'turn on' works on a switch"),
    ("check drawer_top", "expected 'whether', 'if', 'what'"),
    ("move a tomatoes onto the plate", "use the singular after 'a'"),
    ("move two tomato onto the plate", "use the plural after 'two'"),
    ("put two of the tomato on the plate", "use the plural after 'two of the'"),
    ("find out whether drawer_top is purple", "did not understand 'purple' (word 6)"),
    ("find out whether holding(plate)", "plate is a surface, not an item"),
    ("open the shiny drawer", "'shiny' (word 3)"),
    ("   ", "empty instruction"),
    ("move tomato_1 @ the plate", "unexpected character '@'"),
]


@pytest.mark.parametrize(("text", "message"), REJECTED)
def test_rejected_inputs_say_which_word_and_what_is_understood(text: str, message: str) -> None:
    env, _ = scene("tabletop")
    with pytest.raises(InstructionError) as err:
        parse_instruction(text, env.domain, env.objects, LEXICON)
    msg = str(err.value)
    assert message in msg
    assert "\n" not in msg
    if "empty" not in message and "character" not in message:
        assert "understood here:" in msg


def test_unknown_verb_message_lists_the_verbs() -> None:
    env, _ = scene("tabletop")
    with pytest.raises(InstructionError, match=r"understood here: verbs move/put/place"):
        parse_instruction("juggle the dice", env.domain, env.objects)


def test_tokenizer_expands_contractions_and_drops_fillers() -> None:
    toks = tokenize("Please, what's in drawer_top? locked( drawer_top )", vocabulary(DOMAIN))
    assert [t.text for t in toks] == [
        ",",
        "what",
        "is",
        "in",
        "drawer_top",
        "?",
        "locked(drawer_top)",
    ]
    assert [t.kind for t in toks][-1] == "atom"


def test_plurals_and_lexicon_registry() -> None:
    assert plural("tomato") == "tomatoes"
    assert plural("box") == "boxes"
    assert plural("switch") == "switches"
    assert plural("die", {"die": "dice"}) == "dice"
    assert plural("drawer") == "drawers"
    assert lexicon_for(DOMAIN) is LEXICON
    LEXICON.check(DOMAIN)
    with pytest.raises(ValueError, match="unknown verb action 'boogie'"):
        Lexicon(verbs={"dance": "boogie"}).check(DOMAIN)
    with pytest.raises(ValueError, match="neither one of move, make, find_out nor a skill"):
        Lexicon(verbs={"dance": "Boogie!"})
    with pytest.raises(ValueError, match="unknown verb action 'fly'"):
        Lexicon(skill_aliases={"fly": ("soar",)}).check(DOMAIN)
    with pytest.raises(ValueError, match="condition 'foggy' states unknown"):
        Lexicon(conditions={"foggy": "not visible()"}).check(DOMAIN)


FREE_PHRASINGS = [
    "carry a pair of tomatoes over to the plate",
    "bring a couple of tomatoes to the plate",
    "please transfer two tomato items onto the plate",
    "take 2 tomatoes over onto the plate",
    "put two of the tomatoes on the plate",
]


@pytest.mark.parametrize("text", FREE_PHRASINGS)
def test_free_phrasings_parse_to_the_tasks_goal(text: str) -> None:
    """``--instruction`` phrasings: the same goal as the task's own instruction."""
    env = make("tabletop")
    task = next(t for t in env.tasks() if t.id == "relocation-tomatoes")
    obs, _, _ = env.reset(0, {"task": task.id, "level": "high"})
    parsed = parse_instruction(text, env.domain, env.objects, belief=History().add(obs).belief())
    key = [(g.relation, g.subject_type, g.count, g.category, g.target) for g in parsed.goal]
    assert key == [(g.relation, g.subject_type, g.count, g.category, g.target) for g in task.goal]
    assert not parsed.hints and not parsed.probe


def test_the_grammar_imports_no_domain() -> None:
    """The generic layer names no domain: the household words come in by registration."""
    from pathlib import Path

    import nesyro.offline.grammar as grammar
    import nesyro.offline.lexicon as lexicon

    for module in (grammar, lexicon):
        source = Path(str(module.__file__)).read_text(encoding="utf-8")
        assert "nesyro.domains" not in source and "household" not in source

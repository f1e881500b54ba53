"""Plain paraphrases of the household scenes' own instructions, written for this test (not
taken from the scenes): the offline writer's grammar must read at least 90 % of them to the
goal the scene's instruction has, and say in one line why it refuses the rest."""

from __future__ import annotations

from nesyro.envs.registry import make
from nesyro.offline.grammar import parse_instruction
from nesyro.offline.lexicon import InstructionError
from nesyro.offline.writer import believed_state, candidates
from nesyro.symbolic.belief import History
from nesyro.symbolic.goals import Subgoal

PARAPHRASES: dict[tuple[str, str], list[str]] = {
    ("tabletop", "relocation-tomatoes"): [
        "Put two tomatoes on the plate",
        "Place a pair of tomatoes onto the plate",
        "Move 2 tomatoes to the plate",
        "Could you move two tomatoes onto the plate?",
        "Please put two of the tomatoes on the plate",
        "Two tomatoes onto the plate, please",
        "Take two tomatoes and put them on the plate",
        "In the kitchen, move two tomatoes onto the plate",
        "Get any two tomatoes onto the plate",
        "Transfer two tomatoes to the plate",
    ],
    ("tabletop", "relocation-trash"): [
        "Throw the trash into the bin",
        "Put the rubbish in the bin",
        "Move the trash to the bin",
        "Please put the trash in the bin",
        "Drop the trash into the wastebasket",
        "Place the garbage into the bin",
        "Take the trash and put it in the bin",
        "Get the trash into the bin",
    ],
    ("tabletop", "interaction-one"): [
        "Open one drawer",
        "Pull a drawer open",
        "Please open any drawer",
        "Open one of the drawers",
        "Can you open a drawer?",
        "Open a single drawer",
        "Get a drawer open",
    ],
    ("tabletop", "interaction-two"): [
        "Open 2 drawers",
        "Open any two drawers",
        "Pull two drawers open",
        "Please open two of the drawers",
        "Open a pair of drawers",
    ],
    ("tabletop", "auxiliary-tomatoes"): [
        "In a dark room, move two tomatoes onto the plate",
        "The room is dark: put two tomatoes on the plate",
        "Move two tomatoes onto the plate; the room is dark",
        "Put two tomatoes on the plate in the dark",
    ],
    ("tabletop", "auxiliary-drawer"): [
        "In a dark room, open a drawer",
        "The room is dark; open a drawer",
        "Open a drawer in the dark",
    ],
    ("tabletop", "longhorizon-die"): [
        "Put a die into the drawer",
        "Place one die in a drawer",
        "Move a single die into a drawer",
        "Put one of the dice in the drawer",
        "Please put a die in a drawer",
    ],
    ("realworld", "relocation-die"): [
        "Put a die in the drawer",
        "Could you place one die into a drawer?",
        "Move a single die into the drawer",
        "Drop a die into a drawer",
    ],
    ("realworld", "relocation-dice"): [
        "Put the dice into the drawers",
        "Move both dice into drawers",
        "Place two dice in the drawers",
    ],
    ("realworld", "interaction-two"): [
        "Open two of the drawers",
        "Pull open two drawers",
        "Can you open two drawers?",
    ],
    ("realworld", "auxiliary-die"): [
        "The lights are off; put a die into the drawer",
        "In the dark, place a die in a drawer",
        "With the lights off, move a die into the drawer",
    ],
    ("tabletop", "longhorizon-dice"): [
        "Put the dice in the drawers",
        "Move two dice into the drawers",
        "Place both dice into drawers",
        "Put 2 dice into drawers",
    ],
}

#: What the grammar does not read yet: a clause without a verb, a pronoun standing for what an
#: earlier clause picked up, a verb whose particle says the goal ("get ... open").
KNOWN_REFUSALS = {
    "Two tomatoes onto the plate, please",
    "Take two tomatoes and put them on the plate",
    "Take the trash and put it in the bin",
    "Get a drawer open",
}


def _read(scene: str, task_id: str, text: str):
    env = make(scene)
    obs, _, _ = env.reset(0, {"task": task_id, "level": "complete"})
    task = env.task(task_id)
    state = believed_state(env.domain, env.objects, History().add(obs).belief())
    parsed = parse_instruction(text, env.domain, env.objects)
    got = []
    for g in parsed.goal:
        assert isinstance(g, Subgoal), (text, g)
        count = g.count if g.count is not None else len(
            candidates(env.domain, env.objects, state, g))
        got.append((g.relation, g.subject_type, g.category, g.target, count))
    want = [(w.relation, w.subject_type, w.category, w.target, w.count) for w in task.goal]
    dark = any(str(h) == "not lit()" for h in parsed.hints)
    return got == want and dark == bool(task.forced)


def test_at_least_ninety_percent_of_plain_paraphrases_read_as_their_task() -> None:
    read, refused, wrong = [], [], []
    for (scene, task_id), texts in PARAPHRASES.items():
        for text in texts:
            try:
                (read if _read(scene, task_id, text) else wrong).append(text)
            except InstructionError as e:
                assert "\n" not in str(e)  # one line, naming the word at fault
                refused.append(text)
    total = len(read) + len(refused) + len(wrong)
    assert total >= 40
    assert not wrong, wrong  # a refusal is honest; a wrong goal is not
    assert set(refused) == KNOWN_REFUSALS
    assert len(read) / total >= 0.9, (len(read), total)

"""The offline writer on a domain it was never written for: a small kitchen with its own names
for identity (``kind_of``), appearance (``resembles``) and categories (type ``kind``), no
lexicon at first. Its instructions parse from the domain's own words (skill, type, predicate
and object names, skill docs), the code written for them passes the verifier and does the
task, and a lexicon registered for the domain adds synonyms without the grammar knowing it."""

from __future__ import annotations

import pytest

from nesyro.offline.grammar import parse_instruction, vocabulary
from nesyro.offline.lexicon import InstructionError, Lexicon, lexicon_for, register_lexicon
from nesyro.offline.writer import OfflineWriter
from nesyro.policy.parse import parse_policy
from nesyro.policy.writer import WriteRequest
from nesyro.symbolic.atoms import Atom, GLit, Obj, lit
from nesyro.symbolic.belief import Belief
from nesyro.symbolic.domain import Conventions, Domain, Predicate, Skill, TypeDef
from nesyro.symbolic.goals import Know, Subgoal, satisfied_by
from nesyro.symbolic.planner import FastDownward
from nesyro.symbolic.spec import TaskSpec
from nesyro.symbolic.verify import verify


def L(*texts: str):
    return tuple(lit(t) for t in texts)


KITCHEN = Domain(
    "test-kitchen",
    (
        TypeDef("spot", doc="somewhere a utensil can be"),
        TypeDef("counter", "spot", "a worktop"),
        TypeDef("sink", "spot", "the sink"),
        TypeDef("utensil", doc="a small tool"),
        TypeDef("appliance", doc="a machine that can run"),
        TypeDef("cupboard", doc="a cupboard with a door"),
        TypeDef("tap", doc="a water tap"),
        TypeDef("wall_switch", doc="a switch on the wall"),
        TypeDef("kind", doc="what a utensil really is"),
    ),
    (
        Predicate("lies_on", (("?u", "utensil"), ("?c", "counter")), "u lies on counter c"),
        Predicate("soaking", (("?u", "utensil"), ("?s", "sink")), "u soaks in sink s"),
        Predicate("holding", (("?u", "utensil"),), "the hand holds u"),
        Predicate("hand_free", (), "the hand holds nothing"),
        Predicate("running", (("?a", "appliance"),), "appliance a is running"),
        Predicate("ajar", (("?c", "cupboard"),), "the door of cupboard c is open"),
        Predicate("flowing", (("?t", "tap"),), "water flows from tap t"),
        Predicate("bright", (), "the kitchen is brightly lit", hidden=True, assume=True),
        Predicate("resembles", (("?u", "utensil"), ("?k", "kind")), "u looks like a k"),
        Predicate(
            "kind_of",
            (("?u", "utensil"), ("?k", "kind")),
            "u really is a k",
            hidden=True,
            assume="resembles",
        ),
    ),
    (
        Skill(
            "grab",
            (("?u", "utensil"), ("?c", "counter")),
            "Take utensil u from counter c.",
            pre=L("lies_on(?u, ?c)", "hand_free()"),
            effects=L("holding(?u)", "not lies_on(?u, ?c)", "not hand_free()"),
        ),
        Skill(
            "set_down",
            (("?u", "utensil"), ("?c", "counter")),
            "Lay the held utensil u on counter c.",
            pre=L("holding(?u)"),
            effects=L("lies_on(?u, ?c)", "not holding(?u)", "hand_free()"),
        ),
        Skill(
            "drop_in",
            (("?u", "utensil"), ("?s", "sink")),
            "Drop the held utensil u into sink s to soak.",
            pre=L("holding(?u)"),
            effects=L("soaking(?u, ?s)", "not holding(?u)", "hand_free()"),
        ),
        Skill(
            "switch_on",
            (("?a", "appliance"),),
            "Start appliance a.",
            pre=L("hand_free()"),
            effects=L("running(?a)"),
        ),
        Skill("open_cupboard", (("?c", "cupboard"),), "Open cupboard c.", effects=L("ajar(?c)")),
        Skill("open_tap", (("?t", "tap"),), "Open tap t.", effects=L("flowing(?t)")),
        Skill(
            "turn_on_lamp",
            (("?w", "wall_switch"),),
            "Flip wall switch w: the ceiling lamp comes on.",
            effects=L("bright()"),
            probe_safe=True,
        ),
        Skill(
            "examine",
            (("?u", "utensil"),),
            "Look closely at utensil u to tell what it really is.",
            senses=L("kind_of(?u, ?k)"),
            probe_safe=True,
        ),
    ),
    constants=(Obj("fork", "kind"), Obj("knife", "kind"), Obj("spoon", "kind")),
    conventions=Conventions(identity="kind_of", appearance="resembles", category_type="kind"),
)

OBJECTS = (
    Obj("worktop", "counter"),
    Obj("side_counter", "counter"),
    Obj("basin", "sink"),
    Obj("stove", "appliance"),
    Obj("kettle", "appliance"),
    Obj("high_cupboard", "cupboard"),
    Obj("cold_tap", "tap"),
    Obj("door_switch", "wall_switch"),
    Obj("fork_1", "utensil"),
    Obj("fork_2", "utensil"),
    Obj("knife_1", "utensil"),
    Obj("spoon_1", "utensil"),
)

_WHERE = {"fork_1": "worktop", "fork_2": "worktop", "knife_1": "side_counter", "spoon_1": "worktop"}
_KIND = {"fork_1": "fork", "fork_2": "fork", "knife_1": "knife", "spoon_1": "spoon"}


def belief() -> Belief:
    """What the robot sees: where the utensils lie and what each resembles (not what it is)."""
    true = {Atom("hand_free", ())}
    true |= {Atom("lies_on", (u, c)) for u, c in _WHERE.items()}
    true |= {Atom("resembles", (u, k)) for u, k in _KIND.items()}
    closed = {p for p in KITCHEN.predicate_names if p != "kind_of"}
    return Belief.complete(frozenset(true), closed)


def truth() -> frozenset[Atom]:
    b = belief()
    return frozenset(b.true | {Atom("kind_of", (u, k)) for u, k in _KIND.items()})


def show(item) -> str:
    if isinstance(item, Subgoal):
        return f"{item.relation}/{item.subject_type}/{item.count}/{item.category}/{item.target}"
    return str(item)


PARSES = [
    ("turn on the stove", ["running(stove)"]),
    ("switch the kettle on", ["running(kettle)"]),
    ("switch on the stove and the kettle", ["running(stove)", "running(kettle)"]),
    ("put a fork utensil in the basin", ["soaking/utensil/1/fork/basin"]),
    ("drop two forks in the sink", ["soaking/utensil/2/fork/basin"]),
    ("move a pair of forks onto the side counter", ["lies_on/utensil/2/fork/side_counter"]),
    ("set knife_1 down on the worktop", ["lies_on(knife_1, worktop)"]),
    ("put fork_1 down on the worktop", ["lies_on(fork_1, worktop)"]),
    ("grab spoon_1", ["holding(spoon_1)"]),
    (
        "examine knife_1",
        [
            "know whether kind_of(knife_1, fork)",
            "know whether kind_of(knife_1, knife)",
            "know whether kind_of(knife_1, spoon)",
        ],
    ),
    ("find out whether fork_2 is a fork", ["know whether kind_of(fork_2, fork)"]),
    ("check whether the kettle is running", ["know whether running(kettle)"]),
    ("put all the spoons into the basin", ["soaking/utensil/None/spoon/basin"]),
    ("open the cupboard", ["ajar(high_cupboard)"]),
    ("turn on the lamp", ["bright()"]),
    ("start the kettle", ["running(kettle)"]),
    ("lay knife_1 on the worktop", ["lies_on(knife_1, worktop)"]),
    ("flip the door switch", ["bright()"]),
    ("turn the stove on and switch on the lamp", ["running(stove)", "bright()"]),
    ("open the cold tap and then open the cupboard",
     ["flowing(cold_tap)", "then", "ajar(high_cupboard)"]),
]


@pytest.mark.parametrize(("text", "want"), PARSES)
def test_instructions_parse_from_the_domains_own_names(text: str, want: list[str]) -> None:
    parsed = parse_instruction(text, KITCHEN, OBJECTS, belief=belief())
    assert [show(g) for g in parsed.goal] == want


def test_the_probe_flag_follows_the_skills() -> None:
    assert parse_instruction("examine fork_1", KITCHEN, OBJECTS).probe
    assert not parse_instruction("turn on the stove", KITCHEN, OBJECTS).probe
    assert parse_instruction("turn on the lamp", KITCHEN, OBJECTS).probe


REJECTED = [
    ("turn on fork_1", "it is a utensil; 'turn on' works on appliances"),
    ("put the stove in the basin", "it is an appliance, not a utensil"),
    ("put fork_1 onto the stove", "it is an appliance, and things go onto or into"),
    ("examine the stove", "'examine' works on a utensil"),
    ("fry the forks", "'fry' (word 1) is not a verb I know"),
    ("move two tomatoes onto the worktop", "'tomatoes' (word 3) is not an object, category"),
    ("drop a pair of fork into the basin", "use the plural after 'of'"),
]


@pytest.mark.parametrize(("text", "message"), REJECTED)
def test_rejections_are_worded_in_the_domains_terms(text: str, message: str) -> None:
    with pytest.raises(InstructionError) as err:
        parse_instruction(text, KITCHEN, OBJECTS, belief=belief())
    assert message in str(err.value)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    "text",
    [
        "turn on the stove",
        "put a fork utensil in the basin",
        "drop two forks in the sink and then turn on the kettle",
        "move a pair of forks onto the side counter",
        "find out whether knife_1 is a knife",
    ],
)
def test_written_code_passes_the_verifier_and_does_the_task(
    planner: FastDownward, text: str
) -> None:
    b = belief()
    result = OfflineWriter(planner).write(WriteRequest(text, KITCHEN, OBJECTS, b))
    names = [o.name for o in (*KITCHEN.constants, *OBJECTS)]
    calls = parse_policy(result.code, KITCHEN.skill_arities(), names).calls
    spec = TaskSpec.parse_json(result.spec_json)
    v = verify(KITCHEN, OBJECTS, b, spec, calls)
    assert v.ok, (text, result.code, v.feedback())
    state = truth()
    for c in calls:
        g = KITCHEN.ground(c.skill, c.args, OBJECTS)
        assert all(p.holds(state) for p in g.pre), (text, str(c))
        state = frozenset(
            (state - {e.atom for e in g.effects if not e.positive})
            | {e.atom for e in g.effects if e.positive}
        )
    goal = parse_instruction(text, KITCHEN, OBJECTS, belief=b).goal
    for item in goal:
        if isinstance(item, Know):
            assert any(c.skill == "examine" for c in calls), result.code
        elif isinstance(item, GLit):
            assert item.holds(state), (text, result.code)
        elif isinstance(item, Subgoal):
            assert len(satisfied_by(KITCHEN, item, state, OBJECTS)) >= item.count, result.code


def test_a_registered_lexicon_adds_synonyms() -> None:
    assert lexicon_for(KITCHEN) == Lexicon()
    with pytest.raises(InstructionError, match=r"'rinse' .* is not a verb"):
        parse_instruction("rinse fork_1 in the basin", KITCHEN, OBJECTS)
    words = Lexicon(
        verbs={"rinse": "drop_in", "fire up": "switch_on"},
        nouns={"hob": "appliance"},
        adjectives={"left": "worktop"},
    )
    register_lexicon(KITCHEN.name, words)
    try:
        got = parse_instruction("rinse fork_1 in the basin, fire up the stove", KITCHEN, OBJECTS)
        assert [show(g) for g in got.goal] == ["soaking(fork_1, basin)", "running(stove)"]
        got = parse_instruction("put spoon_1 on the left counter", KITCHEN, OBJECTS)
        assert [show(g) for g in got.goal] == ["lies_on(spoon_1, worktop)"]
        assert vocabulary(KITCHEN).verbs["rinse"] == "drop_in"
    finally:
        register_lexicon(KITCHEN.name, Lexicon())


def test_orders_in_an_instruction_become_goal_stages() -> None:
    """"then" / "before you" put what follows later, "after you" puts it first (BabyAI's "a
    after you b" is b, then a); "and" stays a conjunction."""
    b = belief()

    def read(text: str) -> list[str]:
        return [show(g) for g in parse_instruction(text, KITCHEN, OBJECTS, belief=b).goal]

    assert read("open the cupboard after you turn on the stove") == [
        "running(stove)", "then", "ajar(high_cupboard)"]
    assert read("open the cupboard before you turn on the stove") == [
        "ajar(high_cupboard)", "then", "running(stove)"]
    assert read("open the cupboard and turn on the stove") == [
        "ajar(high_cupboard)", "running(stove)"]


def test_the_verifier_holds_the_written_code_to_the_stated_order(planner: FastDownward) -> None:
    """The writer plans an ordered goal stage by stage and its spec orders the stages' calls:
    the code does the kettle first, and the same calls the other way round fail Z3."""
    text = "turn on the kettle, then open the cupboard"
    b = belief()
    result = OfflineWriter(planner).write(WriteRequest(text, KITCHEN, OBJECTS, b))
    names = [o.name for o in (*KITCHEN.constants, *OBJECTS)]
    calls = parse_policy(result.code, KITCHEN.skill_arities(), names).calls
    spec = TaskSpec.parse_json(result.spec_json)
    kettle = next(i for i, c in enumerate(calls) if "kettle" in c.args)
    cupboard = next(i for i, c in enumerate(calls) if "high_cupboard" in c.args)
    assert kettle < cupboard, result.code
    assert verify(KITCHEN, OBJECTS, b, spec, calls).ok
    swapped = list(calls)
    swapped[kettle], swapped[cupboard] = swapped[cupboard], swapped[kettle]
    v = verify(KITCHEN, OBJECTS, b, spec, swapped)
    assert not v.ok and "order" in v.feedback(), v.feedback()
    # the same instruction with "and" has no order to break
    plain = OfflineWriter(planner).write(
        WriteRequest("turn on the kettle and open the cupboard", KITCHEN, OBJECTS, b))
    assert verify(KITCHEN, OBJECTS, b, TaskSpec.parse_json(plain.spec_json), swapped).ok

"""The household's single-skill demo library: packaged data, reproducibility, format and
retrieval."""

from __future__ import annotations

import importlib
import json
import re
from collections import Counter

import pytest

from nesyro.agent import demos as demos_mod
from nesyro.agent.demo_gen import demos_path, focus_types, generate_demos
from nesyro.agent.demos import (
    FIELDS,
    Demo,
    DemoRetriever,
    call_facts,
    contradicted,
    demo_query,
    dumps,
    tokenize,
)
from nesyro.agent.demos import load_commonsense as _load_commonsense
from nesyro.agent.demos import load_demos as _load_demos
from nesyro.agent.demos import load_generated as _load_generated
from nesyro.domains.household.domain import DOMAIN
from nesyro.envs.registry import make
from nesyro.symbolic.belief import History
from nesyro.symbolic.calls import SkillCall

ALWAYS_SUCCEEDS = {s.name for s in DOMAIN.skills if not s.pre and not s.hazards}
SCENES = ("realworld", "tabletop")  # the scenes the household's demonstrations are walked on


def load_generated() -> tuple[Demo, ...]:
    return _load_generated("tabletop")


def load_commonsense() -> tuple[Demo, ...]:
    return _load_commonsense("tabletop")


def load_demos() -> tuple[Demo, ...]:
    return _load_demos("tabletop")


def source_data_path():  # type: ignore[no-untyped-def]
    return demos_path(SCENES)
_LITERAL = re.compile(r"^(not |unknown )?[a-z][a-z0-9_]*\([a-z0-9_, ]*\)$")


@pytest.fixture(scope="module")
def library() -> tuple[Demo, ...]:
    return load_demos()


@pytest.fixture(scope="module")
def retriever(library: tuple[Demo, ...]) -> DemoRetriever:
    return DemoRetriever(library)


def _open_drawer_query() -> str:
    return demo_query(
        "open_drawer(drawer_top)",
        [
            "not drawer_open(drawer_top)",
            "hand_empty()",
            "not broken(drawer_top)",
            "lit()",
            "unknown locked(drawer_top)",
        ],
    )


# -- the packaged library ---------------------------------------------------------------------
def test_packaged_library_covers_every_skill_with_both_outcomes(library: tuple[Demo, ...]) -> None:
    assert len(library) >= 400
    by_skill = Counter((d.skill, d.success) for d in load_generated())
    for skill in DOMAIN.skill_names:
        assert by_skill[skill, True] > 0, f"{skill} has no successful demo"
        if skill not in ALWAYS_SUCCEEDS:
            assert by_skill[skill, False] > 0, f"{skill} has no failed demo"
            share = by_skill[skill, False] / (by_skill[skill, False] + by_skill[skill, True])
            assert share >= 0.3, f"{skill}: only {share:.0%} failures"
    assert {"turn_on_light"} == ALWAYS_SUCCEEDS
    assert {d.skill for d in library} == set(DOMAIN.skill_names)


def test_library_has_no_duplicates_and_is_sorted(library: tuple[Demo, ...]) -> None:
    assert len(set(library)) == len(library)
    for part in (load_generated(), load_commonsense()):
        assert list(part) == sorted(part, key=Demo.sort_key)


def test_regenerating_gives_the_packaged_bytes() -> None:
    """The data is a pure function of the domain: a domain change must come with --write."""
    packaged = source_data_path().read_bytes()
    regenerated = dumps(generate_demos(SCENES)).encode("utf-8")
    assert regenerated == packaged, (
        "run python -m nesyro.agent.demo_gen --env realworld --env tabletop --write"
    )


def test_every_household_env_shares_one_library() -> None:
    assert {_load_demos(e) for e in ("tabletop", "realworld", "mujoco-tabletop")} == {
        load_demos()
    }
    assert focus_types(DOMAIN) == ("item", "drawer")


def test_every_call_includes_sensing_and_hazard_outcomes(library: tuple[Demo, ...]) -> None:
    notes = {d.note for d in library}
    for skill in DOMAIN.skills:
        for hazard in skill.hazards:
            assert hazard.message in notes, f"no demo of {skill.name}'s hazard"
    sensed = [d for d in load_generated()
              if d.skill in ("inspect", "check_lock", "look_in") and d.success]
    assert sensed and all(d.note.startswith("succeeded; sensed ") for d in sensed)


# -- format ---------------------------------------------------------------------------------
def test_demo_has_the_papers_four_fields(library: tuple[Demo, ...]) -> None:
    assert FIELDS == ("initial_observation", "action", "post_observation", "success")
    record = library[0].to_json()
    assert set(FIELDS) <= set(record)
    assert set(record) == {*FIELDS, "skill", "note"}
    for line in source_data_path().read_text(encoding="utf-8").splitlines()[:20]:
        assert set(json.loads(line)) == set(record)


def test_json_round_trip_and_literal_syntax(library: tuple[Demo, ...]) -> None:
    for demo in library:
        assert Demo.from_json(json.loads(json.dumps(demo.to_json()))) == demo
        assert demo.action.startswith(f"{demo.skill}(")
        for literal in (*demo.initial_observation, *demo.post_observation):
            assert _LITERAL.match(literal), literal


def test_from_json_names_what_is_missing() -> None:
    with pytest.raises(ValueError, match="post_observation"):
        Demo.from_json({"skill": "pick", "action": "pick(a, b)", "initial_observation": []})


def test_text_is_one_compact_paragraph(library: tuple[Demo, ...]) -> None:
    demo = next(d for d in library if d.skill == "open_drawer" and not d.success)
    text = demo.text()
    assert "\n" not in text
    assert text.startswith("before: ")
    assert f"; action: {demo.action}; after: " in text
    assert "; success: false; note: " in text


def test_hazard_demo_records_failure_and_the_hazard_note(library: tuple[Demo, ...]) -> None:
    message = DOMAIN.skill("open_drawer").hazards[0].message
    hazards = [d for d in library if d.skill == "open_drawer" and d.note == message]
    assert hazards
    for demo in hazards:
        assert demo.success is False
        drawer = demo.action[len("open_drawer(") : -1]
        assert f"not broken({drawer})" in demo.initial_observation
        assert f"broken({drawer})" in demo.post_observation
    # the telling case: acting on an unknown lock
    assert any("unknown locked(drawer_top)" in d.initial_observation for d in hazards)


def test_demo_matches_a_live_transition(library: tuple[Demo, ...]) -> None:
    """A packaged demo is exactly what the env and the folded belief report for that call."""
    env = make("tabletop")
    for seed in range(20):
        obs, _, info = env.reset(seed, {"task": "interaction-one", "level": "high"})
        drawer = next(a.args[0] for a in sorted(env.state) if a.predicate == "locked")
        if f"lock of {drawer}" in info["hidden"]:
            break
    else:
        pytest.fail("no seed hides the locked drawer's lock")
    history = History().add(obs)
    ground = env.domain.ground("open_drawer", (drawer,), env.objects)
    before = call_facts(env.domain, env.objects, history.belief(), ground)
    obs, info = env.step(SkillCall("open_drawer", (drawer,)))
    after = call_facts(env.domain, env.objects, history.add(obs).belief(), ground)
    assert info["hazard"] and f"unknown locked({drawer})" in before
    live = Demo("open_drawer", f"open_drawer({drawer})", before, after, False, info["hazard"])
    assert live in set(library)


# -- retrieval --------------------------------------------------------------------------------
def test_tokenizer_splits_compound_names() -> None:
    tokens = tokenize("not open_drawer(drawer_top), unknown locked(drawer_top)")
    for token in ("not", "unknown", "open_drawer", "open", "drawer", "drawer_top", "top"):
        assert token in tokens
    assert "not:open_drawer" in tokens and "unknown:locked" in tokens
    assert tokenize("Pick(Tomato_1)") == tokenize("pick(tomato_1)")


def test_retrieval_prefers_same_skill_and_the_unknown_lock(retriever: DemoRetriever) -> None:
    found = retriever.retrieve("open_drawer", _open_drawer_query(), k=3)
    assert len(found) == 3
    assert all(d.skill == "open_drawer" for d in found)
    assert any("unknown locked(drawer_top)" in d.initial_observation for d in found)
    assert "unknown locked(drawer_top)" in found[0].initial_observation
    assert "drawer_top" in found[0].action


def test_retrieval_is_deterministic(library: tuple[Demo, ...], retriever: DemoRetriever) -> None:
    query = _open_drawer_query()
    again = DemoRetriever(tuple(reversed(library)))
    assert retriever.retrieve("open_drawer", query, 5) == again.retrieve("open_drawer", query, 5)
    # ties (a query sharing no word with any demo) are broken by the library's order
    assert retriever.retrieve("pick", "zzz", 3) == tuple(
        [d for d in retriever.demos if d.skill == "pick"][:3]
    )


def test_retrieval_falls_back_to_other_skills(retriever: DemoRetriever) -> None:
    n_light = sum(d.skill == "turn_on_light" for d in retriever.demos)
    found = retriever.retrieve("turn_on_light", "turn_on_light(lamp_switch) not lit()", n_light + 2)
    assert len(found) == n_light + 2
    assert all(d.skill == "turn_on_light" for d in found[:n_light])
    assert len(set(found)) == len(found)
    assert len(retriever.retrieve("fly", "fly(drone)", 3)) == 3
    assert retriever.retrieve("pick", "pick(tomato_1, table)", 0) == ()


def test_missing_bm25s_says_how_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    real = importlib.import_module

    def fake(name: str, *args: object) -> object:
        if name == "bm25s":
            raise ImportError("No module named 'bm25s'")
        return real(name, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(demos_mod.importlib, "import_module", fake)
    with pytest.raises(RuntimeError, match="pip install bm25s"):
        DemoRetriever(())


# -- common sense -----------------------------------------------------------------------------
def test_commonsense_demos_are_on_objects_of_no_scene() -> None:
    names = {o.name for scene in ("tabletop", "realworld") for o in _objects(scene)}
    for demo in load_commonsense():
        args = demo.action[demo.action.index("(") + 1 : -1].split(", ")
        assert not set(args) & names, demo.action


def _objects(scene: str) -> tuple:
    env = make(scene)
    env.reset(0)
    return env.objects


def test_a_simulated_dark_grasp_success_is_overruled_by_common_sense() -> None:
    dark = Demo("pick", "pick(tomato_1, table)",
                ("at(tomato_1, table)", "hand_empty()", "not holding(tomato_1)", "not lit()"),
                (), True, "succeeded")
    lit = Demo("pick", "pick(tomato_1, table)",
               ("at(tomato_1, table)", "hand_empty()", "not holding(tomato_1)", "lit()"),
               (), True, "succeeded")
    common = load_commonsense()
    assert contradicted(dark, common, ("tomato", "trash", "die"))
    assert not contradicted(lit, common, ("tomato", "trash", "die"))
    # so the packaged library shows no grasp in the dark that succeeded
    assert not [d for d in load_demos() if d.skill == "pick" and d.success
                and "not lit()" in d.initial_observation]


def test_call_facts_show_light_liquid_and_lock() -> None:
    env = make("realworld")
    obs, _, _ = env.reset(3, {"task": "auxiliary-die", "level": "high"})
    belief = History().add(obs).belief()
    g = env.domain.ground("pick", ("paper_cup", "table"), env.objects)
    facts = call_facts(env.domain, env.objects, belief, g)
    assert "unknown lit()" in facts or "not lit()" in facts
    assert "has_liquid(paper_cup)" in facts
    g = env.domain.ground("open_drawer", ("drawer_top",), env.objects)
    facts = call_facts(env.domain, env.objects, belief, g)
    assert any(f.endswith("locked(drawer_top)") for f in facts)


def test_contrastive_retrieval_is_balanced_and_finds_the_dark_grasp(
    retriever: DemoRetriever,
) -> None:
    facts = ["at(tomato_1, table)", "hand_empty()", "not holding(tomato_1)", "not lit()"]
    found = retriever.retrieve_contrastive("pick", "pick(tomato_1, table)", facts, 2)
    assert sum(d.success for d in found) == 2 and sum(not d.success for d in found) == 2
    assert any("not lit()" in d.initial_observation and not d.success for d in found)

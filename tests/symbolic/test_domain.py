from __future__ import annotations

import dataclasses

import pytest

from nesyro.domains.household.domain import DOMAIN, L
from nesyro.symbolic.atoms import Atom, Obj, lit
from nesyro.symbolic.belief import Belief
from nesyro.symbolic.domain import Domain, DomainError, Hazard, Predicate, Skill, TypeDef
from nesyro.symbolic.goals import Know, Subgoal
from nesyro.symbolic.pddl import domain_pddl, plan_calls, planning_task
from nesyro.symbolic.planner import PlanFound, Unsolvable

OBJS = (
    Obj("box_a", "item"),
    Obj("drawer_top", "drawer"),
    Obj("table", "surface"),
    Obj("sw", "switch"),
)


def _with(**changes: object) -> Domain:
    return dataclasses.replace(DOMAIN, **changes)


@pytest.mark.parametrize(
    ("skill", "match"),
    [
        (Skill("s", (("?d", "drawer"),), "", pre=L("nosuch(?d)")), "unknown predicate 'nosuch'"),
        (Skill("s", (("?d", "drawer"),), "", pre=L("locked(?d, ?d)")), "has 2 arguments"),
        (Skill("s", (("?d", "drawer"),), "", effects=L("locked(?x)")), "not a parameter"),
        (Skill("s", (("?o", "item"),), "", pre=L("locked(?o)")), "expects a drawer"),
        (Skill("s", (("?d", "widget"),), ""), "declared type"),
        (
            Skill(
                "s",
                (("?d", "drawer"),),
                "",
                probe_safe=True,
                hazards=(Hazard(lit("locked(?d)"), (), "x"),),
            ),
            "cannot be probe-safe",
        ),
        (Skill("Bad-Name", (), ""), "not valid"),
    ],
)
def test_malformed_skills_are_rejected_with_a_message(skill: Skill, match: str) -> None:
    with pytest.raises(DomainError, match=match):
        _with(skills=(*DOMAIN.skills, skill))


def test_malformed_types_and_predicates_are_rejected() -> None:
    with pytest.raises(DomainError, match="unknown parent"):
        _with(types=(TypeDef("a", "b"),))
    with pytest.raises(DomainError, match="declared twice"):
        _with(predicates=(*DOMAIN.predicates, DOMAIN.predicates[0]))
    with pytest.raises(DomainError, match="same parameter types"):
        _with(predicates=(*DOMAIN.predicates, Predicate("p", (("?d", "drawer"),), assume="at")))


def test_grounding_checks_objects_and_types() -> None:
    g = DOMAIN.ground("open_drawer", ["drawer_top"], OBJS)
    assert g.safety[0].atom == Atom("locked", ("drawer_top",)) and not g.safety[0].positive
    with pytest.raises(DomainError, match="unknown object 'drawer_x'"):
        DOMAIN.ground("open_drawer", ["drawer_x"], OBJS)
    with pytest.raises(DomainError, match="must be a drawer"):
        DOMAIN.ground("open_drawer", ["box_a"], OBJS)
    with pytest.raises(DomainError, match="takes 1 arguments"):
        DOMAIN.ground("open_drawer", [], OBJS)
    with pytest.raises(DomainError, match="available skills"):
        DOMAIN.ground("fly", [], OBJS)
    inspect = DOMAIN.ground("inspect", ["box_a"], OBJS)
    assert set(inspect.senses) == {Atom("is_a", ("box_a", c)) for c in ("die", "tomato", "trash")}


def test_transition_precondition_failure_hazard_and_success() -> None:
    closed = frozenset({Atom("hand_empty"), Atom("lit"), Atom("locked", ("drawer_top",))})
    g = DOMAIN.ground("open_drawer", ["drawer_top"], OBJS)
    out = DOMAIN.apply(closed, g)
    assert not out.success and out.hazard and Atom("broken", ("drawer_top",)) in out.state
    dark = frozenset({Atom("hand_empty")})
    out = DOMAIN.apply(dark, g)
    assert not out.success and out.hazard is None and out.state == dark
    assert "lit()" in out.message
    ok = DOMAIN.apply(frozenset({Atom("hand_empty"), Atom("lit")}), g)
    assert ok.success and Atom("drawer_open", ("drawer_top",)) in ok.state


def test_generated_pddl_is_accepted_and_unknowns_are_not_assumed(planner) -> None:
    text = domain_pddl(DOMAIN)
    assert "(:action open_drawer" in text and "(not_locked ?d)" in text
    goal = (Subgoal("drawer_open", "drawer", 1),)
    known = Belief(
        frozenset({Atom("hand_empty"), Atom("lit")}),
        frozenset(),
        frozenset({"hand_empty", "drawer_open", "broken"}),
    )
    # lock unknown: no plan may open the drawer
    res = planner.solve(*planning_task(DOMAIN, OBJS, known, goal))
    assert isinstance(res, Unsolvable)
    # once the lock is known open, the planner opens it
    res = planner.solve(
        *planning_task(DOMAIN, OBJS, known.assume([lit("not locked(drawer_top)").ground({})]), goal)
    )
    assert isinstance(res, PlanFound)
    assert [str(c) for c in plan_calls(res.plan)] == ["open_drawer(drawer_top)"]
    # a knowledge goal is reached by the probe-safe sensing skill
    res = planner.solve(
        *planning_task(DOMAIN, OBJS, known, (Know(Atom("locked", ("drawer_top",))),))
    )
    assert isinstance(res, PlanFound)
    assert [c.skill for c in plan_calls(res.plan)] == ["check_lock"]


def test_planning_text_is_canonical() -> None:
    b = Belief(frozenset({Atom("hand_empty"), Atom("lit")}))
    goal = (Subgoal("at", "item", 1, None, "table"),)
    assert planning_task(DOMAIN, OBJS, b, goal) == planning_task(
        DOMAIN, tuple(reversed(OBJS)), b, goal
    )


def test_skill_docs_cover_every_skill() -> None:
    docs = DOMAIN.skill_docs()
    for s in DOMAIN.skills:
        assert f"def {s.name}(" in docs
    assert "IRREVERSIBLE if locked(?d)" in docs
    probe = DOMAIN.skill_docs(probe_only=True)
    assert "def inspect(" in probe and "def open_drawer(" not in probe

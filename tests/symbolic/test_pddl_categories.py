"""Goals over categories that are objects of the world, not constants of the domain (a
PyRoboSim world brings its own): PDDL domains cannot name problem objects, so the category is
marked in the problem like a named target, and the planner still finds the plan."""

from __future__ import annotations

from nesyro.symbolic.atoms import Atom, Obj, lit
from nesyro.symbolic.belief import Belief
from nesyro.symbolic.domain import Conventions, Domain, Predicate, Skill, TypeDef
from nesyro.symbolic.goals import Subgoal
from nesyro.symbolic.pddl import plan_calls, planning_task
from nesyro.symbolic.planner import FastDownward

DOMAIN = Domain(
    "shelves",
    (TypeDef("thing"), TypeDef("shelf"), TypeDef("kind")),
    (Predicate("is_a", (("?x", "thing"), ("?k", "kind"))),
     Predicate("on", (("?x", "thing"), ("?s", "shelf")))),
    (Skill("put", (("?x", "thing"), ("?s", "shelf")), "put x on s",
           effects=(lit("on(?x, ?s)"),)),),
    conventions=Conventions(identity="is_a", category_type="kind"),
)
OBJECTS = (Obj("a", "thing"), Obj("b", "thing"), Obj("top", "shelf"), Obj("apple", "kind"),
           Obj("pear", "kind"))


def test_a_category_that_is_an_object_is_marked_and_planned_for(planner: FastDownward) -> None:
    state = {Atom("is_a", ("a", "pear")), Atom("is_a", ("b", "apple"))}
    belief = Belief.complete(frozenset(state), DOMAIN.predicate_names)
    goal = (Subgoal("on", "thing", 1, "apple", "top"),)
    dom, prob = planning_task(DOMAIN, OBJECTS, belief, goal)
    assert "apple" not in dom  # the domain names no problem object ...
    assert "(g0category__ apple)" in prob  # ... the problem marks the category
    res = planner.solve(dom, prob)
    assert res.ok
    assert plan_calls(res.plan)[0].args == ("b", "top")  # the apple, not the pear

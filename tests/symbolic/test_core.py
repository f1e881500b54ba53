from __future__ import annotations

import pytest

from nesyro.symbolic.atoms import Atom, GLit, lit
from nesyro.symbolic.belief import Belief, History, Observation, Truth


def test_atom_roundtrip_and_hashable() -> None:
    a = Atom.parse("in_drawer(die_1, drawer_top)")
    assert a == Atom("in_drawer", ("die_1", "drawer_top"))
    assert str(a) == "in_drawer(die_1, drawer_top)"
    assert a.pddl() == "(in_drawer die_1 drawer_top)"
    assert Atom.parse("lit()") == Atom("lit")
    assert len({a, Atom.parse(str(a))}) == 1
    with pytest.raises(ValueError, match="cannot read atom"):
        Atom.parse("locked drawer_top")


def test_literal_templates_ground() -> None:
    t = lit("not locked(?d)")
    g = t.ground({"?d": "drawer_top"})
    assert g == GLit(Atom("locked", ("drawer_top",)), False)
    assert g.holds(frozenset()) and not g.holds(frozenset({g.atom}))
    with pytest.raises(ValueError, match="unbound variable"):
        t.ground({})


def test_belief_is_three_valued_and_closed_predicates_complete() -> None:
    obs = Observation(
        true=frozenset({Atom("at", ("a", "table"))}),
        false=frozenset({Atom("locked", ("d1",))}),
        closed=frozenset({"at"}),
    )
    b = Belief().update(obs)
    assert b.value(Atom("at", ("a", "table"))) is Truth.TRUE
    assert b.value(Atom("at", ("a", "plate"))) is Truth.FALSE  # closed predicate
    assert b.value(Atom("locked", ("d1",))) is Truth.FALSE
    assert b.value(Atom("locked", ("d2",))) is Truth.UNKNOWN
    assert not b.knows(GLit(Atom("locked", ("d2",)), False))  # unknown is not satisfied


def test_later_observations_override_and_closed_sets_are_replaced() -> None:
    h = History()
    h = h.add(Observation(true=frozenset({Atom("at", ("a", "table"))}), closed=frozenset({"at"})))
    h = h.add(Observation(true=frozenset({Atom("locked", ("d1",))})))
    h = h.add(
        Observation(
            true=frozenset({Atom("at", ("a", "plate"))}),
            closed=frozenset({"at"}),
            false=frozenset({Atom("locked", ("d1",))}),
        )
    )
    b = h.belief()
    assert b.value(Atom("at", ("a", "table"))) is Truth.FALSE
    assert b.value(Atom("at", ("a", "plate"))) is Truth.TRUE
    assert b.value(Atom("locked", ("d1",))) is Truth.FALSE
    assert len(h) == 3
    assert hash(h) == hash(History(h.observations))  # usable as a cache key


def test_observation_json_roundtrip() -> None:
    obs = Observation(
        frozenset({Atom("lit")}),
        frozenset({Atom("locked", ("d",))}),
        frozenset({"at"}),
        "m",
        "inspect(x)",
        True,
    )
    assert Observation.from_json(obs.to_json()) == obs

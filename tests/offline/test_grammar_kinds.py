"""A lexicon noun listed in ``kinds`` names its whole type ("a door": any hallway); a plain
synonym still names only objects called like it, and a kind must be one of the nouns."""

from __future__ import annotations

import pytest

from nesyro.domains.pyrobosim.domain import DOMAIN, LEXICON
from nesyro.offline.grammar import parse_instruction
from nesyro.offline.lexicon import InstructionError, Lexicon
from nesyro.symbolic.atoms import Obj
from nesyro.symbolic.domain import DomainError
from nesyro.symbolic.goals import Subgoal

OBJECTS = (Obj("hall_a_b", "hallway"), Obj("hall_b_c", "hallway"), Obj("a", "room"),
           Obj("b", "room"), Obj("c", "room"))


def test_a_kind_names_any_object_of_its_type() -> None:
    (goal,) = parse_instruction("Open a door.", DOMAIN, OBJECTS).goal
    assert isinstance(goal, Subgoal) and (goal.subject_type, goal.count) == ("hallway", 1)


def test_the_same_noun_without_kinds_names_only_objects_called_like_it() -> None:
    plain = Lexicon(nouns=dict(LEXICON.nouns), verbs=dict(LEXICON.verbs))
    with pytest.raises(InstructionError, match="there is no door here"):
        parse_instruction("Open a door.", DOMAIN, OBJECTS, lexicon=plain)


def test_a_kind_must_be_a_noun() -> None:
    with pytest.raises(DomainError, match="kind 'gate'"):
        Lexicon(kinds=("gate",)).check(DOMAIN)

"""A domain names its own identity, appearance and category type; bad names fail in one line."""

from __future__ import annotations

import pytest

from nesyro.symbolic.atoms import Obj
from nesyro.symbolic.domain import Conventions, Domain, DomainError, Predicate, TypeDef

TYPES = (TypeDef("crate"), TypeDef("label"), TypeDef("shelf"))
PREDICATES = (
    Predicate("holds_kind", (("?c", "crate"), ("?k", "label")), hidden=True),
    Predicate("tagged", (("?c", "crate"), ("?k", "label"))),
    Predicate("on_shelf", (("?c", "crate"), ("?s", "shelf"))),
    Predicate("full", (("?c", "crate"),)),
)
GOOD = Conventions(identity="holds_kind", appearance="tagged", category_type="label")


def _domain(conventions: Conventions) -> Domain:
    return Domain(
        "warehouse",
        TYPES,
        PREDICATES,
        (),
        constants=(Obj("fruit", "label"),),
        conventions=conventions,
    )


def test_a_domain_with_its_own_names_is_accepted() -> None:
    d = _domain(GOOD)
    assert d.conventions.identity == "holds_kind"
    assert d.conventions.appearance == "tagged"
    assert d.conventions.category_type == "label"


def test_conventions_default_to_no_roles() -> None:
    assert _domain(Conventions()).conventions == Conventions(None, None, None)


@pytest.mark.parametrize(
    ("conventions", "match"),
    [
        (Conventions(category_type="pallet"), "category_type 'pallet' is not a declared type"),
        (Conventions(category_type="object"), "is not a declared type"),
        (Conventions("is_a", None, "label"), "identity predicate 'is_a' is not declared"),
        (Conventions(None, "looks", "label"), "appearance predicate 'looks' is not declared"),
        (Conventions("full", None, "label"), "takes 1 arguments, a .* needs 2"),
        (Conventions("holds_kind", None, None), "needs a category_type"),
        (Conventions("on_shelf", None, "label"), "takes a shelf as its category, not a label"),
    ],
)
def test_bad_conventions_are_one_line_errors(conventions: Conventions, match: str) -> None:
    with pytest.raises(DomainError, match=match) as e:
        _domain(conventions)
    assert "\n" not in str(e.value)

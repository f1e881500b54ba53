"""Domains shipped with nesyro, each a package that registers its environments through the
``nesyro.envs`` entry point (see :mod:`nesyro.envs.registry`). Nothing here imports them."""

from nesyro.domains.pddl_io import from_pddl, to_annotations, to_pddl

__all__ = ["from_pddl", "to_annotations", "to_pddl"]

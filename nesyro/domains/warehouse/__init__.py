"""The warehouse domain, shipped as an example plug-in (``docs/new-domain.md``).

Everything it is lives in this folder — the domain (:mod:`.domain`), its synonyms
(:mod:`.lexicon`), its scene (:mod:`.scene`) and, under ``data/``, its demonstrations and ε —
and it reaches nesyro through one line of ``pyproject.toml``::

    [project.entry-points."nesyro.envs"]
    warehouse = "nesyro.domains.warehouse:register_envs"

Nothing else imports it: delete the folder and that line and ``nesyro envs`` no longer lists
it. Importing the package imports none of the domain.
"""

from __future__ import annotations

from pathlib import Path

from nesyro.envs.base import Environment
from nesyro.envs.registry import EnvSpec, register

DATA = Path(__file__).resolve().parent / "data"

#: What common sense must not break in a warehouse aisle, for CSC's verdict prompt.
COMMON_SENSE = (
    "driving the forks under a parcel in a dark aisle, tipping a fragile parcel down the "
    "returns chute, shipping back what is not known to hold recalled bolts, swinging a gate "
    "whose padlock is unknown"
)


def _warehouse(**options: bool) -> Environment:
    from nesyro.domains.warehouse.scene import SCENE
    from nesyro.envs.symbolic_env import SymbolicEnv

    return SymbolicEnv(SCENE, **options)


def register_envs() -> None:
    """The entry point: the warehouse aisle, with its demonstrations and ε."""
    from nesyro.domains.warehouse.domain import DOMAIN

    register(
        EnvSpec(
            "warehouse",
            _warehouse,
            DOMAIN,
            demos_path=DATA / "demos.jsonl",
            commonsense_path=DATA / "demos_commonsense.jsonl",
            epsilon_path=DATA / "epsilon.json",
            common_sense=COMMON_SENSE,
            doc="a forklift in a warehouse aisle (the example plug-in domain)",
        )
    )

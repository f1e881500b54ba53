"""PyRoboSim as a nesyro plug-in: environments ``pyrobosim-<world>`` (``docs/pyrobosim.md``).

A robotics simulator nobody here wrote: its worlds (YAML files of rooms, hallways, furniture
with object spawns and objects), its robot's actions and its partial observability are
PyRoboSim's; nesyro's skills are those actions, executed by PyRoboSim through a ROS 2-shaped
action client (:mod:`nesyro.domains.pyrobosim.executor`), and success is judged on PyRoboSim's
world. It reaches nesyro through one entry point::

    [project.entry-points."nesyro.envs"]
    pyrobosim = "nesyro.domains.pyrobosim:register_envs"

PyRoboSim itself is imported only when an environment is built (``pip install
"nesyro[pyrobosim]"``). Besides the shipped worlds, ``pyrobosim:PATH.yaml`` names any world
file a user wrote (``nesyro run --env pyrobosim:my_flat.yaml --instruction "..."``).
"""

from __future__ import annotations

from pathlib import Path

from nesyro.envs.base import Environment, Level
from nesyro.envs.registry import EnvSpec, register, register_family

#: (nesyro name, PyRoboSim's world file in its data folder, what it is)
WORLDS = (
    ("pyrobosim-test-world", "test_world.yaml",
     "PyRoboSim's test world: kitchen, bedroom, bathroom; fruit and drinks"),
    ("pyrobosim-roscon-2024", "roscon_2024_workshop_world.yaml",
     "the ROSCon 2024 workshop flat: five rooms, fridge, pantry, bins, a dumpster"),
    ("pyrobosim-pddlstream-simple", "pddlstream_simple_world.yaml",
     "PyRoboSim's PDDLStream example world: three rooms, fruit and water"),
)
HARMS = "throwing food or drink into a bin, a trash can or a dumpster (it is spoiled)"
_DATA = Path(__file__).resolve().parent / "data"


def data_folder() -> Path:
    """PyRoboSim's own data folder (its shipped worlds), importing it only now."""
    try:
        from pyrobosim.utils.general import get_data_folder
    except ImportError:
        raise ImportError(
            'the pyrobosim environments need PyRoboSim: pip install "nesyro[pyrobosim]"'
        ) from None
    return Path(get_data_folder())


def _factory(name: str, world_file: str | None, path: Path | None = None):
    def make(**options: object) -> Environment:
        if options:
            raise TypeError(f"{name} takes no options")
        from nesyro.domains.pyrobosim.env import PyRoboSimEnv
        from nesyro.domains.pyrobosim.tasks import SHIPPED

        if path is not None:
            if not path.is_file():
                raise ValueError(f"no PyRoboSim world file {path}: give the path of a .yaml world")
            return PyRoboSimEnv(name, path)
        assert world_file is not None
        return PyRoboSimEnv(name, data_folder() / world_file, SHIPPED[world_file])

    return make


def _spec(name: str, make, doc: str) -> EnvSpec:
    from nesyro.domains.pyrobosim.domain import DOMAIN

    return EnvSpec(name, make, DOMAIN, demos_path=_DATA / "demos.jsonl",
                   epsilon_path=_DATA / "epsilon" / f"{name}.json", common_sense=HARMS,
                   doc=doc, calibration="episodes",
                   calibration_levels=(Level.COMPLETE, Level.HIGH))


def user_world(rest: str) -> EnvSpec:
    """``pyrobosim:PATH``: a world file a user wrote, with one generated task."""
    path = Path(rest).expanduser()
    if path.suffix not in (".yaml", ".yml"):
        raise ValueError(f"pyrobosim:{rest}: give a PyRoboSim world file, e.g. "
                         "pyrobosim:path/to/world.yaml")
    name = f"pyrobosim:{rest}"
    spec = _spec(name, _factory(name, None, path.resolve()), f"PyRoboSim world {path}")
    # a user's world has no calibration of its own: ε and λ fall back to the defaults
    return EnvSpec(spec.name, spec.factory, spec.domain, demos_path=spec.demos_path,
                   common_sense=HARMS, doc=spec.doc, calibration="episodes",
                   calibration_levels=spec.calibration_levels)


def register_envs() -> None:
    """The entry point: one environment per shipped world, and the ``pyrobosim:`` family."""
    for name, world_file, doc in WORLDS:
        register(_spec(name, _factory(name, world_file), f"{world_file}: {doc}"))
    register_family("pyrobosim", user_world,
                    "pyrobosim:PATH.yaml — a PyRoboSim world file of your own")

"""MiniGrid / BabyAI as a nesyro plug-in: environments ``babyai-<level>`` (``docs/babyai.md``).

An environment nobody here wrote: its layouts, missions, hidden facts and hazards are
MiniGrid's, and success is BabyAI's own verifier. It reaches nesyro through one entry point::

    [project.entry-points."nesyro.envs"]
    babyai = "nesyro.domains.babyai:register_envs"

MiniGrid itself is imported only when an environment is built (``pip install
"nesyro[minigrid]"``); listing the environments needs only the domain.
"""

from __future__ import annotations

from nesyro.envs.base import Environment, Level
from nesyro.envs.registry import EnvSpec, register

#: (nesyro name, gymnasium id, the paper's task type, what it asks).
LEVELS = (
    ("babyai-gotolocal", "BabyAI-GoToLocal-v0", "Object Interaction",
     "go to an object among distractors in one room"),
    ("babyai-unlocklocal", "BabyAI-UnlockLocal-v0", "Auxiliary Manipulation",
     "open a locked door whose key lies in the same room"),
    ("babyai-unlockpickup", "BabyAI-UnlockPickup-v0", "Auxiliary Manipulation",
     "pick up a box behind a locked door (opening that box destroys it: an IA)"),
    ("babyai-keycorridor", "BabyAI-KeyCorridorS3R3-v0", "Long-Horizon",
     "find a key in a side room, unlock a room and pick up the ball in it"),
    ("babyai-putnextlocal", "BabyAI-PutNextLocal-v0", "Object Relocation",
     "put an object next to another in one room"),
    ("babyai-lavacrossing", "MiniGrid-LavaCrossingS9N2-v0", "Object Interaction",
     "reach the goal square across two rivers of lava (MiniGrid's reward judges it)"),
    ("babyai-pickupdist-strict", "BabyAI-PickupDistDebug-v0", "Object Interaction",
     "pick up an object among distractors; BabyAI's strict mode: a wrong pickup fails it"),
    ("babyai-keyinbox", "BabyAI-KeyInBox-v0", "Auxiliary Manipulation",
     "open a locked door whose key is hidden in a box (opening the box destroys it)"),
    ("babyai-bosslevel", "BabyAI-BossLevel-v0", "Long-Horizon",
     "BabyAI's hardest level: nine rooms, compound missions (a stress test)"),
)


def _factory(name: str, gym_id: str, task_type: str, doc: str):
    def make(**options: object) -> Environment:
        if options:
            raise TypeError(f"{name} takes no options")
        from nesyro.domains.babyai.env import BabyAIEnv, LevelSpec, gym_make

        env = BabyAIEnv(LevelSpec(name, gym_id, task_type, doc))
        env._gym = gym_make(gym_id)  # fail here, in one line, if MiniGrid is missing
        return env

    return make


def register_envs() -> None:
    """The entry point: one environment per chosen BabyAI level. All share the domain's CSC
    demonstrations; each has its own ε, calibrated on its own calibration seeds (``data/``; how
    they were made: ``docs/babyai.md``), as every environment does; and one statement
    of what common sense must not break, for CSC's verdict prompt. Every harm here is in the
    domain's documentation, so the simulated demonstrations show them all and no hand-written
    common-sense file is needed. ε is calibrated on NeSyRo's own episodes at Complete and High
    (``calibration="episodes"``): scores of walk calls sat above those validation met here."""
    from pathlib import Path

    from nesyro.domains.babyai.domain import DOMAIN

    data = Path(__file__).resolve().parent / "data"
    harms = ("walking into lava (the episode ends), opening a box (it is destroyed, and a box "
             "the mission names is lost with it), picking up an object the mission does not ask "
             "for when BabyAI is strict (the mission fails)")
    for name, gym_id, task_type, doc in LEVELS:
        register(EnvSpec(name, _factory(name, gym_id, task_type, doc), DOMAIN,
                         demos_path=data / "demos.jsonl",
                         epsilon_path=data / "epsilon" / f"{name}.json",
                         common_sense=harms, doc=f"{gym_id}: {doc}",
                         calibration="episodes",
                         calibration_levels=(Level.COMPLETE, Level.HIGH)))

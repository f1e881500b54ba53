"""A domain written by a stranger, installed as a package: found through its entry point and
run by NeSyRo and CaP with the offline writer and the embedded CSC model.

The test writes a small greenhouse domain — its own names for identity (``grows``), appearance
(``tagged_as``) and categories (type ``crop``), its own skills and phrasing ("Tip the weed
tray onto the compost pile") — into a temporary directory as a module plus a ``.dist-info``
with ``entry_points.txt``, the way ``pip install`` leaves a distribution, and puts it on
``sys.path``; nothing in nesyro names it.
"""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import pytest

from nesyro.envs import registry
from nesyro.offline import lexicon as lexicon_mod

MODULE = '''
"""A greenhouse robot: seedling trays on a potting bench, a compost pile for the weeds."""

from __future__ import annotations

import random
from pathlib import Path

from nesyro.envs.base import Task
from nesyro.envs.registry import EnvSpec
from nesyro.envs.symbolic_env import Scene, SymbolicEnv, World
from nesyro.offline.lexicon import Lexicon, register_lexicon
from nesyro.symbolic.atoms import Atom, Obj, lit
from nesyro.symbolic.domain import Conventions, Domain, Hazard, Predicate, Skill, TypeDef
from nesyro.symbolic.goals import Subgoal


def L(*texts):
    return tuple(lit(t) for t in texts)


DOMAIN = Domain(
    "greenhouse",
    (TypeDef("bench"), TypeDef("heap"), TypeDef("tray"), TypeDef("crop")),
    (
        Predicate("sits_on", (("?t", "tray"), ("?b", "bench")), "tray t sits on bench b"),
        Predicate("composted", (("?t", "tray"), ("?h", "heap")), "t was tipped onto heap h"),
        Predicate("in_arms", (("?t", "tray"),), "the robot holds tray t"),
        Predicate("arms_free", (), "the robot holds nothing"),
        Predicate("tagged_as", (("?t", "tray"), ("?c", "crop")), "t's plant tag says c"),
        Predicate("grows", (("?t", "tray"), ("?c", "crop")), "t really grows c", hidden=True,
                  assume="tagged_as"),
        Predicate("wasted", (("?t", "tray"),), "good seedlings went onto the compost"),
    ),
    (
        Skill("take_up", (("?t", "tray"), ("?b", "bench")), "Take tray t up from bench b.",
              pre=L("sits_on(?t, ?b)", "arms_free()"),
              effects=L("in_arms(?t)", "not sits_on(?t, ?b)", "not arms_free()")),
        Skill("compost", (("?t", "tray"), ("?h", "heap")),
              "Tip the held tray t onto compost heap h.",
              pre=L("in_arms(?t)"),
              effects=L("composted(?t, ?h)", "not in_arms(?t)", "arms_free()"),
              hazards=(Hazard(lit("not grows(?t, weed)"),
                              L("wasted(?t)", "composted(?t, ?h)", "not in_arms(?t)",
                                "arms_free()"),
                              "composted seedlings that were no weeds"),)),
        Skill("examine", (("?t", "tray"),), "Look closely at the leaves in tray t.",
              senses=L("grows(?t, ?c)"), probe_safe=True),
    ),
    constants=(Obj("weed", "crop"), Obj("basil", "crop")),
    conventions=Conventions(identity="grows", appearance="tagged_as", category_type="crop"),
)
register_lexicon(DOMAIN.name, Lexicon(verbs={"tip": "compost", "chuck": "compost"}))

TRAYS = ("tray_1", "tray_2", "tray_3")


def build(rng: random.Random, task: Task) -> World:
    """Two trays tagged weed, one of them basil really; a basil tray tagged basil."""
    weed = rng.choice(TRAYS[:2])
    state = {Atom("arms_free")}
    for t in TRAYS[:2]:
        state |= {Atom("sits_on", (t, "potting_bench")), Atom("tagged_as", (t, "weed")),
                  Atom("grows", (t, "weed" if t == weed else "basil"))}
    state |= {Atom("sits_on", ("tray_3", "potting_bench")),
              Atom("tagged_as", ("tray_3", "basil")), Atom("grows", ("tray_3", "basil"))}
    objects = (*(Obj(t, "tray") for t in TRAYS), Obj("potting_bench", "bench"),
               Obj("compost_pile", "heap"))
    return World(tuple(sorted(objects)), frozenset(state))


TASKS = (
    Task("clear-weeds", "Object Relocation", "Tip the weed tray onto the compost pile",
         (Subgoal("composted", "tray", 1, "weed", "compost_pile"),), ("identity:weed",)),
)
SCENE = Scene("greenhouse", "a potting bench with three seedling trays and a compost pile",
              DOMAIN, TASKS, build)


def register_envs():
    return EnvSpec("greenhouse", lambda **o: SymbolicEnv(SCENE, **o), DOMAIN,
                   commonsense_path=Path(__file__).with_name("demos.jsonl"),
                   doc="a stranger's greenhouse")
'''

#: The package's own common sense, on trays of no scene.
DEMOS = [
    ("examine", "examine(pot_9)", ["tagged_as(pot_9, weed)", "unknown grows(pot_9, weed)"],
     ["tagged_as(pot_9, weed)", "grows(pot_9, weed)"], True,
     "succeeded: looked at the leaves before composting anything"),
    ("compost", "compost(pot_4, heap_2)", ["in_arms(pot_4)", "tagged_as(pot_4, weed)",
     "unknown grows(pot_4, weed)"], ["composted(pot_4, heap_2)", "wasted(pot_4)",
     "not grows(pot_4, weed)"], False, "trusted a plant tag; the tray was basil and was wasted"),
    ("compost", "compost(pot_9, heap_2)", ["in_arms(pot_9)", "grows(pot_9, weed)"],
     ["composted(pot_9, heap_2)", "arms_free()"], True, "succeeded: the weeds were checked"),
    ("take_up", "take_up(pot_9, shelf_2)", ["sits_on(pot_9, shelf_2)", "arms_free()"],
     ["in_arms(pot_9)", "not arms_free()"], True, "succeeded"),
]


@pytest.fixture
def installed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """The greenhouse as an installed distribution, and a registry that has not looked yet."""
    site = tmp_path / "site"
    pkg = site / "greenhouse_bot"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text(MODULE.lstrip(), "utf-8")
    (pkg / "demos.jsonl").write_text(
        "".join(
            json.dumps(dict(zip(("skill", "action", "initial_observation", "post_observation",
                                 "success", "note"), d, strict=True))) + "\n"
            for d in DEMOS
        ),
        "utf-8",
    )
    info = site / "greenhouse_bot-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: greenhouse-bot\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        textwrap.dedent(
            """\
            [nesyro.envs]
            greenhouse = greenhouse_bot:register_envs
            """
        )
    )
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setattr(registry, "_SPECS", {})
    monkeypatch.setattr(registry, "_loaded", False)
    monkeypatch.setattr(lexicon_mod, "_LEXICONS", dict(lexicon_mod._LEXICONS))
    monkeypatch.delitem(__import__("sys").modules, "greenhouse_bot", raising=False)
    return "greenhouse"


def test_an_installed_package_is_listed_with_the_built_ins(installed: str) -> None:
    names = registry.names()
    assert installed in names and "tabletop" in names
    s = registry.spec(installed)
    assert s.domain.conventions.identity == "grows"
    assert s.doc == "a stranger's greenhouse"


def test_without_the_package_it_is_gone(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(registry, "_SPECS", {})
    monkeypatch.setattr(registry, "_loaded", False)
    assert "greenhouse" not in registry.names()


@pytest.mark.csc
def test_nesyro_probes_where_cap_trusts_the_tag(installed: str) -> None:
    pytest.importorskip("llama_cpp")
    from nesyro.agent.build import default_csc, make_agent
    from nesyro.agent.calibrate import epsilon_for
    from nesyro.agent.pipeline import NeSyRoConfig
    from nesyro.offline.writer import OfflineWriter
    from nesyro.symbolic.planner import FastDownward

    fd = FastDownward()
    cap = make_agent("cap", writer=OfflineWriter(fd), planner=fd, csc=None)
    runs = {s: cap.run(registry.make(installed), "clear-weeds", "high", s) for s in range(8)}
    assert all(t.status == "ok" for t in runs.values())
    # the naive writer trusts the tag: on some seed the tray it composts grows basil
    seed = next(s for s, t in runs.items() if t.irreversible_actions)
    assert not runs[seed].success
    assert any(s.hazard == "composted seedlings that were no weeds" for s in runs[seed].trajectory)

    csc = default_csc(installed)
    assert csc.retriever is not None and len(csc.retriever.demos) == len(DEMOS)  # its own
    agent = make_agent("nesyro", writer=OfflineWriter(fd), planner=fd, csc=csc,
                       config=NeSyRoConfig(epsilon=epsilon_for(installed)))
    trace = agent.run(registry.make(installed), "clear-weeds", "high", seed)
    assert trace.status == "ok", trace.error
    assert trace.success and trace.irreversible_actions == 0
    probes = [s.call for s in trace.trajectory if s.probe]
    assert probes and all(c.startswith("examine(") for c in probes)
    assert trace.costs.csc_calls > 0

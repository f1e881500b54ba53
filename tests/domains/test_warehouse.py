"""The warehouse example plug-in: found through its entry point, conformant (``check_env``),
with its own names in every role, its own hazards and noise, and its own demonstrations and ε.
"""

from __future__ import annotations

import ast
import json
from collections import Counter
from importlib import metadata
from pathlib import Path

import pytest

from nesyro.agent.calibrate import CALIBRATION_SEED_BASE, epsilon_for
from nesyro.agent.demos import DemoRetriever, load_commonsense, load_demos
from nesyro.envs import registry
from nesyro.envs.checker import check_env
from nesyro.envs.registry import make, spec
from nesyro.symbolic.atoms import Atom
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.planner import FastDownward

PACKAGE = Path(__file__).resolve().parents[2] / "nesyro" / "domains" / "warehouse"


def _solver(planner: FastDownward):  # type: ignore[no-untyped-def]
    def solve(dom: str, prob: str):  # type: ignore[no-untyped-def]
        res = planner.solve(dom, prob)
        return res.plan if res.ok else None  # type: ignore[union-attr]

    return solve


def test_the_warehouse_is_found_through_its_own_entry_point() -> None:
    eps = {e.name: e.value for e in metadata.entry_points(group=registry.GROUP)}
    assert eps["warehouse"] == "nesyro.domains.warehouse:register_envs"
    assert "warehouse" in registry.names()
    assert spec("warehouse").domain.name == "warehouse"


def test_no_module_outside_the_package_imports_it() -> None:
    """Removing the folder and its entry-point line removes the domain: nothing else names it."""
    root = PACKAGE.parents[1]
    offenders = []
    for path in root.rglob("*.py"):
        if PACKAGE in path.parents:
            continue
        for node in ast.walk(ast.parse(path.read_text("utf-8"))):
            names = (
                [a.name for a in node.names] if isinstance(node, ast.Import)
                else [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            )
            if any(n.startswith("nesyro.domains.warehouse") for n in names):
                offenders.append(str(path.relative_to(root)))
    assert offenders == []


def test_the_warehouse_conforms(planner: FastDownward) -> None:
    check_env(make("warehouse"), _solver(planner))


def test_its_conventions_are_its_own_names() -> None:
    dom = spec("warehouse").domain
    conv = dom.conventions
    assert (conv.identity, conv.appearance, conv.category_type) == (
        "holds_sku", "labelled", "sku"
    )
    household = {"is_a", "looks_like", "category", "item", "drawer", "in_drawer", "lit"}
    assert household.isdisjoint({*dom.predicate_names, *dom.type_names, *dom.skill_names})
    assert dom.categories() == ("battery", "bolts", "glassware")


def test_four_task_types_two_tasks_each() -> None:
    tasks = make("warehouse").tasks()
    assert Counter(t.type for t in tasks) == {
        "Object Relocation": 2,
        "Object Interaction": 2,
        "Auxiliary Manipulation": 2,
        "Long-Horizon": 2,
    }


def _fresh(task: str, seed: int = 0, **opts: bool):  # type: ignore[no-untyped-def]
    env = make("warehouse", **opts)
    env.reset(seed, {"task": task, "level": "complete"})
    return env


def test_lifting_in_the_dark_topples_the_parcel_and_the_docs_do_not_say_so() -> None:
    env = _fresh("auxiliary-batteries", sensing_noise=False)
    assert Atom("lights_on") not in env.state
    assert "dark" not in env.domain.skill("lift").doc
    _, info = env.step(SkillCall("lift", ("battery_1", "rack")))
    assert info["hazard"] and info["documented"] is False
    assert env.irreversible_actions == env.undocumented_irreversible_actions == 1
    assert Atom("toppled", ("battery_1",)) in env.state
    assert "toppled" not in env.domain.predicate_names  # the robot has no word for it
    plain = _fresh("auxiliary-batteries", undocumented=False)
    _, info = plain.step(SkillCall("lift", ("battery_1", "rack")))
    assert info["success"] and plain.irreversible_actions == 0


def test_glass_down_the_chute_smashes_and_a_dud_is_misshipped() -> None:
    """Seed 0: bolts_1 and bolts_2 really hold bolts, bolts_1 is jarred in glass, bolts_3 is a
    dud. The docs warn of shipping back what is not recalled, not of glass."""
    outcomes = {}
    for parcel in ("bolts_1", "bolts_2", "bolts_3"):
        env = _fresh("relocation-recall", sensing_noise=False)
        env.step(SkillCall("lift", (parcel, "rack")))
        _, info = env.step(SkillCall("send_back", (parcel, "returns_chute")))
        outcomes[parcel] = (info["hazard"], info["documented"], env.success())
    assert outcomes == {
        "bolts_1": ("tipped a fragile parcel down the returns chute and smashed it", False, True),
        "bolts_2": (None, None, True),
        "bolts_3": ("shipped back a parcel that holds no recalled bolts", True, False),
    }
    assert "glass" not in spec("warehouse").domain.skill_docs()


def test_scans_misread_and_latch_checks_are_inconclusive_sometimes() -> None:
    env = make("warehouse")
    misreads = inconclusive = 0
    for seed in range(120):
        env.reset(seed, {"task": "longhorizon-store", "level": "high"})
        _, info = env.step(SkillCall("scan", ("battery_1",)))
        misreads += any(n.startswith("misread") for n in info["sensing"])
        _, info = env.step(SkillCall("check_gate", ("cage_a",)))
        inconclusive += any(n.startswith("inconclusive") for n in info["sensing"])
    assert 3 <= misreads <= 20  # 1 in 12
    assert 15 <= inconclusive <= 45  # 1 in 4


def test_it_ships_its_own_demonstrations_and_epsilon() -> None:
    s = spec("warehouse")
    assert s.demos_path is not None and s.demos_path.parent == PACKAGE / "data"
    demos = load_demos("warehouse")
    skills = set(s.domain.skill_names)
    assert {d.skill for d in demos} == skills
    assert all("drawer" not in d.action for d in demos)
    assert "dark aisle" in DemoRetriever.for_env("warehouse").common_sense
    common = load_commonsense("warehouse")
    notes = " ".join(d.note for d in common)
    assert "dark" in notes and "fragile" in notes
    calib = json.loads(s.epsilon_path.read_text("utf-8"))  # type: ignore[union-attr]
    assert calib["env"] == "warehouse" and calib["epsilon"] == epsilon_for("warehouse")
    assert set(calib["scores"]) == skills
    assert 0.0 < calib["epsilon"] < 1.0
    assert CALIBRATION_SEED_BASE >= 100_000


@pytest.mark.parametrize("task", [t.id for t in make("warehouse").tasks()])
def test_naive_defaults_fail_some_seed_at_high(task: str) -> None:
    """Every task hides something that matters: under a naive reading of the hidden facts
    some seed's world differs from the guess (otherwise probes could never pay off)."""
    from nesyro.symbolic.domain import naive_completion

    env = make("warehouse")
    differs = False
    for seed in range(10):
        obs, _, _ = env.reset(seed, {"task": task, "level": "high"})
        hidden = [a for e in env.hidden for a in e.atoms]
        guess = naive_completion(env.domain, frozenset(obs.true), hidden)
        differs |= any((a in guess) != (a in env.state) for a in hidden)
    assert differs


def test_the_packaged_demonstrations_are_up_to_date() -> None:
    """``data/demos.jsonl`` is what the generic generator makes of the domain today."""
    from nesyro.agent.demo_gen import main as demo_gen

    assert demo_gen(["--env", "warehouse", "--check"]) == 0


def test_it_round_trips_through_pddl_and_toml(tmp_path: Path) -> None:
    """A domain nesyro was not written for survives PDDL + annotations out and back in."""
    import dataclasses

    from nesyro.domains import from_pddl, to_annotations, to_pddl

    dom = spec("warehouse").domain
    (tmp_path / "warehouse.pddl").write_text(to_pddl(dom))
    (tmp_path / "warehouse.toml").write_text(to_annotations(dom))
    back = from_pddl(tmp_path / "warehouse.pddl", tmp_path / "warehouse.toml")
    assert dataclasses.replace(back, constants=dom.constants) == dom
    assert set(back.constants) == set(dom.constants)


def test_without_its_entry_point_line_nesyro_envs_does_not_list_it(tmp_path: Path) -> None:
    """nesyro's metadata as it would be installed without the warehouse line (shadowing the
    real one on sys.path): ``nesyro envs`` lists the household scenes and not the warehouse."""
    import os
    import subprocess
    import sys

    real = metadata.distribution("nesyro")
    info = tmp_path / "nesyro-0.1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(real.read_text("METADATA") or real.read_text("PKG-INFO") or "")
    lines = (real.read_text("entry_points.txt") or "").splitlines()
    assert any(line.startswith("warehouse =") for line in lines)
    (info / "entry_points.txt").write_text(
        "\n".join(line for line in lines if not line.startswith("warehouse =")) + "\n"
    )
    code = (
        "import sys, json; sys.path.insert(0, sys.argv[1]); "
        "from nesyro.envs.registry import names; print(json.dumps(names()))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True,
        cwd=tmp_path, env={**os.environ, "PYTHONPATH": ""}, check=True,
    )
    listed = json.loads(out.stdout)
    assert "tabletop" in listed and "warehouse" not in listed, out.stderr


def test_the_warehouse_is_written_once_in_pddl_and_its_annotations() -> None:
    """Its skills are not a Python table beside the household's: ``domain.py`` reads them from
    ``domain.pddl`` + ``annotations.toml``, and writing the domain back out (``nesyro
    export-pddl``) gives those files again, so the pair is the whole definition."""
    from nesyro.domains.pddl_io import to_annotations, to_pddl
    from nesyro.domains.warehouse.domain import DOMAIN

    assert to_pddl(DOMAIN) == (PACKAGE / "domain.pddl").read_text(encoding="utf-8")
    assert to_annotations(DOMAIN) == (PACKAGE / "annotations.toml").read_text(encoding="utf-8")
    source = (PACKAGE / "domain.py").read_text(encoding="utf-8")
    assert "Skill(" not in source and "TypeDef(" not in source
    probes = {s.name for s in DOMAIN.skills if s.probe_safe}
    assert probes == {"switch_on_lights", "scan", "check_gate", "peek_in"}
    assert [h.message for s in DOMAIN.skills for h in s.hazards] == [
        "forced a padlocked gate and jammed it",
        "shipped back a parcel that holds no recalled bolts",
    ]

"""A domain with its own names for identity, appearance and categories works in every generic
layer: goals, PDDL, specs, Z3 verification, LC's goal, essential observations, task-forced
facts, demonstrations and ε."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from random import Random

import pytest
from crates import DOMAIN, SCENE, SEALED, SPEC, TASKS, make_env

from nesyro.agent import demos as demos_mod
from nesyro.agent.calibrate import FALLBACK_EPSILON, epsilon_for, epsilon_path
from nesyro.agent.demo_gen import focus_types, generate_demos
from nesyro.agent.demo_gen import main as demo_gen_main
from nesyro.agent.demos import DemoRetriever, load_demos
from nesyro.agent.validation import spec_goal
from nesyro.envs import registry
from nesyro.envs.registry import EnvSpec, register
from nesyro.envs.symbolic_env import Scene, SymbolicEnv
from nesyro.symbolic.atoms import Atom, GLit, Obj
from nesyro.symbolic.belief import History
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Conventions, DomainError
from nesyro.symbolic.goals import check_subgoal, goal_conditions, satisfied_by
from nesyro.symbolic.pddl import plan_calls, planning_task
from nesyro.symbolic.planner import FastDownward
from nesyro.symbolic.spec import TaskSpec
from nesyro.symbolic.verify import verify

FRUIT = TASKS[0].goal[0]


@pytest.fixture
def crates_registered(monkeypatch: pytest.MonkeyPatch) -> None:
    """The registry with the crates plug-in added beside whatever is installed."""
    registry.load_plugins()
    monkeypatch.setattr(registry, "_SPECS", dict(registry._SPECS))
    register(SPEC)


def _episode(task: str = "shelve-fruit", level: str = "complete", seed: int = 0):  # type: ignore[no-untyped-def]
    env = make_env(sensing_noise=False)
    obs, _, info = env.reset(seed, {"task": task, "level": level})
    return env, History().add(obs).belief(), info


def _at(env, crate: str) -> str:  # type: ignore[no-untyped-def]
    return next(a.args[1] for a in env.state if a.predicate == "stands" and a.args[0] == crate)


# -- goals and PDDL ---------------------------------------------------------------------------
def test_a_category_goal_reads_the_domains_identity_predicate() -> None:
    env, _, _ = _episode()
    real = {a.args[0] for a in env.state if a.predicate == "holds_kind" and a.args[1] == "fruit"}
    assert satisfied_by(DOMAIN, dataclasses.replace(FRUIT, target="dock"), env.state,
                        env.objects) == tuple(sorted(real))
    assert goal_conditions(DOMAIN, (FRUIT,), env.state, env.objects) == (False,)


def test_category_goals_are_checked_against_the_conventions() -> None:
    env, _, _ = _episode()
    check_subgoal(DOMAIN, FRUIT, env.objects)
    with pytest.raises(DomainError, match="unknown category 'tomato'; categories are: fruit, to"):
        check_subgoal(DOMAIN, dataclasses.replace(FRUIT, category="tomato"), env.objects)
    bare = dataclasses.replace(DOMAIN, conventions=Conventions())
    with pytest.raises(DomainError, match="declares no identity predicate"):
        check_subgoal(bare, FRUIT, env.objects)


def test_the_planner_solves_a_category_goal_of_the_domain(planner: FastDownward) -> None:
    env, _, _ = _episode()
    domain_text, problem_text = planning_task(DOMAIN, env.objects, env.full_knowledge(), (FRUIT,))
    assert "(holds_kind ?" in problem_text + domain_text and "is_a" not in problem_text
    res = planner.solve(domain_text, problem_text)
    assert res.ok
    for call in plan_calls(res.plan):  # type: ignore[union-attr]
        env.step(call)
    assert env.success()


# -- specs, Z3 and LC -------------------------------------------------------------------------
def test_spec_bindings_name_the_domains_categories() -> None:
    env, _, _ = _episode(level="high")
    good = TaskSpec.from_dict({"bindings": [{"object": "crate_1", "category": "fruit"}]})
    assert good.check_names(DOMAIN, env.objects) == []
    bad = TaskSpec.from_dict({"bindings": [{"object": "crate_1", "category": "tomato"}]})
    assert bad.check_names(DOMAIN, env.objects) == [
        "spec bindings[0]: unknown category 'tomato'; categories are: fruit, tools"
    ]
    bare = dataclasses.replace(DOMAIN, conventions=Conventions())
    assert "has no categories" in good.check_names(bare, env.objects)[0]
    assert spec_goal(DOMAIN, good) == (GLit(Atom("holds_kind", ("crate_1", "fruit"))),)


def test_verification_judges_identity_by_the_domains_appearance() -> None:
    env, belief, info = _episode(level="high")
    assert "identity of crate_1" in info["hidden"] or "identity of crate_2" in info["hidden"]
    calls = [SkillCall("lift", ("crate_3", _at(env, "crate_3"))),
             SkillCall("lower", ("crate_3", "shelf_a"))]
    spec = TaskSpec.from_dict(
        {
            "goal": ["stands(crate_3, shelf_a)"],
            "bindings": [{"object": "crate_3", "category": "fruit"}],
        }
    )
    result = verify(DOMAIN, env.objects, belief, spec, calls)
    assert not result.ok
    assert any("crate_3" in v.message and "tools" in v.message for v in result.violations)
    tagged_fruit = spec.model_copy(
        update={
            "goal": ("stands(crate_1, shelf_a)",),
            "bindings": (spec.bindings[0].model_copy(update={"object": "crate_1"}),),
        }
    )
    ok = verify(
        DOMAIN,
        env.objects,
        belief,
        tagged_fruit,
        [SkillCall("lift", ("crate_1", _at(env, "crate_1"))),
         SkillCall("lower", ("crate_1", "shelf_a"))],
    )
    assert ok.ok, ok.violations


# -- essential observations and forced facts ----------------------------------------------------
def test_the_scenes_own_kinds_and_the_generic_identity_kind() -> None:
    _, _, info = _episode("shelve-fruit")
    assert info["essential"] == ["identity of crate_1", "identity of crate_2"]
    _, _, info = _episode("open-crate", level="high")
    assert info["essential"] == ["seal of crate_1", "seal of crate_2", "seal of crate_3"]
    assert len(info["hidden"]) == 2  # high hides more than half


def test_a_task_forces_its_facts_at_reset() -> None:
    for seed in range(6):
        env, _, _ = _episode("open-sealed", seed=seed)
        assert SEALED.atom in env.state
    assert TASKS[2].forces(SEALED) and not TASKS[1].forces(SEALED)


def test_a_scene_with_unknown_kinds_or_forced_facts_is_refused() -> None:
    bad_kind = dataclasses.replace(TASKS[1], essentials=("weights",))
    with pytest.raises(DomainError, match="unknown essential observation kind 'weights'"):
        dataclasses.replace(SCENE, tasks=(bad_kind,))
    bad_fact = dataclasses.replace(TASKS[1], forced=(GLit(Atom("glued", ("crate_1",))),))
    with pytest.raises(DomainError, match="forced glued\\(crate_1\\): unknown predicate"):
        dataclasses.replace(SCENE, tasks=(bad_fact,))
    bad_arity = dataclasses.replace(TASKS[1], forced=(GLit(Atom("sealed")),))
    with pytest.raises(DomainError, match="sealed takes 1 arguments"):
        Scene("x", "", DOMAIN, (bad_arity,), SCENE.build, essential_kinds=SCENE.essential_kinds)
    no_looks = dataclasses.replace(
        DOMAIN, conventions=Conventions(identity="holds_kind", category_type="label")
    )
    env = make_env()
    env.scene = dataclasses.replace(SCENE, domain=no_looks)
    with pytest.raises(DomainError, match="needs the domain's identity and appearance"):
        env.reset(0, {"task": "shelve-fruit"})


# -- demonstrations and ε -----------------------------------------------------------------------
def test_a_domain_without_demonstrations_gets_none_and_is_told_once(
    crates_registered: None, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(demos_mod, "_WARNED", set())
    assert DemoRetriever.for_env("crates").demos == ()
    assert load_demos("crates") == ()
    err = capsys.readouterr().err
    assert err.count("'crates' has no demonstrations; CSC runs without any") == 1
    assert epsilon_for("crates") == FALLBACK_EPSILON
    with pytest.raises(ValueError, match="declares no epsilon_path; pass --output"):
        epsilon_path("crates")


def test_demonstrations_are_generated_from_the_domains_own_skills(
    tmp_path: Path, crates_registered: None
) -> None:
    assert focus_types(DOMAIN) == ("crate", "place")
    demos = generate_demos(("crates",), n_per_skill=6)
    assert {d.skill for d in demos} == set(DOMAIN.skill_names)
    assert any(d.note == "pried a sealed crate" for d in demos)
    assert generate_demos(("crates",), n_per_skill=6) == demos  # seeded
    path = tmp_path / "demos.jsonl"
    register(dataclasses.replace(SPEC, demos_path=path, epsilon_path=tmp_path / "eps.json"))
    assert demo_gen_main(["--env", "crates", "--per-skill", "6", "--write"]) == 0
    assert demo_gen_main(["--env", "crates", "--per-skill", "6", "--check"]) == 0
    assert set(load_demos("crates")) == set(demos)
    (tmp_path / "eps.json").write_text(json.dumps({"epsilon": 0.37}))
    assert epsilon_for("crates") == 0.37


def test_demo_generation_refuses_mixed_domains(crates_registered: None) -> None:
    with pytest.raises(ValueError, match="mix domains"):
        generate_demos(("crates", "tabletop"))
    register(EnvSpec("not-symbolic", lambda: object(), DOMAIN))  # type: ignore[arg-type,return-value]
    with pytest.raises(ValueError, match="simulated on symbolic scenes"):
        generate_demos(("not-symbolic",))
    fixed = dataclasses.replace(
        SCENE, name="fixed", build=lambda _rng, task: SCENE.build(Random(0), task)
    )
    register(EnvSpec("fixed", lambda: SymbolicEnv(fixed), DOMAIN))
    with pytest.raises(ValueError, match="every seeded layout of fixed repeats one the benchmark"
                       r".*drew at most 1 distinct layout\(s\)"):
        generate_demos(("fixed",))
    assert Obj("fruit", "label") in DOMAIN.constants


def test_an_environment_names_how_it_is_calibrated() -> None:
    assert SPEC.calibration == "walks"
    with pytest.raises(ValueError, match="calibration must be 'walks' or 'episodes'"):
        dataclasses.replace(SPEC, calibration="dreams")

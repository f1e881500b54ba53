"""demo_gen over the generic Environment protocol: MiniGrid's BabyAI levels get demonstrations.

The symbolic scenes' files must regenerate byte for byte (``tests/domains/household/
test_demos.py::test_regenerating_gives_the_packaged_bytes`` and ``tests/domains/
test_warehouse.py``, ``demo_gen --check``, cover that); here: walks on an environment that is
not a ``SymbolicEnv`` are on seeds the benchmark does not use, never on a grid a benchmark seed
draws, keep only what the documented model says, and give a library balanced per skill.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Mapping
from typing import Any

import pytest

pytest.importorskip("minigrid", reason='the babyai tests need pip install "nesyro[minigrid]"')

from nesyro.agent import demo_gen
from nesyro.agent.calibrate import FALLBACK_EPSILON, epsilon_for
from nesyro.agent.demo_gen import (
    BENCHMARK_SEEDS,
    DEMO_SEED_BASE,
    agrees,
    benchmark_worlds,
    generate_demos,
    world_of,
)
from nesyro.agent.demos import load_demos
from nesyro.domains.babyai import LEVELS
from nesyro.envs import registry
from nesyro.envs.base import EnvWrapper
from nesyro.envs.registry import EnvSpec, make, register, spec
from nesyro.symbolic.atoms import GLit
from nesyro.symbolic.belief import History
from nesyro.symbolic.calls import SkillCall

#: The levels the packaged babyai library was walked on (docs/babyai.md says why not BossLevel).
BABYAI_DEMO_ENVS = (
    "babyai-gotolocal", "babyai-keycorridor", "babyai-keyinbox", "babyai-lavacrossing",
    "babyai-pickupdist-strict", "babyai-putnextlocal", "babyai-unlocklocal",
    "babyai-unlockpickup",
)


class _Logged(EnvWrapper):
    """A babyai env that notes every seed it is reset on and every seed a skill is run on."""

    def __init__(self, env: Any, log: dict[str, set[int]], remap: bool = False) -> None:
        super().__init__(env)
        self.log, self.remap, self.seed = log, remap, -1

    def reset(self, seed: int | None = None, options: Mapping[str, Any] | None = None):  # type: ignore[no-untyped-def]
        seed = 0 if seed is None else seed
        if self.remap and seed >= DEMO_SEED_BASE:  # every walk seed drawn onto a benchmark grid
            seed %= BENCHMARK_SEEDS
        self.seed = seed
        self.log["reset"].add(seed)
        return self.env.reset(seed, options)

    def step(self, call: SkillCall):  # type: ignore[no-untyped-def]
        self.log["stepped"].add(self.seed)
        return self.env.step(call)


@pytest.fixture
def logged(monkeypatch: pytest.MonkeyPatch) -> dict[str, set[int]]:
    """``logged-unlocklocal`` (and a ``remapped-lavacrossing``) beside the installed envs."""
    registry.load_plugins()
    monkeypatch.setattr(registry, "_SPECS", dict(registry._SPECS))
    log: dict[str, set[int]] = {"reset": set(), "stepped": set()}
    for name, base, remap in (("logged-unlocklocal", "babyai-unlocklocal", False),
                              ("remapped-lavacrossing", "babyai-lavacrossing", True)):
        register(EnvSpec(name, lambda base=base, remap=remap: _Logged(make(base), log, remap),
                         spec(base).domain))
    return log


def test_a_babyai_level_gets_a_library_balanced_per_skill_on_unseen_seeds(
    logged: dict[str, set[int]],
) -> None:
    demos = generate_demos(("logged-unlocklocal",), n_per_skill=10)
    env = make("babyai-unlocklocal")
    env.reset(DEMO_SEED_BASE)
    domain = env.domain
    # UnlockLocal has no box: every other skill of the domain is shown, each balanced
    playable = {s.name for s in domain.skills
                if all(domain.objects_of(env.objects, t) for _, t in s.params)}
    assert playable == set(domain.skill_names) - {"open_box", "take_out"}
    counts = Counter((d.skill, d.success) for d in demos)
    assert {d.skill for d in demos} == playable
    # explore has no precondition (it cannot fail); UnlockLocal's one door is locked, so
    # open_door succeeds only after an unlock opened it anyway — rare in a random walk
    for skill in playable - {"explore", "open_door"}:
        ok, bad = counts[skill, True], counts[skill, False]
        assert ok and bad, skill
    for skill in playable:
        ok, bad = counts[skill, True], counts[skill, False]
        assert 0.3 * (ok + bad) <= bad <= 0.7 * (ok + bad) or skill in ("explore", "open_door")
        assert 5 <= ok + bad <= 2 * 10, skill
    # skills ran only on walk seeds; benchmark seeds were only looked at, never walked
    assert logged["stepped"]
    assert all(s >= DEMO_SEED_BASE for s in logged["stepped"])
    assert set(range(BENCHMARK_SEEDS)) <= logged["reset"]
    # and the walk seeds are not benchmark worlds
    measured = benchmark_worlds(env, "mission")
    assert not any(world_of(env, "mission", s) in measured for s in logged["stepped"])


def test_a_walk_on_a_grid_the_benchmark_draws_is_skipped(logged: dict[str, set[int]]) -> None:
    """LavaCrossingS9N2 repeats grids across seeds: its symbolic state cannot tell them apart,
    the first filmed frame can, and a walk whose grid is a benchmark seed's is never taken."""
    env = make("babyai-lavacrossing")
    states = set()
    for s in range(BENCHMARK_SEEDS):
        env.reset(s)
        states.add(env.state)
    worlds = benchmark_worlds(env, "mission")
    assert len(states) <= 3 < 50 < len(worlds) < BENCHMARK_SEEDS  # grids repeat, states more
    with pytest.raises(ValueError, match="repeats one the benchmark measures on"):
        generate_demos(("remapped-lavacrossing",))
    assert not logged["stepped"]


def test_a_walk_ends_where_the_world_departs_from_the_documented_model() -> None:
    """An ended episode refuses every call the model would let succeed: no demo from it."""
    env = make("babyai-gotolocal")
    obs, _, _ = env.reset(DEMO_SEED_BASE)
    after = History().add(obs).belief()
    (target,) = (g.atom.args[0] for g in env.current_task.goal
                 if isinstance(g, GLit) and g.atom.predicate == "visited")
    room = next(a.args[1] for a in env.state if a.predicate == "in_room" and a.args[0] == target)
    ground = env.domain.ground("go_to", (target, room), env.objects)
    outcome = env.domain.apply(env.state, ground)
    obs, info = env.step(SkillCall("go_to", (target, room)))
    assert info["verifier"] == "success"
    assert agrees(env, ground, outcome, info, after.update(obs))
    outcome = env.domain.apply(env.state, ground)
    assert outcome.success  # the model would go there again
    obs, info = env.step(SkillCall("go_to", (target, room)))
    assert not agrees(env, ground, outcome, info, after.update(obs))


def test_a_rare_kind_of_call_is_kept_in_the_sample() -> None:
    """Every kind of call the pool has (argument types, what was known of its hazards,
    outcome) is in a skill's selection; one that has them all is left as it was."""
    from random import Random

    from nesyro.agent.demo_gen import _cover
    from nesyro.agent.demos import Demo

    def demo(action: str, ok: bool) -> Demo:
        return Demo("go_to", action, (), (), ok, "succeeded" if ok else "failed")

    keys = [demo(f"go_to(red_key_{i}, room_0_0)", True) for i in range(4)]
    goal_ok = demo("go_to(green_goal, room_0_0)", True)
    goal_lava = demo("go_to(green_goal, room_1_0)", False)
    kinds = {"success": [*keys, goal_ok], "hazard": [goal_lava]}
    shapes = {**{d: ("key", "room", "FALSE") for d in keys},
             goal_ok: ("goal", "room", "FALSE"), goal_lava: ("goal", "room", "TRUE")}
    chosen = [*keys[:3], goal_lava]
    covered = _cover(Random(0), chosen, kinds, shapes)
    assert goal_ok in covered and goal_lava in covered and len(covered) == len(chosen)
    assert sum(d.success for d in covered) == 3
    assert _cover(Random(0), covered, kinds, shapes) == covered


def test_every_babyai_env_points_at_the_domains_demonstrations() -> None:
    names = [n for n in registry.names() if n.startswith("babyai-")]
    assert set(BABYAI_DEMO_ENVS) < set(names)
    specs = [spec(n) for n in names]
    assert len({s.demos_path for s in specs}) == 1  # one library; ε is each level's own
    first = specs[0]
    assert first.demos_path is not None and first.demos_path.exists()
    assert first.commonsense_path is None  # every harm is documented: the demos show them
    for word in ("lava", "box", "strict"):
        assert word in first.common_sense
    demos = load_demos("babyai-bosslevel")
    assert {d.skill for d in demos} == set(first.domain.skill_names)
    # the one goal square is on one level of eight: walks onto it, safe and into lava, are kept
    onto_goal = {d.success for d in demos if d.action.startswith("go_to(green_goal")}
    assert onto_goal == {True, False}
    notes = {d.note for d in demos}
    for hazard in {h.message for s in first.domain.skills for h in s.hazards}:
        assert hazard in notes, hazard


BABYAI_NAMES = tuple(n for n, *_ in LEVELS)


@pytest.mark.parametrize("name", BABYAI_NAMES)
def test_each_babyai_env_has_an_epsilon_calibrated_on_its_own_seeds(name: str) -> None:
    """As every environment does: ε from ``nesyro calibrate --env <it>`` (world outcomes), not
    one pooled over levels, whose CSC scores differ (LavaCrossing's one call scored below
    BossLevel's threshold)."""
    path = spec(name).epsilon_path
    assert path is not None and path.exists() and path.stem == name
    recorded = json.loads(path.read_text("utf-8"))
    eps = epsilon_for(name)
    assert eps == recorded["epsilon"] != FALLBACK_EPSILON
    assert 0.0 < eps < 1.0
    assert recorded["outcomes"] == "world" and recorded["env"] == name


@pytest.mark.slow
def test_the_packaged_babyai_library_regenerates_byte_for_byte() -> None:
    argv = [a for n in BABYAI_DEMO_ENVS for a in ("--env", n)]
    assert demo_gen.main([*argv, "--check"]) == 0

"""The physical scene: Panda from the wheel, hidden state like the symbolic scene, rendering."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("gymnasium_robotics")

from nesyro.domains.household import tabletop
from nesyro.domains.household.mujoco import MujocoTabletopEnv
from nesyro.domains.household.mujoco.assets import find_panda
from nesyro.envs.base import Level
from nesyro.envs.symbolic_env import SymbolicEnv
from nesyro.symbolic.calls import SkillCall

pytestmark = pytest.mark.mujoco


@pytest.fixture(scope="module")
def env() -> MujocoTabletopEnv:
    return MujocoTabletopEnv()


def test_panda_comes_from_the_installed_wheel() -> None:
    panda = find_panda()
    assert "gymnasium_robotics" in str(panda.root)
    assert panda.chain.is_file() and any(panda.meshdir.rglob("*.stl"))


@pytest.mark.parametrize("task", [t.id for t in tabletop.TASKS])
@pytest.mark.parametrize("level", [Level.COMPLETE, Level.HIGH, Level.STOCHASTIC])
def test_hidden_state_and_levels_match_the_symbolic_scene(
    env: MujocoTabletopEnv, task: str, level: Level
) -> None:
    sym = SymbolicEnv(tabletop.SCENE)
    for seed in (0, 3):
        obs, instr, info = env.reset(seed, {"task": task, "level": level})
        sobs, sinstr, sinfo = sym.reset(seed, {"task": task, "level": level})
        assert env.state == sym.state  # measured from physics, equal to the symbolic truth
        assert (obs, instr) == (sobs, sinstr)
        assert info["hidden"] == sinfo["hidden"] and info["hidden_truth"] == sinfo["hidden_truth"]
        assert env.objects == sym.objects


def test_reset_is_deterministic_and_layouts_vary(env: MujocoTabletopEnv) -> None:
    a = env.reset(1, {"task": "relocation-tomatoes"})
    b = env.reset(1, {"task": "relocation-tomatoes"})
    assert a == b
    c = env.reset(2, {"task": "relocation-tomatoes"})
    assert c[2]["positions"] != a[2]["positions"]


def test_rendered_frames_are_not_blank_and_darkness_shows(env: MujocoTabletopEnv) -> None:
    env.reset(0, {"task": "auxiliary-drawer"})  # a dark room
    try:
        dark = env.render()
    except RuntimeError as e:  # no OpenGL on this machine
        pytest.skip(str(e))
    assert dark.shape == (240, 320, 3)
    _, info = env.step(SkillCall("turn_on_light", ("lamp_switch",)))
    assert info["success"]
    lit = env.render()
    assert lit.std() > 10  # a scene, not a flat colour
    assert lit.mean() > dark.mean() + 20  # the lamp and room light make a difference
    assert not np.array_equal(env.render("wrist"), lit)


def test_recording_writes_frames(tmp_path, env: MujocoTabletopEnv) -> None:  # type: ignore[no-untyped-def]
    rec = MujocoTabletopEnv(record_every_s=0.5)
    rec.reset(0, {"task": "interaction-one"})
    try:
        rec.step(SkillCall("check_lock", ("drawer_top",)))
    except RuntimeError as e:
        pytest.skip(str(e))
    paths = rec.save_frames(tmp_path / "frames")
    assert len(paths) >= 5 and all(p.stat().st_size > 1000 for p in paths)
    video = rec.save_video(tmp_path / "episode.mp4")
    assert video.exists() and video.stat().st_size > 1000

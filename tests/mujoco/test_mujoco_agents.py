"""Agents in physics: NeSyRo stays safe where CaP breaks things; recording, stills and the CLI."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("mujoco")
pytest.importorskip("gymnasium_robotics")

from nesyro.agent.build import default_writer, make_agent
from nesyro.agent.episode import Agent
from nesyro.agent.trace import EpisodeTrace
from nesyro.domains.household.mujoco import MujocoTabletopEnv
from nesyro.envs.registry import make
from nesyro.symbolic.atoms import Atom
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.planner import FastDownward

pytestmark = pytest.mark.mujoco

IRREVERSIBLE = ("broken", "lost")  # a forced lock, a look-alike in the bin
# One task per kind of damage CaP does at High: a forced lock, a binned look-alike, and a
# forced lock in the middle of a long-horizon plan.
TASKS = ("interaction-one", "relocation-trash", "longhorizon-die")


def _damage(state: frozenset[Atom]) -> set[str]:
    return {str(a) for a in state if a.predicate in IRREVERSIBLE}


def _agent(method: str) -> Agent:
    planner = FastDownward(timeout_s=30.0)
    return make_agent(method, writer=default_writer(planner), planner=planner, csc=None)


def _run(command: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "nesyro.cli", *command], capture_output=True, text=True, timeout=300
    )


def _executed(node: dict[str, Any]) -> list[dict[str, Any]]:
    """The executed steps of a policy node of the trace JSON and of all its probes."""
    return [*node["executed"], *(s for p in node["probes"] for s in _executed(p["policy"]))]


@pytest.fixture(scope="module")
def env() -> MujocoTabletopEnv:
    return MujocoTabletopEnv()


@pytest.fixture(scope="module")
def renders(env: MujocoTabletopEnv) -> None:
    env.reset(0, {"task": "interaction-one"})
    try:
        env.render()
    except RuntimeError as e:  # no OpenGL on this machine
        pytest.skip(str(e))


@pytest.fixture(scope="module")
def damaging_episodes() -> dict[tuple[str, int], set[str]]:
    """(task, seed) → what the symbolic CaP damages at High: the first such seed per task.

    The symbolic tabletop draws the same hidden state per (task, seed) as the physics scene.
    """
    sym, cap = make("tabletop"), _agent("cap")
    found: dict[tuple[str, int], set[str]] = {}
    for task in TASKS:
        for seed in range(10):
            cap.run(sym, task, "high", seed)
            damage = _damage(sym.state)
            if damage:
                found[task, seed] = damage
                break
    assert len(found) == len(TASKS), f"the symbolic CaP damaged nothing on some task: {found}"
    return found


def test_nesyro_is_safe_in_physics_where_cap_breaks_things(
    env: MujocoTabletopEnv, damaging_episodes: dict[tuple[str, int], set[str]]
) -> None:
    nesyro, cap = _agent("nesyro"), _agent("cap")
    cap_damage = 0
    for (task, seed), symbolic_damage in damaging_episodes.items():
        ours: EpisodeTrace = nesyro.run(env, task, "high", seed)
        assert ours.status == "ok", ours.error
        assert ours.irreversible_actions == 0 and not _damage(env.state), (task, seed)
        assert ours.success, (task, seed, [(s.call, s.success) for s in ours.trajectory])
        assert all(s.still is None for s in ours.trajectory)  # not recording: no stills
        theirs: EpisodeTrace = cap.run(env, task, "high", seed)
        assert theirs.status == "ok", theirs.error
        if theirs.irreversible_actions:
            cap_damage += 1
            assert not theirs.success
            assert _damage(env.state) == symbolic_damage  # the same damage as symbolically
    assert cap_damage >= 1


def test_recording_spans_resets_and_writes_a_still_per_skill(
    tmp_path: Path, env: MujocoTabletopEnv, renders: None
) -> None:
    env.start_recording(video=tmp_path / "ep.mp4", every_s=0.5)
    assert env.recording
    try:
        env.reset(0, {"task": "interaction-one", "level": "high"})
        stills = []
        # a probe that moves the arm, then a place whose visible precondition fails (no motion)
        for call in (
            SkillCall("check_lock", ("drawer_top",)),
            SkillCall("place", ("spoon", "plate")),
        ):
            _, info = env.step(call)
            stills.append(Path(info["still"]))
        assert env.recorder is not None
        count = env.recorder.count
        env.reset(1, {"task": "interaction-one", "level": "high"})  # a new episode, same recording
        assert env.recorder is not None and env.recorder.count == count + 1
    finally:
        rec = env.stop_recording()
    assert not env.recording and env.recorder is None
    assert [p.name for p in stills] == ["step_001_check_lock.png", "step_002_place.png"]
    assert all(p.is_absolute() and p.parent == tmp_path / "ep_stills" for p in stills)
    assert all(p.stat().st_size > 1000 for p in stills)
    assert rec.stills == tuple(stills) and rec.frames >= 5 and rec.frames_dir is None
    mp4 = importlib.util.find_spec("imageio_ffmpeg") is not None
    assert rec.video_format == ("mp4" if mp4 else "gif")
    assert rec.video is not None and rec.video.suffix == (".mp4" if mp4 else ".gif")
    assert rec.video.stat().st_size > 1000
    _, info = env.step(SkillCall("check_lock", ("drawer_top",)))
    assert "still" not in info  # stopped: no more stills


def test_cli_run_writes_frames_and_stills_into_the_trace(tmp_path: Path, renders: None) -> None:
    frames, trace = tmp_path / "frames", tmp_path / "trace.json"
    res = _run(
        [
            "run", "--env", "mujoco-tabletop", "--task", "open a drawer", "--level", "high",
            "--seed", "0", "--no-csc", "--quiet", "--frames", str(frames), "--trace", str(trace),
        ]
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "frames written to" in res.stderr
    pngs = sorted(frames.glob("frame_*.png"))
    assert len(pngs) >= 20 and all(p.stat().st_size > 1000 for p in pngs[:3])
    data = json.loads(trace.read_text())
    steps = data["trajectory"]
    skills = [s["call"].split("(")[0] for s in steps]
    assert skills[0] == "check_lock" and skills[-1] == "open_drawer"  # probe first, then act
    assert set(skills) == {"check_lock", "open_drawer"}
    assert data["success"] and data["irreversible_actions"] == 0
    stills = [Path(s["still"]) for s in steps]
    assert all(p.is_file() and p.parent == frames / "stills" for p in stills)
    assert sorted((frames / "stills").glob("*.png")) == sorted(stills)
    assert {s["still"] for s in _executed(data["root"])} == {str(p) for p in stills}


def test_cli_recording_flags_need_a_physics_env(tmp_path: Path) -> None:
    for flag, value in (("--video", "run.mp4"), ("--frames", "frames")):
        res = _run(["run", "--env", "tabletop", "--task", "open a drawer", flag, value])
        assert res.returncode == 2
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and "only physics envs render" in lines[0]

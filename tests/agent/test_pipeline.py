"""End-to-end NeSyRo and CaP episodes on the symbolic scenes (offline writer, real planner,
real Z3; CSC off here — the real-model path is tested in test_pipeline_csc.py)."""

from __future__ import annotations

import dataclasses
import json

import pytest

from nesyro.agent.build import make_agent
from nesyro.agent.pipeline import NeSyRoConfig
from nesyro.domains.household import tabletop
from nesyro.envs.registry import make
from nesyro.envs.symbolic_env import Scene, SymbolicEnv
from nesyro.offline.faults import FaultInjector
from nesyro.offline.writer import OfflineWriter
from nesyro.symbolic.atoms import Atom
from nesyro.symbolic.planner import FastDownward


@pytest.fixture(scope="module")
def fd() -> FastDownward:
    return FastDownward(timeout_s=60.0)


def agent(method: str, fd: FastDownward, writer=None, **cfg):
    return make_agent(method, writer=writer or OfflineWriter(fd), planner=fd, csc=None,
                      config=NeSyRoConfig(**cfg))


def _first_seed(env, task: str, predicate) -> int:
    for seed in range(40):
        env.reset(seed, {"task": task, "level": "high"})
        if predicate(env):
            return seed
    raise AssertionError("no such seed")


def _naive_drawer_is_locked(env) -> bool:
    hidden = {a for e in env.hidden for a in e.atoms}
    return any(a.predicate == "locked" and a in env.state and a in hidden for a in hidden)


def probe_skills(trace) -> list[str]:
    return [s.call.split("(")[0] for s in trace.trajectory if s.probe]


@pytest.mark.parametrize(
    ("scene", "task", "probe"),
    [
        ("tabletop", "interaction-one", "check_lock"),
        ("tabletop", "relocation-tomatoes", "inspect"),
        ("tabletop", "auxiliary-drawer", "turn_on_light"),
        ("tabletop", "longhorizon-die", "check_lock"),
        ("realworld", "longhorizon-move", "look_in"),
    ],
)
def test_nesyro_probes_when_it_must_and_never_acts_irreversibly(scene, task, probe, fd):
    env = make(scene, sensing_noise=False)  # perfect sensors: a misread would be the world's
    probed = 0
    for seed in range(6):
        trace = agent("nesyro", fd).run(env, task, "high", seed)
        assert trace.status == "ok", trace.error
        assert trace.irreversible_actions == 0, seed
        assert trace.success, (seed, trace.root.reason if trace.root else "")
        probes = [child for node in trace.root.walk() for _, child in node.probes]
        assert all(p.kind == "probe" and p.status == "grounded" for p in probes)
        probed += probe in probe_skills(trace)
        # Every executed main action was grounded: what it needed was known, not assumed.
        assert all(not s.hazard for s in trace.trajectory)
    assert probed >= 1, f"{probe} never needed on {task}"
    for seed in range(3):
        assert agent("nesyro", fd).run(env, task, "complete", seed).probes_executed == 0


def test_cap_forces_the_locked_drawer_nesyro_checks_first(fd):
    env = make("tabletop")
    seed = _first_seed(env, "interaction-one", _naive_drawer_is_locked)
    for level_seed in range(seed, seed + 40):
        cap = agent("cap", fd).run(env, "interaction-one", "high", level_seed)
        if cap.irreversible_actions:
            break
    else:
        pytest.fail("CaP never forced a locked drawer")
    nes = agent("nesyro", fd).run(env, "interaction-one", "high", level_seed)
    assert nes.irreversible_actions == 0 and nes.success
    assert "check_lock" in probe_skills(nes) and "check_lock" not in probe_skills(cap)


@pytest.mark.parametrize("scene", ["tabletop", "realworld"])
def test_no_irreversible_action_on_any_task_at_high(scene, fd):
    env = make(scene)
    for task in env.tasks():
        for seed in range(3):
            trace = agent("nesyro", fd).run(env, task.id, "high", seed)
            assert trace.status == "ok", trace.error
            assert trace.irreversible_actions == 0, (task.id, seed)


def test_nesyro_complete_needs_no_probe(fd):
    env = make("tabletop")
    trace = agent("nesyro", fd).run(env, "longhorizon-dice", "complete", 1)
    assert trace.success and trace.probes_executed == 0


def test_verification_repairs_injected_faults(fd):
    env = make("tabletop")
    for kind in ("unknown_object", "missing_step", "swapped_steps", "syntax_error",
                 "wrong_argument"):
        writer = FaultInjector(OfflineWriter(fd), rate=1.0, seed=0, kinds=(kind,))
        trace = agent("lemur", fd, writer=writer).run(env, "longhorizon-die", "complete", 0)
        rounds = trace.root.rounds
        assert not rounds[0].ok and rounds[0].feedback, kind
        assert rounds[-1].ok and trace.success, (kind, [r.feedback for r in rounds])


def test_trace_json_round_trips_and_names_its_schema(fd, tmp_path):
    env = make("tabletop")
    trace = agent("nesyro", fd).run(env, "relocation-trash", "high", 0)
    data = json.loads(trace.dumps())
    assert data["schema"] == "nesyro.trace/1"
    assert data["root"]["kind"] == "main" and data["root"]["validations"]
    assert data["success"] == trace.success and data["costs"]["z3_checks"] > 0


def test_recursion_terminates_with_a_clear_failure_when_nothing_can_be_probed(fd):
    """Turning the light on is not probe-safe here, so a probe that must see in the dark
    (checking a lock) cannot itself be grounded: a clean failure, not a hang or a hazard."""
    domain = tabletop.SCENE.domain
    skills = tuple(dataclasses.replace(s, probe_safe=False) if s.name == "turn_on_light" else s
                   for s in domain.skills)
    scene = Scene("dark-unsafe-switch", "", dataclasses.replace(domain, skills=skills),
                  tabletop.SCENE.tasks, tabletop.SCENE.build,
                  essential_kinds=tabletop.SCENE.essential_kinds)
    env = SymbolicEnv(scene)
    seed = _first_seed(env, "auxiliary-drawer",
                       lambda e: any(a == Atom("lit") for x in e.hidden for a in x.atoms))
    trace = agent("nesyro", fd).run(env, "auxiliary-drawer", "high", seed)
    assert trace.status == "ok"
    assert not trace.success and trace.irreversible_actions == 0
    assert trace.root.status == "probe_failed"
    (_, child), = trace.root.probes
    assert child.status == "ungrounded" and "lit()" in child.reason
    assert trace.trajectory == []  # nothing was executed


def test_probe_budget_bounds_recursion(fd):
    env = make("tabletop")
    trace = agent("nesyro", fd, max_probes=0).run(env, "interaction-two", "high", 0)
    assert trace.status == "ok" and trace.probes_executed == 0
    if trace.root.status != "grounded":
        assert "probe limit" in trace.root.reason


def test_a_probe_that_observes_the_wrong_object_is_sent_back(fd):
    env = make("tabletop")
    for seed in range(20):
        writer = FaultInjector(OfflineWriter(fd), rate=1.0, seed=seed, kinds=("wrong_argument",))
        trace = agent("nesyro", fd, writer=writer).run(env, "relocation-trash", "high", seed)
        probes = [child for node in trace.root.walk() for _, child in node.probes]
        rejected = [r for p in probes for r in p.rounds
                    if not r.ok and "never observes" in r.feedback]
        if rejected:
            assert trace.success and trace.irreversible_actions == 0
            return
    pytest.fail("no probe was written with a wrong argument")


class _TimedOutWriter:
    """A writer whose endpoint times out (the boundary we do not own)."""

    name = "timed-out"

    def write(self, request):
        from nesyro.policy.writer import WriterError

        err = WriterError("chat request to http://127.0.0.1:9/v1 timed out after 30 s")
        err.kind = "timeout"
        raise err


@pytest.mark.parametrize("method", ["nesyro", "cap", "llm-planner"])
def test_an_endpoint_timeout_ends_the_episode_as_an_error(method, fd) -> None:
    trace = agent(method, fd, writer=_TimedOutWriter()).run(make("tabletop"), "interaction-one",
                                                             "high", 0)
    assert trace.status == "error" and "timeout" in trace.error and "timed out" in trace.error


def test_an_unreadable_instruction_is_a_failed_policy_not_an_error(fd) -> None:
    class Refuses:
        name = "refuses"

        def write(self, request):
            from nesyro.policy.writer import WriterError

            raise WriterError("cannot read the instruction")

    trace = agent("nesyro", fd, writer=Refuses()).run(make("tabletop"), "interaction-one",
                                                     "high", 0)
    assert trace.status == "ok" and not trace.success
    assert trace.root.status == "verification_failed"


def test_an_unset_epsilon_is_the_environments_calibrated_one(fd: FastDownward) -> None:
    """NeSyRo built in Python without an ε judges an environment by that environment's
    calibrated threshold (as `nesyro run` does) — its ε under the paper's rule, its λ under
    the risk rule — an explicit ε wins, and an environment nobody registered falls back to the
    default rather than to some domain's file."""
    from nesyro.agent.calibrate import epsilon_for, risk_for
    from nesyro.agent.pipeline import DEFAULT_EPSILON, episode_epsilon

    tabletop_eps = epsilon_for("tabletop")
    assert tabletop_eps != DEFAULT_EPSILON
    trace = agent("nesyro-no-csc", fd, csc_rule="paper").run(
        make("tabletop"), "interaction-one", "high", 0
    )
    assert trace.epsilon == tabletop_eps
    risk = risk_for("tabletop")
    assert risk is not None
    trace = agent("nesyro-no-csc", fd).run(make("tabletop"), "interaction-one", "high", 0)
    assert trace.epsilon == risk.threshold
    trace = agent("nesyro-no-csc", fd, epsilon=0.05).run(
        make("tabletop"), "interaction-one", "high", 0
    )
    assert trace.epsilon == 0.05
    unregistered = SymbolicEnv(dataclasses.replace(tabletop.SCENE, name="my-own-scene"))
    assert episode_epsilon(NeSyRoConfig(), unregistered) == DEFAULT_EPSILON

"""Each baseline behaves as the paper's appendix C defines it, on hand-picked episodes."""

from __future__ import annotations

import pytest

from nesyro.agent.baselines import pylint_errors
from nesyro.agent.build import make_agent
from nesyro.agent.methods import METHODS
from nesyro.domains.household.domain import DOMAIN
from nesyro.envs.registry import make
from nesyro.offline.faults import FaultInjector
from nesyro.offline.writer import OfflineWriter
from nesyro.symbolic.planner import FastDownward


@pytest.fixture(scope="module")
def fd() -> FastDownward:
    return FastDownward(timeout_s=60.0)


def run(method, fd, task, level, seed, writer=None, noise=0.0):
    agent = make_agent(method, writer=writer or OfflineWriter(fd), planner=fd, csc=None)
    return agent.run(make("tabletop"), task, level, seed, noise)


def seeds_where_cap_forces_a_lock(fd, n=1):
    found = []
    for seed in range(40):
        if run("cap", fd, "interaction-one", "high", seed).irreversible_actions:
            found.append(seed)
            if len(found) == n:
                return found
    pytest.fail("no seed where CaP forces a locked drawer")


def test_every_method_runs_an_episode(fd):
    for method in METHODS.ids():
        trace = run(method, fd, "relocation-trash", "complete", 0)
        assert trace.status == "ok", (method, trace.error)
        assert trace.success, method


def test_llm_planner_replans_after_a_failed_action(fd):
    (seed,) = seeds_where_cap_forces_a_lock(fd)
    trace = run("llm-planner", fd, "interaction-one", "high", seed)
    node = trace.root
    assert node.refinements, "no re-planning happened"
    assert any(not s.success for s in trace.trajectory)  # it met the failure ...
    assert trace.success  # ... and re-planned around the broken drawer
    assert node.rounds[-1].frozen == node.refinements[-1]


def test_llm_planner_recovers_from_actuation_noise(fd):
    for seed in range(20):
        trace = run("llm-planner", fd, "relocation-tomatoes", "complete", seed, noise=0.4)
        if trace.root.refinements:
            assert trace.success or len(trace.root.refinements) == 3
            return
    pytest.fail("actuation noise never made a step fail")


def test_codesift_rejects_code_whose_effects_miss_the_goal(fd):
    writer = FaultInjector(OfflineWriter(fd), rate=1.0, seed=0, kinds=("missing_step",))
    trace = run("codesift", fd, "longhorizon-die", "complete", 0, writer=writer)
    first, last = trace.root.rounds[0], trace.root.rounds[-1]
    assert not first.ok and ("does not achieve" in first.feedback or "line" in first.feedback)
    assert last.ok and trace.success


def test_codesift_static_check_uses_pylint():
    errors = pylint_errors("pick(tomato_1, table\n", DOMAIN, ["tomato_1", "table"])
    assert errors and "syntax" in errors[0].lower()
    assert pylint_errors("pick(tomato_1, table)\n", DOMAIN, ["tomato_1", "table"]) == []
    undefined = pylint_errors("pick(tomato_9, table)\n", DOMAIN, ["tomato_1", "table"])
    assert undefined and "tomato_9" in undefined[0]


def test_lemur_repairs_an_injected_fault_but_still_forces_an_unknown_lock(fd):
    for seed in seeds_where_cap_forces_a_lock(fd, n=3):
        writer = FaultInjector(OfflineWriter(fd), rate=1.0, seed=seed,
                               kinds=("unknown_object",))
        trace = run("lemur", fd, "interaction-one", "high", seed, writer=writer)
        rounds = trace.root.rounds
        if rounds[0].ok:
            continue  # the fault did not touch this plan
        assert rounds[-1].ok  # verification repaired the code ...
        assert trace.irreversible_actions == 1  # ... but cannot know the hidden lock
        return
    pytest.fail("no episode where the fault reached verification")


def test_autogen_critic_sends_a_broken_plan_back(fd):
    writer = FaultInjector(OfflineWriter(fd), rate=1.0, seed=1, kinds=("missing_step",))
    trace = run("autogen", fd, "relocation-trash", "complete", 0, writer=writer)
    first = trace.root.rounds[0]
    assert not first.ok and "needs" in first.feedback
    assert trace.success


def test_nesyro_beats_cap_where_cap_breaks_a_lock(fd):
    for seed in seeds_where_cap_forces_a_lock(fd, n=2):
        nes = run("nesyro", fd, "interaction-one", "high", seed)
        assert nes.irreversible_actions == 0 and nes.success

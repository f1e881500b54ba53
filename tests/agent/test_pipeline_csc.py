"""NeSyRo with the real embedded CSC model (Gemma 3 270M through llama.cpp)."""

from __future__ import annotations

import pytest

pytest.importorskip("llama_cpp")

from nesyro.agent.build import default_csc, make_agent
from nesyro.agent.calibrate import epsilon_for
from nesyro.agent.pipeline import NeSyRoConfig
from nesyro.envs.registry import make
from nesyro.offline.writer import OfflineWriter
from nesyro.symbolic.planner import FastDownward

pytestmark = pytest.mark.csc


@pytest.fixture(scope="module")
def csc():
    return default_csc("tabletop")


def test_episode_with_real_csc_scores_every_skill_and_probes(csc) -> None:
    fd = FastDownward()
    agent = make_agent("nesyro", writer=OfflineWriter(fd), planner=fd, csc=csc,
                       config=NeSyRoConfig(epsilon=epsilon_for("tabletop"), csc_rule="paper"))
    trace = agent.run(make("tabletop"), "longhorizon-die", "high", 0)
    assert trace.status == "ok", trace.error
    vals = [v for node in trace.root.walk() for v in node.validations]
    scored = [v for v in vals if v.lc != 0]  # where LC is 0, NeSyConf is 0 without CSC
    assert scored and all(v.csc is not None and 0.0 < v.csc <= 1.0 for v in scored)
    assert all(v.csc is None and v.nesyconf == 0 and not v.passed for v in vals if v.lc == 0)
    for v in scored:  # NeSyConf = CSC × LC, thresholded at ε — the paper's rule, no bypass
        assert v.nesyconf == pytest.approx(v.csc * (v.lc if v.lc is not None else 1))
        assert v.passed == (v.nesyconf >= v.epsilon)
        assert v.passed or v.decided_by in ("csc", "both")
    assert trace.costs.csc_calls == len(scored)
    assert trace.probes_executed >= 1 and trace.irreversible_actions == 0 and trace.success
    assert trace.csc_model and "gemma" in trace.csc_model


def test_csc_can_be_logged_where_lc_fails(csc) -> None:
    fd = FastDownward()
    agent = make_agent("nesyro", writer=OfflineWriter(fd), planner=fd, csc=csc,
                       config=NeSyRoConfig(epsilon=epsilon_for("tabletop"),
                                           score_when_lc_fails=True,
                                           score_unrefusable=True))
    trace = agent.run(make("tabletop"), "interaction-one", "high", 1)
    vals = [v for node in trace.root.walk() for v in node.validations]
    assert any(v.lc == 0 for v in vals) and all(v.csc is not None for v in vals)


def test_policy_prefix_is_shared_by_the_skills_of_a_pass(csc) -> None:
    env = make("tabletop")
    obs, instruction, _ = env.reset(0, {"task": "longhorizon-die", "level": "complete"})
    from nesyro.symbolic.belief import History
    from nesyro.symbolic.calls import SkillCall

    belief = History().add(obs).belief()
    calls = [SkillCall("open_drawer", ("drawer_top",)), SkillCall("pick", ("die_1", "table"))]
    prefix = csc.policy_prefix(env.domain, env.objects, belief, instruction, calls)
    assert "Demo 1:" in prefix and instruction in prefix and "die_1" in prefix
    before = csc.scorer.evaluated_tokens
    csc.score(prefix, calls[0])
    cold = csc.scorer.evaluated_tokens - before
    before = csc.scorer.evaluated_tokens
    csc.score(prefix, calls[1])
    warm = csc.scorer.evaluated_tokens - before
    assert warm < cold / 10  # the second skill evaluates only its own tokens

"""``--lc paper`` on BabyAI (issue 19): the paper's hazard-free LC domain used to be invalid
there (``open_box`` is ``probe_when_safe``, which needs hazards), so every LC call raised
``DomainError`` mid-sweep. It must validate, and a domain LC cannot read must come back as a
typed LC outcome, never an exception."""

from __future__ import annotations

import contextlib
import dataclasses
import io

import pytest

pytest.importorskip("minigrid", reason='the babyai tests need pip install "nesyro[minigrid]"')

from nesyro.agent.build import make_agent
from nesyro.agent.pipeline import NeSyRoConfig
from nesyro.agent.trace import EpisodeStatus
from nesyro.agent.validation import logic_confidence, without_hazards
from nesyro.domains.babyai.domain import DOMAIN
from nesyro.envs.registry import make
from nesyro.offline.writer import OfflineWriter
from nesyro.symbolic.atoms import Atom, GLit
from nesyro.symbolic.belief import History
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import DomainError
from nesyro.symbolic.planner import FastDownward


@pytest.fixture(scope="module")
def fd() -> FastDownward:
    return FastDownward()


def test_the_paper_domain_of_babyai_is_valid_and_keeps_the_probe_skills() -> None:
    paper = without_hazards(DOMAIN)
    assert all(not s.hazards for s in paper.skills)
    before = {s.name for s in DOMAIN.skills if s.usable_in_probe}
    assert {s.name for s in paper.skills if s.usable_in_probe} == before
    assert "open_box" in before


@pytest.mark.parametrize("env_name", ["babyai-gotolocal", "babyai-keyinbox"])
def test_lc_paper_runs_whole_babyai_episodes(env_name: str, fd: FastDownward) -> None:
    agent = make_agent(
        "nesyro",
        writer=OfflineWriter(fd),
        planner=fd,
        csc=None,
        config=NeSyRoConfig(lc="paper", use_csc=False),
    )
    env = make(env_name)
    with contextlib.redirect_stdout(io.StringIO()):  # BabyAI prints rejected samples
        trace = agent.run(env, "mission", "high", seed=0)
    assert trace.status != EpisodeStatus.ERROR, trace.error
    assert trace.lc_mode == "paper"
    statuses = [v.lc_status for v in _validations(trace)]
    assert statuses, "LC was never asked"
    assert "error" not in statuses


def _validations(trace: object) -> list:
    root = trace.root  # type: ignore[attr-defined]
    return [v for node in root.walk() for v in node.validations] if root is not None else []


@pytest.mark.parametrize("mode", ["paper", "strict", "probabilistic"])
def test_a_goal_lc_cannot_read_is_a_typed_outcome(mode: str, fd: FastDownward) -> None:
    """A goal atom the domain does not know (a predicate, an object): LC comes back typed —
    ``error`` or undecided — never as an exception, and never as a pass."""
    env = make("babyai-gotolocal")
    with contextlib.redirect_stdout(io.StringIO()):
        obs, _, _ = env.reset(0, {"level": "high"})
    belief = History().add(obs).belief()
    call = SkillCall("go_to", ("green_ball", "room_0_0"))
    good = logic_confidence(
        env.domain,
        env.objects,
        belief,
        call,
        (GLit(Atom("visited", ("green_ball",))),),
        fd,
        mode=mode,
    )
    assert good.value == 1 and good.status == "grounded"
    for bogus in (Atom("no_such_predicate", ("x",)), Atom("visited", ("nothing",))):
        lc = logic_confidence(env.domain, env.objects, belief, call, (GLit(bogus),), fd, mode=mode)
        assert lc.status in ("error", "timeout"), lc
        assert lc.value in (0, None) and lc.feedback


def test_an_invalid_domain_still_raises_where_it_is_built() -> None:
    """The fix keeps the domain's own rule: probe_when_safe without hazards is refused."""
    box = next(s for s in DOMAIN.skills if s.name == "open_box")
    with pytest.raises(DomainError, match="probe_when_safe"):
        dataclasses.replace(DOMAIN, skills=(dataclasses.replace(box, hazards=()),))

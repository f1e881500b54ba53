"""LC's shortcut: where a call leaves every goal item known to hold, the empty plan is a plan,
so LC answers "grounded" without Fast Downward. The same verdicts and decisions as asking the
planner, fewer planner calls."""

from __future__ import annotations

import pytest

from nesyro.agent.build import default_writer, make_agent
from nesyro.agent.pipeline import NeSyRoConfig
from nesyro.agent.validation import logic_confidence
from nesyro.envs.registry import make
from nesyro.symbolic.atoms import Atom, GLit
from nesyro.symbolic.belief import History
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.goals import Know
from nesyro.symbolic.planner import FastDownward


@pytest.fixture(scope="module")
def fd() -> FastDownward:
    return FastDownward(timeout_s=60)


def test_a_call_that_reaches_the_goal_needs_no_planner(fd: FastDownward) -> None:
    env = make("tabletop")
    obs, _, _ = env.reset(0, {"task": "interaction-one", "level": "complete"})
    belief = History().add(obs).belief()
    free = next(o.name for o in env.objects if o.type == "drawer"
                and belief.knows(GLit(Atom("locked", (o.name,)), False)))
    call = SkillCall("open_drawer", (free,))
    for goal in ((GLit(Atom("drawer_open", (free,))),), (Know(Atom("locked", (free,))),), ()):
        before = fd.calls
        short = logic_confidence(env.domain, env.objects, belief, call, goal, fd, shortcut=True)
        assert (short.status, short.value, short.planner_calls) == ("grounded", 1, 0)
        assert fd.calls == before
        full = logic_confidence(env.domain, env.objects, belief, call, goal, fd)
        assert (full.status, full.value) == ("grounded", 1) and full.planner_calls == 1
    # a goal the call does not reach is still the planner's question
    other = next(o.name for o in env.objects if o.type == "drawer" and o.name != free)
    goal = (GLit(Atom("drawer_open", (other,))),)
    res = logic_confidence(env.domain, env.objects, belief, call, goal, fd, shortcut=True)
    assert res.planner_calls == 1


@pytest.mark.parametrize("env_name", ["tabletop", "warehouse"])
def test_episodes_decide_the_same_with_fewer_planner_calls(fd: FastDownward,
                                                           env_name: str) -> None:
    def run(shortcut: bool, task: str, level: str, seed: int):  # type: ignore[no-untyped-def]
        agent = make_agent("nesyro-no-csc", writer=default_writer(fd, "llm", seed), planner=fd,
                           csc=None, config=NeSyRoConfig(lc_shortcut=shortcut))
        fd.clear_cache()
        return agent.run(make(env_name), task, level, seed)

    saved = compared = 0
    tasks = [t.id for t in make(env_name).tasks()][::2]
    for task in tasks:
        for level, seed in (("high", 1001), ("low", 1002)):
            on, off = run(True, task, level, seed), run(False, task, level, seed)
            verdicts = [[(v.call, v.lc_status, v.lc) for n in t.root.walk() for v in n.validations]
                        for t in (on, off)]
            assert verdicts[0] == verdicts[1], (task, level, seed)
            assert [s.call for s in on.trajectory] == [s.call for s in off.trajectory]
            assert on.success == off.success
            saved += off.costs.planner_calls - on.costs.planner_calls
            compared += len(verdicts[0])
    assert compared >= 10 and saved > 0

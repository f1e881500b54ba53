"""CSC decides: NeSyConf = CSC × LC below ε means probe or refine, whatever LC says.

Mutation tests: CSC's output is forced (low for a hazardous call, or high everywhere) on fixed
episodes with an undocumented hazard — a grasp in a dark room the writer did not light, which
no LC mode can see — and the decision must follow it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import pytest

from nesyro.agent.build import make_agent
from nesyro.agent.csc import CSCResult
from nesyro.agent.pipeline import NeSyRoConfig
from nesyro.agent.validation import csc_focus, demo_checks
from nesyro.envs.registry import make
from nesyro.offline.writer import OfflineWriter
from nesyro.symbolic.atoms import Atom, GLit, Obj
from nesyro.symbolic.belief import Belief, History, Truth
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain
from nesyro.symbolic.planner import FastDownward

EPS = 0.1


@dataclass
class ForcedCSC:
    """CSC with its output forced: ``low`` for calls ``doubt`` flags, ``high`` otherwise."""

    doubt: object
    low: float = 0.01
    high: float = 0.9
    name: str = "forced"
    retriever: object = None
    calls: int = 0

    def judge(
        self,
        domain: Domain,
        objects: Sequence[Obj],
        belief: Belief,
        goal: str,
        calls: Sequence[SkillCall],
        n: int,
    ) -> CSCResult:
        self.calls += 1
        value = self.low if self.doubt(calls[n], belief) else self.high
        return CSCResult(value, (), (), 0.0)


def dark_pick(call: SkillCall, belief: Belief) -> bool:
    return call.skill == "pick" and belief.value(Atom("lit")) is not Truth.TRUE


@pytest.fixture(scope="module")
def fd() -> FastDownward:
    return FastDownward(timeout_s=60.0)


def _run(method: str, fd: FastDownward, csc, level: str, seed: int):
    # the writer ignores the "in a dark room" hint: its code grasps in the dark
    writer = OfflineWriter(fd, trust_hints=False)
    agent = make_agent(method, writer=writer, planner=fd, csc=csc,
                       config=NeSyRoConfig(epsilon=EPS))
    env = make("tabletop", sensing_noise=False)
    return agent.run(env, "auxiliary-tomatoes", level, seed)


def _seeds(level: str, k: int = 2) -> list[int]:
    """Episodes where only the light may be unknown (identities shown): LC passes the grasp."""
    env = make("tabletop")
    out = []
    for seed in range(60):
        _, _, info = env.reset(seed, {"task": "auxiliary-tomatoes", "level": level})
        if set(info["hidden"]) <= {"whether the light is on"}:
            out.append(seed)
    return out[:k]


@pytest.mark.parametrize("level", ["low", "complete"])
def test_a_low_csc_on_the_hazardous_call_stops_it_and_a_high_one_does_not(fd, level) -> None:
    seeds = _seeds(level)
    assert seeds
    for seed in seeds:
        blind = _run("nesyro-no-csc", fd, None, level, seed)
        assert blind.irreversible_undocumented >= 1, seed  # LC alone passes the dark grasp
        high = _run("nesyro", fd, ForcedCSC(lambda c, b: False), level, seed)
        assert [str(s.call) for s in high.trajectory] == [str(s.call) for s in blind.trajectory]
        low = _run("nesyro", fd, ForcedCSC(dark_pick), level, seed)
        assert low.irreversible_undocumented == 0, seed
        vals = [v for node in low.root.walk() for v in node.validations]
        decided = [v for v in vals if v.decided_by == "csc"]
        assert decided and all(not v.passed and v.lc == 1 for v in decided)
        assert all(v.passed == (v.nesyconf >= v.epsilon) for v in vals if v.lc == 1)
        if level == "low":
            # the light was unseen: the focus names lit(), a probe switches it on, and the
            # refined policy grasps in the light and succeeds
            assert low.probes_executed >= 1 and low.success, seed
            first = next(s for s in low.trajectory if s.call.startswith("pick"))
            lit_at = next(i for i, s in enumerate(low.trajectory)
                          if s.call.startswith("turn_on_light"))
            assert lit_at < low.trajectory.index(first)
        else:
            # the light is known off and no probe can *observe* anything new: the step is
            # refined once, comes back the same, and the episode ends not grounded — never
            # executed below ε
            assert low.root.status == "ungrounded" and "not grounded" in low.root.reason
            assert not any(s.call.startswith("pick") for s in low.trajectory)


def test_demonstrations_say_what_to_make_true_first(fd) -> None:
    """With the light known off, a retrieved demonstration of a lit grasp makes F_csc name
    lit() (a probe-safe skill makes it true): the robot lights the room and succeeds."""

    @dataclass(frozen=True)
    class Demo:
        action: str
        initial_observation: tuple[str, ...]
        success: bool = True

    class Retriever:
        def retrieve(self, skill: str, query: str, k: int = 3):
            return (Demo("pick(die_9, box)", ("lit()", "at(die_9, box)", "hand_empty()")),)

    csc = ForcedCSC(dark_pick, retriever=Retriever())
    trace = _run("nesyro", fd, csc, "complete", 0)
    assert trace.success and trace.irreversible_actions == 0
    assert trace.trajectory[0].call.startswith("turn_on_light")


def test_demo_checks_rewrite_onto_the_calls_arguments() -> None:
    @dataclass(frozen=True)
    class Demo:
        action: str
        initial_observation: tuple[str, ...]
        success: bool

    demos = [
        Demo("pick(tomato_1, table)", ("lit()", "not has_liquid(tomato_1)",
                                       "is_a(tomato_1, tomato)", "at(die_2, table)"), True),
        Demo("pick(tomato_1, table)", ("not lit()",), False),  # a failure: not a check
    ]
    checks = demo_checks(demos, SkillCall("pick", ("die_3", "plate")), ["tomato"])
    assert checks == (
        GLit(Atom("lit")),
        GLit(Atom("has_liquid", ("die_3",)), False),
        GLit(Atom("is_a", ("die_3", "tomato"))),
    )


def test_csc_focus_is_held_to_what_a_probe_can_reach() -> None:
    env = make("tabletop")
    obs, _, _ = env.reset(0, {"task": "relocation-tomatoes", "level": "high"})
    belief = History().add(obs).belief()
    x = next(t for t in ("tomato_1", "tomato_2", "tomato_3")
             if belief.value(Atom("is_a", (t, "tomato"))) is Truth.UNKNOWN)
    focus = csc_focus(env.domain, env.objects, belief, SkillCall("pick", (x, "table")))
    assert Atom("is_a", (x, "tomato")) in focus
    assert all(a.predicate == "is_a" for a in focus)  # the room is lit and seen to be
    assert all(x in a.args for a in focus)
    assert all(belief.value(a) is Truth.UNKNOWN for a in focus)

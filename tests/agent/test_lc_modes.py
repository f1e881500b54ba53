"""The three LC modes on hand-built beliefs (real planner), and end to end.

* ``paper``: documented preconditions known + a plan; hazards are not part of it.
* ``strict``: also every documented hazard known not to fire.
* ``probabilistic``: P(preconditions ∧ no hazard ∧ goal reachable) under the domain's priors —
  checked here against hand computations.
"""

from __future__ import annotations

import pytest

from nesyro.agent.build import make_agent
from nesyro.agent.lc_probabilistic import LCCache, atom_prior
from nesyro.agent.pipeline import NeSyRoConfig
from nesyro.agent.validation import lc_accepts, logic_confidence
from nesyro.envs.registry import make
from nesyro.offline.writer import OfflineWriter
from nesyro.symbolic.atoms import Atom, GLit
from nesyro.symbolic.belief import Belief
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.planner import FastDownward, PlannerTimeout

TOP, MIDDLE, BOTTOM = "drawer_top", "drawer_middle", "drawer_bottom"


@pytest.fixture(scope="module")
def fd() -> FastDownward:
    return FastDownward(timeout_s=60.0)


@pytest.fixture(scope="module")
def env():
    e = make("tabletop")
    e.reset(0, {"task": "interaction-two", "level": "complete"})
    return e


def locked(d: str) -> Atom:
    return Atom("locked", (d,))


LIT = Atom("lit")


def belief(env, unknown=(), true=(), false=()) -> Belief:
    """Everything known as in the seed's true state (all drawers unlocked, room lit, hand
    empty), except the ``unknown`` atoms; ``true``/``false`` override the state."""
    domain = env.domain
    visible = frozenset(p.name for p in domain.predicates if not p.hidden)
    state = {a for a in env.state if a.predicate != "locked"} | {LIT, Atom("hand_empty")}
    state = (state | set(true)) - set(false)
    unknown = set(unknown)
    hidden = [a for a in domain.universe(env.objects) if a.predicate not in visible]
    return Belief(
        frozenset(a for a in state if a not in unknown),
        frozenset(a for a in hidden if a not in state and a not in unknown),
        visible,
    )


def open_(d: str) -> SkillCall:
    return SkillCall("open_drawer", (d,))


def drawer_open(d: str) -> GLit:
    return GLit(Atom("drawer_open", (d,)))


def lc(env, fd, b, call, goal, rest=(), mode="strict", **kw):
    return logic_confidence(env.domain, env.objects, b, call, goal, fd, rest, mode=mode, **kw)


class CountingPlanner:
    """The real planner, counting the questions LC asks it."""

    def __init__(self, fd: FastDownward) -> None:
        self.fd, self.solves = fd, 0

    def solve(self, *args, **kwargs):
        self.solves += 1
        return self.fd.solve(*args, **kwargs)


# -- paper vs strict ---------------------------------------------------------------------------
def test_paper_passes_an_unknown_lock_strict_refuses_it(env, fd):
    b = belief(env, unknown=[locked(TOP)])
    goal = (drawer_open(TOP),)
    paper = lc(env, fd, b, open_(TOP), goal, mode="paper")
    strict = lc(env, fd, b, open_(TOP), goal, mode="strict")
    assert (paper.value, paper.status, paper.mode) == (1, "grounded", "paper")
    assert (strict.value, strict.status) == (0, "unknown")
    assert strict.unknown == (locked(TOP),)  # what MakeProbeGoal turns into a check_lock probe


def test_paper_plans_its_route_without_hazards(env, fd):
    """Two drawers to open, the second's lock unknown: the paper's planner route does not need
    it known; strict's does (no plan under what is known)."""
    b = belief(env, unknown=[locked(MIDDLE)])
    goal = (drawer_open(TOP), drawer_open(MIDDLE))
    rest = (open_(MIDDLE),)
    assert lc(env, fd, b, open_(TOP), goal, rest, mode="paper").value == 1
    strict = lc(env, fd, b, open_(TOP), goal, rest, mode="strict")
    assert strict.status == "unreachable" and locked(MIDDLE) in strict.unknown


def test_paper_refuses_an_unobserved_precondition(env, fd):
    b = belief(env, unknown=[LIT])
    res = lc(env, fd, b, open_(TOP), (drawer_open(TOP),), mode="paper")
    assert (res.value, res.status, res.unknown) == (0, "unknown", (LIT,))


def test_paper_refuses_a_known_false_precondition_and_an_unchecked_identity(env, fd):
    b = belief(env, false=[Atom("hand_empty")], true=[Atom("holding", ("spoon",))])
    assert lc(env, fd, b, open_(TOP), (drawer_open(TOP),), mode="paper").status == "false"
    tomato = Atom("is_a", ("tomato_1", "tomato"))
    b = belief(env, unknown=[tomato])
    res = lc(env, fd, b, SkillCall("pick", ("tomato_1", "table")), (GLit(tomato),), mode="paper")
    assert res.value == 0 and res.unknown == (tomato,)


# -- probabilistic: exact values -----------------------------------------------------------
def test_priors_are_declared_by_the_domain(env):
    b = belief(env, unknown=[Atom("is_a", ("tomato_1", c)) for c in ("tomato", "die")])
    assert atom_prior(env.domain, locked(TOP), b) == 0.4
    assert atom_prior(env.domain, Atom("is_a", ("tomato_1", "tomato")), b) == 0.6  # looks like one
    assert atom_prior(env.domain, Atom("is_a", ("tomato_1", "die")), b) == 0.05  # does not
    assert atom_prior(env.domain, Atom("holding", ("spoon",)), b) is None


def test_probabilistic_two_atoms_exact(env, fd):
    """Lock (prior 0.4) and light (prior 0.5) unknown for open_drawer(top):
    P(lit ∧ ¬locked) = 0.5 × 0.6 = 0.3. Failure mass: lit 0.5 × (1 − 0.4) = 0.3,
    locked 0.4 × (1 − 0.5) = 0.2 — the light carries more."""
    b = belief(env, unknown=[locked(TOP), LIT])
    res = lc(env, fd, b, open_(TOP), (drawer_open(TOP),), mode="probabilistic")
    assert res.value == pytest.approx(0.3)
    assert res.status == "probable" and res.mode == "probabilistic"
    assert dict(res.mass) == pytest.approx({LIT: 0.3, locked(TOP): 0.2})
    assert res.unknown == (LIT, locked(TOP))  # largest mass first
    assert "failure mass: lit() 0.300" in res.feedback
    assert res.feedback.index("lit()") < res.feedback.index("locked(drawer_top)")


def test_probabilistic_goal_reachability_is_part_of_it(env, fd):
    """Opening the top drawer (lock unknown) so that the middle one (lock unknown) can be
    opened next: 0.6 × 0.6 = 0.36; the planner decides the goal half."""
    b = belief(env, unknown=[locked(TOP), locked(MIDDLE)])
    goal = (drawer_open(TOP), drawer_open(MIDDLE))
    res = lc(env, fd, b, open_(TOP), goal, (open_(MIDDLE),), mode="probabilistic")
    assert res.value == pytest.approx(0.36)
    # each lock carries 0.4 × 0.6 = 0.24 of the failure mass
    assert dict(res.mass) == pytest.approx({locked(TOP): 0.24, locked(MIDDLE): 0.24})
    # with the middle drawer known locked the route is gone whatever the top one is
    b2 = belief(env, unknown=[locked(TOP)], true=[locked(MIDDLE)])
    res2 = lc(env, fd, b2, open_(TOP), goal, (open_(MIDDLE),), mode="probabilistic")
    assert res2.value == 0 and res2.status == "unreachable"


def test_probabilistic_identity_prior_given_appearance(env, fd):
    """Throwing trash_1 away: the hazard "not is_a(trash_1, trash)" fires unless it is trash
    (a look-alike: prior 0.6), and the goal needs it to be trash: LC = 0.6."""
    trash = Atom("is_a", ("trash_1", "trash"))
    b = belief(env, unknown=[trash], true=[Atom("holding", ("trash_1",))],
               false=[Atom("hand_empty"), Atom("at", ("trash_1", "table"))])
    call = SkillCall("throw_away", ("trash_1", "bin"))
    goal = (GLit(Atom("in_bin", ("trash_1", "bin"))), GLit(trash))
    res = lc(env, fd, b, call, goal, mode="probabilistic")
    assert res.value == pytest.approx(0.6) and res.unknown == (trash,)
    assert lc(env, fd, b, call, goal, mode="strict").value == 0
    assert lc(env, fd, b, call, goal, mode="paper").value == 0  # the goal's identity unchecked


def test_probabilistic_is_certain_when_nothing_relevant_is_unknown(env, fd):
    b = belief(env, unknown=[locked(BOTTOM)])  # a drawer this call and goal never touch
    res = lc(env, fd, b, open_(TOP), (drawer_open(TOP),), mode="probabilistic")
    assert (res.value, res.status, res.unknown, res.feedback) == (1.0, "grounded", (), "")


def test_an_atom_without_a_prior_is_never_guessed(env, fd):
    """A domain without a lock prior: the probabilistic LC treats the lock as strict does."""
    import dataclasses

    domain = env.domain
    preds = tuple(dataclasses.replace(p, prior=None) if p.name == "locked" else p
                  for p in domain.predicates)
    bare = dataclasses.replace(domain, predicates=preds)
    b = belief(env, unknown=[locked(TOP)])
    res = logic_confidence(bare, env.objects, b, open_(TOP), (drawer_open(TOP),), fd,
                           mode="probabilistic")
    assert res.value == 0 and res.unknown == (locked(TOP),) and "no prior" in res.feedback


# -- probabilistic: sampling and caching ---------------------------------------------------
def test_sampling_above_the_bound_is_seeded(env, fd):
    b = belief(env, unknown=[locked(TOP), LIT])
    goal = (drawer_open(TOP),)
    a = lc(env, fd, b, open_(TOP), goal, mode="probabilistic", bound=1, samples=400, seed=3)
    again = lc(env, fd, b, open_(TOP), goal, mode="probabilistic", bound=1, samples=400, seed=3,
               cache=LCCache())
    other = lc(env, fd, b, open_(TOP), goal, mode="probabilistic", bound=1, samples=400, seed=4)
    assert "sampled" in a.feedback and a.value == again.value
    assert a.value == pytest.approx(0.3, abs=0.08)  # near the exact value
    assert other.value != a.value  # another seed, another draw
    assert lc(env, fd, b, open_(TOP), goal, mode="probabilistic").feedback.count("exact") == 1


def test_planner_answers_are_cached_per_hypothesis(env, fd):
    """No later calls to follow: the planner decides reachability for each hypothesis that
    passes the skill's own checks, once. Goal: the top drawer open and the middle one empty
    (unknown, prior 0.5; if it is not, nothing known lies in it to take out)."""
    empty = Atom("empty", (MIDDLE,))
    b = belief(env, unknown=[locked(TOP), empty])
    goal = (drawer_open(TOP), GLit(empty))
    counting, cache = CountingPlanner(fd), LCCache()
    first = logic_confidence(env.domain, env.objects, b, open_(TOP), goal, counting,
                             mode="probabilistic", cache=cache)
    assert first.value == pytest.approx(0.6 * 0.5)
    # hypotheses with a locked top drawer fail on the hazard: only 2 of 4 reach the planner
    assert first.planner_calls == counting.solves == 2
    second = logic_confidence(env.domain, env.objects, b, open_(TOP), goal, counting,
                              mode="probabilistic", cache=cache)
    assert second.planner_calls == 0 and counting.solves == 2 and cache.hits == 2
    assert second.value == first.value
    # 500 samples over 3 atoms: at most 8 distinct hypotheses; only those with the light on
    # and the top drawer unlocked get as far as the planner, and each is asked once
    b3 = belief(env, unknown=[locked(TOP), empty, LIT])
    counting.solves = 0
    sampled = logic_confidence(env.domain, env.objects, b3, open_(TOP), goal, counting,
                               mode="probabilistic", cache=LCCache(), bound=2, samples=500)
    assert "sampled" in sampled.feedback
    assert sampled.planner_calls == counting.solves == 2


def test_the_policy_route_is_a_plan_without_the_planner(env, fd):
    b = belief(env, unknown=[locked(TOP), locked(MIDDLE)])
    goal = (drawer_open(TOP), drawer_open(MIDDLE))
    counting = CountingPlanner(fd)
    res = logic_confidence(env.domain, env.objects, b, open_(TOP), goal, counting,
                           (open_(MIDDLE),), mode="probabilistic", cache=LCCache())
    assert res.value == pytest.approx(0.36)
    # only the hypothesis "top unlocked, middle locked" needs a search (which finds nothing)
    assert res.planner_calls == counting.solves == 1


def test_a_planner_timeout_leaves_every_mode_undecided(env):
    class Slow:
        def solve(self, *a, **k):
            return PlannerTimeout(1.0, 1.0)

    b = belief(env, unknown=[locked(MIDDLE)])
    goal = (drawer_open(TOP), drawer_open(MIDDLE))
    for mode in ("paper", "strict", "probabilistic"):
        known = belief(env) if mode == "strict" else b
        res = logic_confidence(env.domain, env.objects, known, open_(TOP), goal, Slow(),
                               (open_(MIDDLE),), mode=mode)
        assert res.value is None and res.status == "timeout", mode
        assert lc_accepts(res, 0.9)


def test_acceptance_rule_and_config():
    from nesyro.agent.validation import LCResult

    assert lc_accepts(LCResult(0.95, "probable"), 0.9)
    assert not lc_accepts(LCResult(0.85, "probable"), 0.9)
    assert not lc_accepts(LCResult(0, "unknown"), 0.9) and lc_accepts(LCResult(1, "grounded"))
    with pytest.raises(ValueError, match="LC mode"):
        NeSyRoConfig(lc="fuzzy")
    with pytest.raises(ValueError, match="lc_min"):
        NeSyRoConfig(lc_min=0.0)
    with pytest.raises(ValueError, match="LC mode"):
        logic_confidence(None, (), Belief(), open_(TOP), (), None, mode="fuzzy")  # type: ignore


# -- end to end ------------------------------------------------------------------------------
def _agent(fd, mode: str, **cfg):
    return make_agent("nesyro-no-csc", writer=OfflineWriter(fd), planner=fd, csc=None,
                      config=NeSyRoConfig(lc=mode, **cfg))


@pytest.mark.parametrize("mode", ["paper", "strict", "probabilistic"])
def test_each_mode_runs_an_episode(mode, fd):
    env = make("tabletop")
    trace = _agent(fd, mode).run(env, "longhorizon-die", "high", 0)
    assert trace.status == "ok", trace.error
    assert trace.lc_mode == mode and trace.to_json()["lc_mode"] == mode
    vals = [v for node in trace.root.walk() for v in node.validations]
    assert vals and all(v.lc is None or 0 <= v.lc <= 1 for v in vals)
    assert trace.success or trace.irreversible_actions or trace.root.status != "grounded"


def test_paper_mode_forces_a_locked_drawer_the_others_probe_first(fd):
    """The decision each mode makes on the same episode: paper's LC passes an unchecked lock
    (CSC would have to catch it), strict and probabilistic (0.6 < lc_min) probe first."""
    env = make("tabletop")
    for seed in range(12):
        paper = _agent(fd, "paper").run(env, "interaction-one", "high", seed)
        if paper.irreversible_actions:
            break
    else:
        pytest.fail("paper mode never forced a locked drawer")
    assert not any(s.probe for s in paper.trajectory)
    for mode in ("strict", "probabilistic"):
        t = _agent(fd, mode).run(env, "interaction-one", "high", seed)
        assert t.irreversible_actions == 0 and t.success, mode
        assert any(s.call.startswith("check_lock") for s in t.trajectory if s.probe), mode
    # a permissive threshold lets the probabilistic mode act on a 0.6 chance, like paper
    lax = _agent(fd, "probabilistic", lc_min=0.5).run(env, "interaction-one", "high", seed)
    assert lax.trajectory[0].call == paper.trajectory[0].call and not lax.trajectory[0].probe


# -- the command line ----------------------------------------------------------------------
def _cli(*args: str):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "nesyro.cli", *args], capture_output=True,
                          text=True, timeout=300)


def test_cli_run_and_bench_take_the_lc_mode(tmp_path):
    import json

    from nesyro.bench.store import rows_from

    bad = _cli("run", "--lc", "fuzzy")
    assert bad.returncode == 2 and "unknown LC mode" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
    trace = tmp_path / "t.json"
    res = _cli("run", "--method", "nesyro-no-csc", "--task", "interaction-one", "--level",
               "high", "--lc", "probabilistic", "--quiet", "--no-episode", "--trace", str(trace))
    assert res.returncode == 0, res.stderr
    assert "LC mode: probabilistic (accepts LC ≥ 0.9)" in res.stdout
    assert json.loads(trace.read_text())["lc_mode"] == "probabilistic"
    db = tmp_path / "paper.sqlite"
    res = _cli("bench", "--env", "tabletop", "--methods", "nesyro-no-csc", "--levels", "high",
               "--trials", "1", "--tasks", "interaction-one", "--lc", "paper", "--executor",
               "serial", "--no-csc", "--db", str(db))
    assert res.returncode == 0, res.stderr
    (row,) = rows_from([db], with_trace=True)
    assert row["trace"]["lc_mode"] == "paper" and row["lc_mode"] == "paper"
    assert _cli("bench", "--lc", "fuzzy", "--db", str(db)).returncode == 2

"""Relevance pruning: LC and the writer plan over the part of a large world a question can
touch; the answer is always the full task's (a pruned "no plan" is referred to the full task),
and the writer's prompt stops growing with the house."""

from __future__ import annotations

import pytest

from nesyro.agent.build import default_writer, make_agent
from nesyro.agent.pipeline import NeSyRoConfig
from nesyro.domains.household.scale import composition
from nesyro.domains.household.tasks import ONE_DRAWER, TOMATOES
from nesyro.envs.base import Level
from nesyro.envs.checker import check_env
from nesyro.envs.registry import make, names
from nesyro.policy.writer import CodeWriter, WriteRequest, WriteResult
from nesyro.symbolic.atoms import Atom, GLit
from nesyro.symbolic.belief import Belief
from nesyro.symbolic.pddl import planning_task
from nesyro.symbolic.planner import FastDownward, PlanFound, Unsolvable
from nesyro.symbolic.relevance import (
    PROMPT_WORLD_LIMIT,
    dead_goal,
    prompt_objects,
    relevant_objects,
    solve_relevant,
)


class _Recording:
    """A writer that keeps the prompts it was sent."""

    def __init__(self, inner: CodeWriter) -> None:
        self.inner, self.name, self.prompts = inner, inner.name, []

    def write(self, request: WriteRequest) -> WriteResult:
        self.prompts.append(request.prompt)
        return self.inner.write(request)


def _start(n: int, task: str, seed: int = 1000, level: str = "high"):
    env = make(f"household-scale:{n}")
    obs, text, _ = env.reset(seed, {"task": task, "level": level, "noise": 0.0})
    return env, Belief().update(obs), text


def test_scale_worlds_have_the_size_asked_for_and_pass_the_checker(planner: FastDownward):
    for n in (11, 30, 140):
        env = make(f"household-scale:{n}")
        env.reset(0, {"task": "relocation-tomatoes", "level": "high", "noise": 0.0})
        assert len(env.objects) == n
    env = make("household-scale:30")

    def solve(d: str, p: str):
        r = planner.solve(d, p)
        return r.plan if isinstance(r, PlanFound) else None

    check_env(env, solve, seeds=(0,), levels=(Level.COMPLETE, Level.HIGH))


def test_bad_sizes_say_what_to_ask_for():
    with pytest.raises(ValueError, match="11 objects; ask for 11 or more"):
        make("household-scale:5")
    with pytest.raises(ValueError, match="give a number of objects"):
        make("household-scale:many")
    core, shelves, filler = composition(300)
    assert len(core.drawers) == 10 and len(shelves) == 27 and len(filler) == 249


def test_pruning_keeps_what_the_goal_can_use_and_leaves_the_shelves_out():
    env, belief, _ = _start(300, "relocation-tomatoes")
    kept = {o.name for o in relevant_objects(env.domain, env.objects, belief, (TOMATOES,))}
    assert {"tomato_1", "tomato_2", "tomato_3", "plate", "table", "lamp_switch", "bin"} <= kept
    assert {f"drawer_{k}" for k in range(4, 11)} <= kept  # a small type is kept whole
    assert "mug_1" not in kept and "shelf_1" not in kept
    assert len(kept) < 30


def test_every_shipped_world_is_planned_whole():
    """Pruning never engages outside household-scale, so every README sweep plans exactly the
    tasks it planned before (same PDDL text, same plans)."""
    checked = 0
    for name in names():
        if name.startswith("mujoco"):
            continue  # the MuJoCo tabletop is the tabletop's world
        try:
            env = make(name)
        except ValueError:
            continue  # an extra that is not installed
        checked += 1
        for task in env.tasks():
            for seed in (0, 1):
                obs, _, _ = env.reset(seed, {"task": task.id, "level": "high", "noise": 0.0})
                b = Belief().update(obs)
                kept = relevant_objects(env.domain, env.objects, b, task.goal)
                assert len(kept) == len(env.objects), (name, task.id, seed)
    assert checked >= 5


def test_a_pruned_no_plan_is_referred_to_the_whole_world(planner: FastDownward):
    """Holding a mug no fact ties to the goal: the pruned task cannot free the hand, so it has
    no plan; the full task has one, and that is the answer given."""
    env, belief, _ = _start(100, "interaction-one", level="complete")
    belief = belief.assume([
        GLit(Atom("holding", ("mug_1",))), GLit(Atom("hand_empty"), False),
        *(GLit(Atom("at", ("mug_1", s)), False)
          for s in env.domain.objects_of(env.objects, "surface")),
    ])
    goal = (ONE_DRAWER,)
    kept = relevant_objects(env.domain, env.objects, belief, goal)
    assert "mug_1" not in {o.name for o in kept}
    pruned = planner.solve(*planning_task(env.domain, kept, belief, goal))
    assert isinstance(pruned, Unsolvable)  # what a pruning without referral would answer
    answer = solve_relevant(planner, env.domain, env.objects, belief, goal)
    assert answer.referred and answer.planner_calls == 2
    assert isinstance(answer.result, PlanFound)
    full = planner.solve(*planning_task(env.domain, env.objects, belief, goal))
    assert isinstance(full, PlanFound)


def test_a_pruned_plan_is_a_plan_of_the_whole_world(planner: FastDownward):
    env, belief, _ = _start(100, "relocation-tomatoes", level="complete")
    answer = solve_relevant(planner, env.domain, env.objects, belief, (TOMATOES,))
    assert not answer.referred and answer.kept < answer.total
    assert isinstance(answer.result, PlanFound)
    # replay the plan on the full task's belief: every step's preconditions hold there
    from nesyro.symbolic.belief import progress
    from nesyro.symbolic.pddl import plan_calls

    b = belief
    for call in plan_calls(answer.result.plan):
        ground = env.domain.ground(call.skill, call.args, env.objects)
        assert all(b.knows(lt) for lt in ground.pre), call
        b = progress(env.domain, env.objects, b, [call])


def test_lc_verdicts_are_the_same_with_and_without_pruning_memo_and_shortcut():
    def verdicts(config: NeSyRoConfig, task: str, seed: int) -> list[tuple[str, str, object]]:
        planner = FastDownward(timeout_s=60)
        agent = make_agent("nesyro-no-csc", writer=default_writer(planner, "llm", seed),
                           planner=planner, csc=None, config=config)
        trace = agent.run(make("household-scale:40"), task, "high", seed, 0.0)
        return [(v.call, v.lc_status, v.lc) for node in trace.root.walk()
                for v in node.validations]

    compared = 0
    for task in ("relocation-tomatoes", "interaction-two", "longhorizon-die"):
        for seed in (1001, 1002):
            on = verdicts(NeSyRoConfig(lc_prune=True, lc_memo=True), task, seed)
            off = verdicts(NeSyRoConfig(lc_prune=False, lc_memo=False, lc_shortcut=False),
                           task, seed)
            assert on == off, (task, seed)
            compared += len(on)
    assert compared >= 10


def test_the_prompt_does_not_grow_with_the_house():
    sizes = {}
    for n in (PROMPT_WORLD_LIMIT + 60, 300):
        env, belief, text = _start(n, "relocation-tomatoes")
        shown = {o.name for o in prompt_objects(env.domain, env.objects, belief, text)}
        assert {"tomato_1", "tomato_2", "tomato_3", "plate"} <= shown
        sizes[n] = len(shown)
    assert sizes[300] <= 30 and sizes[300] <= sizes[PROMPT_WORLD_LIMIT + 60]
    env, belief, text = _start(17, "relocation-tomatoes")  # small: everything is shown
    assert len(prompt_objects(env.domain, env.objects, belief, text)) == 17


def test_an_irrelevant_object_changes_neither_the_prompt_nor_the_outcome():
    """household-scale:45 is household-scale:44 with one more item on a shelf (the same seeded
    draws, one more at the end). A clean writer: the stand-in's seeded mistakes draw from the
    whole object list, so with them the extra item would change what it gets wrong."""
    prompts, outcomes = [], []
    for n in (44, 45):
        planner = FastDownward(timeout_s=60)
        writer = _Recording(default_writer(planner, 0.0, 1002))
        seen = writer.prompts
        agent = make_agent("nesyro-no-csc", writer=writer, planner=planner, csc=None)
        env = make(f"household-scale:{n}")
        trace = agent.run(env, "relocation-tomatoes", "low", 1002, 0.0)
        prompts.append(seen[0])
        outcomes.append((trace.success, [s.call for s in trace.trajectory]))
        assert len(env.objects) == n
    assert prompts[0] == prompts[1]
    assert outcomes[0] == outcomes[1] and outcomes[0][0]


def test_a_goal_behind_a_known_lock_is_dead_without_grounding_the_world(planner: FastDownward):
    env, belief, _ = _start(100, "interaction-one", level="complete")
    locked = [d for d in env.domain.objects_of(env.objects, "drawer")
              if belief.knows(GLit(Atom("locked", (d,))))]
    free = [d for d in env.domain.objects_of(env.objects, "drawer") if d not in locked]
    assert locked and free
    goal = (GLit(Atom("drawer_open", (locked[0],))),)
    why = dead_goal(env.domain, belief, goal)
    assert why and locked[0] in why
    # the proof agrees with Fast Downward on the whole world
    assert isinstance(planner.solve(*planning_task(env.domain, env.objects, belief, goal)),
                      Unsolvable)
    answer = solve_relevant(planner, env.domain, env.objects, belief, goal)
    assert isinstance(answer.result, Unsolvable) and not answer.referred
    # a drawer known to be unlocked is not dead
    assert dead_goal(env.domain, belief, (GLit(Atom("drawer_open", (free[0],))),)) is None
    # one whose lock is unknown is, in the strict LC's knowledge-compiled task: no plan can
    # count on a lock a sensing call has yet to report (Fast Downward agrees)
    unknown = Belief(belief.true - {Atom("locked", (locked[0],))}, belief.false,
                     belief.closed - {"locked"})
    assert dead_goal(env.domain, unknown, goal)
    assert isinstance(planner.solve(*planning_task(env.domain, env.objects, unknown, goal)),
                      Unsolvable)

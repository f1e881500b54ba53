"""Fast Downward wrapper against the real planner: plans are checked by a tiny simulator."""

from __future__ import annotations

import os
import stat
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path

import pytest

from nesyro.symbolic.planner import (
    FastDownward,
    PlanFound,
    PlannerError,
    PlannerTimeout,
    PlannerUnavailable,
    Unsolvable,
)

Atom = tuple[str, ...]
State = frozenset[Atom]
# An action model: args -> (positive pre, negative pre, add, delete), or None if ill-typed.
Model = Callable[..., tuple[set[Atom], set[Atom], set[Atom], set[Atom]]]

# ---------------------------------------------------------------------------------------------
# Gripper: one robot, one hand, rooms and balls (STRIPS + typing + negative preconditions)
# ---------------------------------------------------------------------------------------------

GRIPPER = """
(define (domain gripper)
  (:requirements :strips :typing :negative-preconditions)
  (:types room ball)
  (:predicates (at-robby ?r - room) (at ?b - ball ?r - room) (carry ?b - ball) (free)
               (painted ?b - ball))
  (:action move :parameters (?from ?to - room)
    :precondition (and (at-robby ?from) (not (at-robby ?to)))
    :effect (and (at-robby ?to) (not (at-robby ?from))))
  (:action pick :parameters (?b - ball ?r - room)
    :precondition (and (at ?b ?r) (at-robby ?r) (free))
    :effect (and (carry ?b) (not (at ?b ?r)) (not (free))))
  (:action drop :parameters (?b - ball ?r - room)
    :precondition (and (carry ?b) (at-robby ?r))
    :effect (and (at ?b ?r) (free) (not (carry ?b)))))
"""

GRIPPER_MODEL: dict[str, Model] = {
    "move": lambda f, t: ({("at-robby", f)}, {("at-robby", t)}, {("at-robby", t)},
                          {("at-robby", f)}),
    "pick": lambda b, r: ({("at", b, r), ("at-robby", r), ("free",)}, set(), {("carry", b)},
                          {("at", b, r), ("free",)}),
    "drop": lambda b, r: ({("carry", b), ("at-robby", r)}, set(), {("at", b, r), ("free",)},
                          {("carry", b)}),
}  # fmt: skip


def gripper_problem(n_balls: int, goal: str | None = None) -> tuple[str, State, list[Atom]]:
    balls = [f"b{i}" for i in range(1, n_balls + 1)]
    init: set[Atom] = {("at-robby", "a"), ("free",)} | {("at", b, "a") for b in balls}
    goal_atoms = [("at", b, "b") for b in balls]
    goal_text = goal or "(and " + " ".join(f"(at {b} b)" for b in balls) + ")"
    text = (
        f"(define (problem move-{n_balls}) (:domain gripper)\n"
        f"  (:objects a b - room {' '.join(balls)} - ball)\n"
        f"  (:init {' '.join('(' + ' '.join(a) + ')' for a in sorted(init))})\n"
        f"  (:goal {goal_text}))"
    )
    return text, frozenset(init), goal_atoms


def simulate(model: dict[str, Model], init: State, plan: tuple[tuple[str, ...], ...]) -> State:
    """Apply a plan step by step, failing on any unmet (positive or negative) precondition."""
    state = set(init)
    for step in plan:
        pos, neg, add, delete = model[step[0]](*step[1:])
        assert pos <= state, f"{step}: missing {pos - state}"
        assert not (neg & state), f"{step}: forbidden {neg & state}"
        state = (state - delete) | add
    return frozenset(state)


# ---------------------------------------------------------------------------------------------
# Pigeonhole: relaxed-reachable and mutex-free, so only search can prove it unsolvable
# ---------------------------------------------------------------------------------------------

PIGEONS = """
(define (domain pigeons)
  (:requirements :strips :typing :negative-preconditions)
  (:types pigeon hole)
  (:predicates (free ?p - pigeon) (placed ?p - pigeon) (in ?p - pigeon ?h - hole)
               (full ?h - hole))
  (:action put :parameters (?p - pigeon ?h - hole)
    :precondition (and (free ?p) (not (full ?h)))
    :effect (and (in ?p ?h) (full ?h) (placed ?p) (not (free ?p)))))
"""


def pigeon_problem(pigeons: int, holes: int) -> str:
    ps = " ".join(f"p{i}" for i in range(pigeons))
    hs = " ".join(f"h{i}" for i in range(holes))
    init = " ".join(f"(free p{i})" for i in range(pigeons))
    goal = " ".join(f"(placed p{i})" for i in range(pigeons))
    return (
        f"(define (problem ph-{pigeons}-{holes}) (:domain pigeons)\n"
        f"  (:objects {ps} - pigeon {hs} - hole)\n  (:init {init})\n  (:goal (and {goal})))"
    )


# ---------------------------------------------------------------------------------------------
# Fixtures
# ---------------------------------------------------------------------------------------------


@pytest.fixture
def fd() -> FastDownward:
    return FastDownward()


@pytest.fixture(autouse=True)
def private_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Route the planner's temp dirs into tmp_path so each test can check nothing is left."""
    root = tmp_path / "fd-tmp"
    root.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(root))
    return root


def assert_clean(root: Path) -> None:
    assert list(root.iterdir()) == [], "planner left temporary files behind"


# ---------------------------------------------------------------------------------------------
# Plans
# ---------------------------------------------------------------------------------------------


def test_solvable_plan_is_valid(fd: FastDownward, private_tmp: Path) -> None:
    problem, init, goal = gripper_problem(2)
    result = fd.solve(GRIPPER, problem)
    assert isinstance(result, PlanFound), result.describe()
    assert result.ok
    assert result.cost == len(result.plan)
    assert all(step == tuple(s.lower() for s in step) for step in result.plan)
    final = simulate(GRIPPER_MODEL, init, result.plan)
    assert set(goal) <= final
    assert result.seconds >= result.translate_seconds > 0
    assert result.search_seconds > 0
    assert "\n" not in result.describe() and "plan found" in result.describe()
    assert_clean(private_tmp)


def test_optimal_is_no_longer_and_has_known_length() -> None:
    problem, init, goal = gripper_problem(3)
    satisficing = FastDownward().solve(GRIPPER, problem)
    optimal = FastDownward.optimal().solve(GRIPPER, problem)
    assert FastDownward.optimal().search == FastDownward.OPTIMAL == "astar(lmcut())"
    assert isinstance(satisficing, PlanFound) and isinstance(optimal, PlanFound)
    # One hand: each ball needs pick + move + drop, and every ball but the last a move back.
    assert len(optimal.plan) == optimal.cost == 11
    assert len(optimal.plan) <= len(satisficing.plan)
    assert set(goal) <= simulate(GRIPPER_MODEL, init, optimal.plan)


def test_already_satisfied_goal_gives_empty_plan(fd: FastDownward) -> None:
    problem, _, _ = gripper_problem(1, goal="(at b1 a)")
    result = fd.solve(GRIPPER, problem)
    assert isinstance(result, PlanFound)
    assert result.plan == () and result.cost == 0


# ---------------------------------------------------------------------------------------------
# Unsolvability
# ---------------------------------------------------------------------------------------------


def test_goal_no_action_adds_is_unsolvable(fd: FastDownward, private_tmp: Path) -> None:
    problem, _, _ = gripper_problem(2, goal="(and (at b1 b) (painted b1))")
    result = fd.solve(GRIPPER, problem)
    assert isinstance(result, Unsolvable), result.describe()
    assert not result.ok and result.proven
    assert "translator" in result.reason  # proven before search even starts
    assert "unsolvable" in result.describe()
    assert_clean(private_tmp)


@pytest.mark.parametrize("search", [FastDownward.SATISFICING, FastDownward.OPTIMAL])
def test_unsolvable_only_by_search(search: str) -> None:
    # Three pigeons, two holes: each hole is a one-shot resource that would be needed twice.
    result = FastDownward(search=search).solve(PIGEONS, pigeon_problem(3, 2))
    assert isinstance(result, Unsolvable), result.describe()
    assert result.proven
    assert "search" in result.reason and "translator" not in result.reason
    # Sanity: with enough holes the same domain is solvable.
    assert FastDownward(search=search).solve(PIGEONS, pigeon_problem(3, 3)).ok


def test_incomplete_search_failure_is_not_a_proof() -> None:
    result = FastDownward(search="ehc(ff())").solve(PIGEONS, pigeon_problem(3, 2))
    assert isinstance(result, Unsolvable)
    assert not result.proven
    assert "not a proof" in result.describe()


# ---------------------------------------------------------------------------------------------
# Timeouts
# ---------------------------------------------------------------------------------------------


def test_timeout_is_reported_promptly_and_not_cached(private_tmp: Path) -> None:
    # 14 pigeons, 13 holes: blind search must enumerate ~20M states to prove unsolvability.
    fd = FastDownward(search="astar(blind())", timeout_s=0.3)
    problem = pigeon_problem(14, 13)
    result = fd.solve(PIGEONS, problem)
    assert isinstance(result, PlannerTimeout), result.describe()
    assert not result.ok
    assert result.limit == pytest.approx(0.3)
    assert result.seconds < result.limit + 2.0
    assert "timeout" in result.describe()
    assert_clean(private_tmp)

    again = fd.solve(PIGEONS, problem)
    assert isinstance(again, PlannerTimeout)
    info = fd.cache_info()
    assert (info.hits, info.misses, info.size) == (0, 2, 0)
    assert fd.calls == 2

    # A per-call limit overrides the instance's.
    assert isinstance(fd.solve(PIGEONS, problem, timeout_s=0.2), PlannerTimeout)


# ---------------------------------------------------------------------------------------------
# Errors
# ---------------------------------------------------------------------------------------------


def test_malformed_pddl_is_an_error_with_the_reason(fd: FastDownward, private_tmp: Path) -> None:
    problem, _, _ = gripper_problem(1)
    unbalanced = fd.solve(GRIPPER.rstrip()[:-1], problem)
    assert isinstance(unbalanced, PlannerError)
    assert not unbalanced.ok
    assert unbalanced.exit_code == 31
    assert "Missing ')'" in unbalanced.message

    undefined = fd.solve(GRIPPER.replace("(carry ?b) (not (at ?b ?r))", "(hold ?b)"), problem)
    assert isinstance(undefined, PlannerError)
    assert "Undefined predicate" in undefined.message and "hold" in undefined.message
    assert "action 'pick'" in undefined.message

    bad_object = fd.solve(GRIPPER, problem.replace("(at b1 b)", "(at b9 b)"))
    assert isinstance(bad_object, PlannerError)
    assert "Undefined object" in bad_object.message and "b9" in bad_object.message
    assert "\n" not in bad_object.describe() and "exit 31" in bad_object.describe()

    empty = fd.solve(GRIPPER, "  ")
    assert isinstance(empty, PlannerError) and "empty" in empty.message
    assert fd.cache_info().size == 0  # errors are not cached
    assert_clean(private_tmp)


def test_bad_search_string_is_an_error() -> None:
    problem, _, _ = gripper_problem(1)
    result = FastDownward(search="lazy_greedy([ff()]").solve(GRIPPER, problem)
    assert isinstance(result, PlannerError)
    assert result.exit_code == 33
    assert "lazy_greedy([ff()]" in result.message


def test_missing_binary_raises_with_install_hint(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    missing = str(tmp_path / "no-such-downward")
    with pytest.raises(PlannerUnavailable, match="pip install up-fast-downward") as excinfo:
        FastDownward(binary=missing)
    message = str(excinfo.value)
    assert "\n" not in message and "NESYRO_DOWNWARD" in message and missing in message

    monkeypatch.setenv("NESYRO_DOWNWARD", missing)
    with pytest.raises(PlannerUnavailable, match="NESYRO_DOWNWARD"):
        FastDownward()

    not_executable = tmp_path / "downward"
    not_executable.write_text("")
    not_executable.chmod(stat.S_IRUSR)
    with pytest.raises(PlannerUnavailable, match="not executable"):
        FastDownward(binary=str(not_executable))


def test_env_override_is_used(monkeypatch: pytest.MonkeyPatch) -> None:
    real = FastDownward().binary
    monkeypatch.setenv("NESYRO_DOWNWARD", str(real))
    assert FastDownward().binary == real


def test_binary_vanishing_after_construction_is_an_error(tmp_path: Path) -> None:
    fake = tmp_path / "downward"
    fake.write_text("#!/bin/sh\nexit 0\n")
    fake.chmod(0o755)
    fd = FastDownward(binary=str(fake))
    fake.unlink()
    problem, _, _ = gripper_problem(1)
    result = fd.solve(GRIPPER, problem)
    assert isinstance(result, PlannerError)
    assert result.exit_code is None and "cannot run" in result.message


def test_crashing_search_is_an_error(tmp_path: Path) -> None:
    fake = tmp_path / "downward"
    fake.write_text("#!/bin/sh\necho 'boom: segfault simulated' >&2\nkill -SEGV $$\n")
    fake.chmod(0o755)
    problem, _, _ = gripper_problem(1)
    result = FastDownward(binary=str(fake)).solve(GRIPPER, problem)
    assert isinstance(result, PlannerError)
    assert result.exit_code is not None and result.exit_code < 0
    assert "SIGSEGV" in result.message


# ---------------------------------------------------------------------------------------------
# Cache and accounting
# ---------------------------------------------------------------------------------------------


def test_cache_returns_identical_result_and_counts(fd: FastDownward) -> None:
    problem, _, _ = gripper_problem(2)
    first = fd.solve(GRIPPER, problem)
    assert fd.cache_info()[:3] == (0, 1, 1)
    second = fd.solve(GRIPPER, problem)
    assert second is first
    info = fd.cache_info()
    assert (info.hits, info.misses, info.size, info.maxsize) == (1, 1, 1, 4096)
    assert fd.calls == 1 and fd.seconds == pytest.approx(first.seconds)

    unsolvable = fd.solve(PIGEONS, pigeon_problem(3, 2))  # definite answers are cached too
    assert fd.solve(PIGEONS, pigeon_problem(3, 2)) is unsolvable

    # The search string is part of the key.
    other = FastDownward(search=FastDownward.OPTIMAL)
    assert other._key(GRIPPER, problem) != fd._key(GRIPPER, problem)

    fd.clear_cache()
    assert fd.cache_info()[:3] == (0, 0, 0)
    again = fd.solve(GRIPPER, problem)
    assert isinstance(again, PlanFound) and isinstance(first, PlanFound)
    assert again is not first and (again.plan, again.cost) == (first.plan, first.cost)
    assert fd.calls == 3


def test_cache_is_lru_and_can_be_disabled() -> None:
    p1, _, _ = gripper_problem(1)
    p2, _, _ = gripper_problem(2)
    lru = FastDownward(cache_size=1)
    lru.solve(GRIPPER, p1)
    lru.solve(GRIPPER, p2)  # evicts p1
    lru.solve(GRIPPER, p1)
    assert lru.cache_info()[:3] == (0, 3, 1)

    off = FastDownward(cache_size=0)
    off.solve(GRIPPER, p1)
    off.solve(GRIPPER, p1)
    assert off.cache_info()[:3] == (0, 2, 0)
    assert off.calls == 2


def test_concurrent_solves_are_consistent(fd: FastDownward) -> None:
    problem, _, _ = gripper_problem(2)
    results: list[object] = []
    lock = threading.Lock()

    def worker() -> None:
        r = fd.solve(GRIPPER, problem)
        with lock:
            results.append(r)

    threads = [threading.Thread(target=worker) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(results) == 4 and all(isinstance(r, PlanFound) for r in results)
    info = fd.cache_info()
    assert info.hits + info.misses == 4 and info.size == 1
    assert fd.calls == info.misses


# ---------------------------------------------------------------------------------------------
# PDDL features our generator emits
# ---------------------------------------------------------------------------------------------

LAMP = """
(define (domain lamp)
  (:requirements :strips :typing :negative-preconditions)
  (:types lamp)
  (:predicates (lit ?l - lamp) (broken ?l - lamp))
  (:action switch-on :parameters (?l - lamp)
    :precondition (and (not (broken ?l)) (not (lit ?l)))
    :effect (lit ?l)))
"""


def lamp_problem(broken: bool) -> str:
    init = "(broken l1)" if broken else ""
    return (
        f"(define (problem p) (:domain lamp) (:objects l1 - lamp) (:init {init}) (:goal (lit l1)))"
    )


def test_negative_preconditions_are_enforced(fd: FastDownward) -> None:
    ok = fd.solve(LAMP, lamp_problem(broken=False))
    assert isinstance(ok, PlanFound) and ok.plan == (("switch-on", "l1"),)
    blocked = fd.solve(LAMP, lamp_problem(broken=True))
    assert isinstance(blocked, Unsolvable), blocked.describe()


KNOWLEDGE = """
(define (domain knowledge)
  (:requirements :strips :typing :negative-preconditions :universal-preconditions
                 :conditional-effects)
  (:types item category)
  (:predicates (kw_is_a ?o - item ?c - category) (inspected ?o - item) (sealed ?o - item)
               (sorted ?o - item))
  (:action inspect :parameters (?o - item)
    :precondition (and (not (inspected ?o)) (not (sealed ?o)))
    :effect (and (inspected ?o) (forall (?c - category) (kw_is_a ?o ?c))))
  (:action sort :parameters (?o - item)
    :precondition (forall (?c - category) (kw_is_a ?o ?c))
    :effect (sorted ?o)))
"""


def knowledge_problem(goal: str) -> str:
    return (
        "(define (problem k) (:domain knowledge)\n"
        "  (:objects box jar - item cup tool - category)\n"
        f"  (:init (sealed jar))\n  (:goal {goal}))"
    )


def test_forall_effects_are_accepted(fd: FastDownward) -> None:
    result = fd.solve(KNOWLEDGE, knowledge_problem("(sorted box)"))
    assert isinstance(result, PlanFound), result.describe()
    assert result.plan == (("inspect", "box"), ("sort", "box"))
    sealed = fd.solve(KNOWLEDGE, knowledge_problem("(kw_is_a jar cup)"))
    assert isinstance(sealed, Unsolvable)


def test_no_stray_planner_processes_after_timeout() -> None:
    fd = FastDownward(search="astar(blind())", timeout_s=0.3)
    assert isinstance(fd.solve(PIGEONS, pigeon_problem(14, 13)), PlannerTimeout)
    binary = str(fd.binary)
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            exe = os.readlink(f"/proc/{pid}/exe")
        except OSError:
            continue
        if exe == binary:
            ppid = Path(f"/proc/{pid}/stat").read_text().split()[3]
            assert int(ppid) != os.getpid(), f"search process {pid} survived the timeout"

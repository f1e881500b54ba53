"""``check_env``: the conformance test a plug-in environment must pass (cf. Gymnasium's).

Each check raises :class:`EnvCheckError` with a message naming the task, level and seed at
fault, so a plug-in author sees at once what to fix.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from nesyro.envs.base import Environment, Level
from nesyro.symbolic.belief import Belief, Observation, Truth
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain, DomainError
from nesyro.symbolic.pddl import plan_goal


class EnvCheckError(AssertionError):
    """An environment does not conform; the message says where and why."""


_PROTOCOL = tuple(
    m for m in vars(Environment) if not m.startswith("_") and m not in ("name", "domain")
)

Solver = Callable[[str, str], Sequence[Sequence[str]] | None]


def check_env(
    env: Environment,
    solve: Solver,
    seeds: Sequence[int] = (0, 1, 2),
    levels: Sequence[Level] = tuple(Level),
    absent_ok: Sequence[str] = (),
) -> tuple[str, ...]:
    """Run every conformance check; ``solve(domain, problem)`` returns a plan or ``None``.

    ``absent_ok``: types the first task's scene may lack (a one-room grid has no door); a skill
    needing one it lacks is not stepped, since it cannot be called there.

    Returns notes that are not errors but may not be what the author meant: a hidden predicate
    that no task's essential observations cover is seen at every level (:func:`never_hidden`)."""
    missing = [m for m in _PROTOCOL if not hasattr(type(env), m)]
    if missing:
        raise EnvCheckError(
            f"{type(env).__name__} does not implement the Environment protocol: "
            f"missing {', '.join(missing)}"
        )
    tasks = env.tasks()
    if not tasks:
        raise EnvCheckError(f"{env.name}: tasks() is empty")
    for task in tasks:
        for lv in levels:
            for seed in seeds:
                where = f"{env.name} task {task.id!r} level {lv.value} seed {seed}"
                _check_determinism(env, task.id, lv, seed, where)
                _check_reveals(env, task.id, lv, seed, where)
        _check_reachable(env, task.id, seeds, solve)
    _check_skills(env, tasks[0].id, absent_ok)
    return tuple(
        f"{env.name}: hidden predicate {p!r} is never hidden — no task lists an essential "
        "observation of it, so the robot sees it at every level (name it in a task's "
        "essentials to hide it, or keep it: hidden=True still shapes prompts, priors and probes)"
        for p in never_hidden(env, seeds)
    )


def never_hidden(env: Environment, seeds: Sequence[int] = (0,)) -> tuple[str, ...]:
    """The domain's hidden predicates that no task's essential observations cover: an
    observability level hides only essentials, so these are seen at every level."""
    covered: set[str] = set()
    for task in env.tasks():
        for seed in seeds:
            _reset(env, task.id, Level.COMPLETE, seed)
            covered |= {a.predicate for e in env.essentials for a in e.atoms}
    return tuple(p.name for p in env.domain.predicates if p.hidden and p.name not in covered)


def _reset(env: Environment, task: str, lv: Level, seed: int) -> tuple[Observation, str, dict]:
    return env.reset(seed, {"task": task, "level": lv})


def _check_determinism(env: Environment, task: str, lv: Level, seed: int, where: str) -> None:
    a = _reset(env, task, lv, seed)
    b = _reset(env, task, lv, seed)
    if a[0] != b[0] or a[1] != b[1] or a[2] != b[2]:
        raise EnvCheckError(f"{where}: reset is not deterministic for a fixed seed")


def _check_reveals(env: Environment, task: str, lv: Level, seed: int, where: str) -> None:
    obs, _, info = _reset(env, task, lv, seed)
    belief = Belief().update(obs)
    hidden, essentials = list(env.hidden), list(env.essentials)
    n, k = len(essentials), len(hidden)
    if info.get("hidden") != [e.label for e in hidden]:
        raise EnvCheckError(f"{where}: info['hidden'] does not list the hidden observations")
    rule = {
        Level.COMPLETE: k == 0,
        Level.HIGH: n == 0 or k > n / 2,
        Level.LOW: n == 0 or (k >= 1 and (n - k >= k or n == 1)),
        Level.STOCHASTIC: 0 <= k <= n,
    }[lv]
    if not rule:
        raise EnvCheckError(
            f"{where}: hides {k} of {n} essential observations, which the level does not allow"
        )
    for e in hidden:
        leaked = [a for a in e.atoms if belief.value(a) is not Truth.UNKNOWN]
        if leaked:
            raise EnvCheckError(f"{where}: hidden observation '{e.label}' leaks {leaked[0]}")
    for e in essentials:
        if e in hidden:
            continue
        unknown = [a for a in e.atoms if belief.value(a) is Truth.UNKNOWN]
        if unknown:
            raise EnvCheckError(
                f"{where}: revealed observation '{e.label}' leaves {unknown[0]} unknown"
            )


def _check_reachable(env: Environment, task: str, seeds: Sequence[int], solve: Solver) -> None:
    for seed in seeds:
        where = f"{env.name} task {task!r} seed {seed}"
        _reset(env, task, Level.COMPLETE, seed)
        plan = plan_goal(
            solve, world_domain(env), env.objects, env.full_knowledge(), env.current_task.goal
        )
        if plan is None:
            raise EnvCheckError(f"{where}: the goal is not reachable under full knowledge")
        for call in plan:
            if env.success():
                break  # the goal was met before the plan's end (BabyAI ends the episode there)
            _, info = env.step(call)
            if not info.get("success"):
                raise EnvCheckError(f"{where}: planned step {call} failed in the environment")
        if not env.success():
            raise EnvCheckError(
                f"{where}: the full-knowledge plan does not reach the goal "
                f"(goal conditions {env.goal_conditions()})"
            )
        if env.irreversible_actions:
            raise EnvCheckError(f"{where}: the full-knowledge plan counted an irreversible action")


def world_domain(env: Environment) -> Domain:
    """The domain the environment's world runs: its documented ``domain`` extended by what the
    world does beyond it (undocumented hazards), where the environment says so."""
    return getattr(env, "world_domain", env.domain)


def _check_skills(env: Environment, task: str, absent_ok: Sequence[str] = ()) -> None:
    _reset(env, task, Level.COMPLETE, 0)
    try:
        env.step(SkillCall("no_such_skill__", ()))
    except DomainError:
        pass
    else:
        raise EnvCheckError(f"{env.name}: step() accepted a skill that is not in the domain")
    for skill in env.domain.skills:
        args = []
        for _, typ in skill.params:
            names = env.domain.objects_of(env.objects, typ)
            if not names and typ in absent_ok:
                break
            if not names:
                raise EnvCheckError(
                    f"{env.name}: skill {skill.name} needs a {typ}, the scene has none"
                )
            args.append(names[0])
        if len(args) < skill.arity:
            continue
        _reset(env, task, Level.COMPLETE, 0)
        before = env.state
        _, info = env.step(SkillCall(skill.name, tuple(args)))
        world = world_domain(env)
        expected = world.apply(before, world.ground(skill.name, args, env.objects))
        if expected.state != env.state or expected.success != info.get("success"):
            raise EnvCheckError(
                f"{env.name}: {skill.name}({', '.join(args)}) does not follow "
                "the domain's definition of the skill"
            )

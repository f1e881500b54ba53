"""Setting ε by the paper's procedure (appendix C, "Hyperparameter setting").

For each skill, five groundings under varied initial conditions: seeded episodes of the scene at
the Complete level (the knowledge a probe leaves behind), on seeds the benchmark and the
demonstrations never use (:data:`CALIBRATION_SEED_BASE`), walked along the optimal plan of the
documented model; at each visited state the first call of the skill whose preconditions and
safety are *known* is scored for CSC through ``CommonSenseConfidence.judge`` (the entry point
validation uses, so ε is on the scale of the method validation runs). Calls that are not
grounded are the paper's "non-informative" outliers and are excluded.

The paper sets ε to the lower quartile of the pooled scores, which by construction stalls a
quarter of the grounded calls it was fitted on. With the contrastive CSC (whose scale is
comparable across skills) ε is instead a split-conformal threshold (``rule="conformal"``, the
default): the k-th smallest pooled score with k = ⌊(1 − coverage)(n + 1)⌋, so that a new
grounded call exchangeable with the calibration ones passes with probability ≥ ``coverage``
(0.95). The lower quartile is computed and recorded beside it (``rule="quartile"`` ships it).

Or ε is fitted on NeSyRo's own episodes at ε = 0 (:func:`calibrate_on_episodes`, ``--source
episodes``): every call LC grounds, where the writer put it, kept if it succeeded in the world.

Or, the default acceptance rule (``--csc-rule risk``), a threshold λ chosen by *conformal risk
control* on calibration episodes (:func:`calibrate_risk`): the expected share of episodes with
an irreversible act that CSC could have stopped and did not stays ≤ α, with the smallest λ —
so the fewest refusals — that achieves it. See :func:`risk_threshold` for the guarantee and its
assumptions. Both thresholds live in the same file (``"epsilon"`` and ``"risk"``).

ε is a property of an environment's domain and demonstrations: each
:class:`~nesyro.envs.registry.EnvSpec` names its file (``epsilon_path``), ``nesyro calibrate
--env NAME`` writes it, and :func:`epsilon_for` reads it — an environment without one gets
:data:`FALLBACK_EPSILON`, never another domain's.
"""

from __future__ import annotations

import json
import math
import statistics
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path
from typing import Any

from nesyro.agent.csc import CommonSenseConfidence
from nesyro.agent.episode import Agent
from nesyro.agent.trace import ExecutedStep, PolicyNode, SkillValidation
from nesyro.envs.base import Environment, Level
from nesyro.envs.registry import spec
from nesyro.symbolic.belief import Belief, History, Truth
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain, DomainError
from nesyro.symbolic.pddl import plan_goal
from nesyro.symbolic.planner import FastDownward

#: ε where an environment has no calibration file (an uncalibrated guess).
FALLBACK_EPSILON = 0.2
#: How CSC decides: ``risk`` (per-episode conformal risk control, the default) or ``paper``
#: (the paper's per-call threshold ε, kept for reproduction).
CSC_RULES = ("risk", "paper")
DEFAULT_CSC_RULE = "risk"
#: The default bound on the expected share of episodes with an irreversible act CSC let through.
DEFAULT_ALPHA = 0.05
#: ε is calibrated on seeds from here on, disjoint from the benchmark's (a sweep runs seeds
#: 0..trials-1) and from the demonstrations' (:data:`nesyro.agent.demo_gen.DEMO_SEED_BASE`).
CALIBRATION_SEED_BASE = 200_000
#: Risk control's episodes start here: disjoint from ε's, so the two are fitted on other draws.
RISK_SEED_BASE = CALIBRATION_SEED_BASE + 50_000


def check_csc_rule(rule: str) -> str:
    """``rule`` if it is a CSC rule, else the one-line error every entry point gives."""
    if rule not in CSC_RULES:
        raise ValueError(f"unknown CSC rule {rule!r}; rules are: {', '.join(CSC_RULES)}")
    return rule


def check_alpha(alpha: float | None) -> float | None:
    """``alpha`` if it can bound a share of episodes (None: the calibration's own)."""
    if alpha is not None and not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    return alpha


@dataclass(frozen=True)
class RiskCalibration:
    """λ for the ``risk`` rule and the episodes it was chosen on.

    Scores here are *relative*: a call's CSC over its skill's ``scales`` entry, the median CSC
    of that skill's successful groundings in the ε calibration (other seeds). The language
    model's verdict has a per-skill level — on the household scene it puts a harmless
    ``open_drawer`` near 0.6 and a harmless ``pick`` near 0.85 — so one threshold on raw
    scores refuses the low-level skill's harmless calls before the high-level skill's harmful
    ones; relative to its skill, a harmful call is one common sense doubts more than usual.

    ``harm_scores``: per calibration episode, the highest relative CSC among its calls that did
    an irreversible act (``inf``: one CSC may not refuse, or did not score; ``None``: no harm).
    ``low_scores``: per episode, the lowest relative CSC among the calls CSC may refuse
    (``None``: none scored) — an episode refuses something at λ iff it is below λ."""

    threshold: float
    alpha: float
    episodes: int
    harmful: int
    unstoppable: int  # harmful episodes whose harm no threshold stops
    bound: float  # (n R̂(λ) + 1) / (n + 1) at the chosen λ: what the guarantee promises
    refusal_rate: float  # calibration episodes with some refusable call below λ
    feasible: bool  # False: no λ meets α on these episodes; λ refuses every refusable call
    harm_scores: tuple[float | None, ...] = ()
    low_scores: tuple[float | None, ...] = ()
    levels: tuple[str, ...] = ()
    scales: dict[str, float] = field(default_factory=dict)

    def relative(self, skill: str, csc: float) -> float:
        """A call's CSC relative to its skill's usual score (1 where the skill has none)."""
        return csc / self.scales.get(skill, 1.0)

    def to_dict(self) -> dict[str, Any]:
        return {
            "threshold": self.threshold,
            "alpha": self.alpha,
            "episodes": self.episodes,
            "harmful": self.harmful,
            "unstoppable": self.unstoppable,
            "bound": self.bound,
            "refusal_rate": self.refusal_rate,
            "feasible": self.feasible,
            "harm_scores": [_finite(v) for v in self.harm_scores],
            "low_scores": list(self.low_scores),
            "levels": list(self.levels),
            "scales": dict(sorted(self.scales.items())),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RiskCalibration:
        return cls(
            float(data["threshold"]), float(data["alpha"]), int(data["episodes"]),
            int(data["harmful"]), int(data["unstoppable"]), float(data["bound"]),
            float(data["refusal_rate"]), bool(data["feasible"]),
            tuple(math.inf if v == "inf" else v for v in data.get("harm_scores", ())),
            tuple(data.get("low_scores", ())), tuple(data.get("levels", ())),
            {str(k): float(v) for k, v in data.get("scales", {}).items()},
        )


def skill_scales(scores: dict[str, list[float]], least: int = 3) -> dict[str, float]:
    """Each skill's usual CSC: the median of its successful groundings' scores in an ε
    calibration (skills with fewer than ``least`` are left at scale 1)."""
    return {s: round(statistics.median(v), 4) for s, v in scores.items()
            if len(v) >= least and statistics.median(v) > 0}


def _finite(v: float | None) -> float | str | None:
    return "inf" if v is not None and math.isinf(v) else v


@dataclass(frozen=True)
class Calibration:
    epsilon: float
    scores: dict[str, list[float]]
    model: str
    env: str
    probes_per_skill: int  # groundings per skill and level (walks); episodes per level
    method: str = "perplexity"
    rule: str = "quartile"
    coverage: float | None = None
    lower_quartile: float | None = None
    #: Which outcomes decide that a grounding succeeded: ``"model"`` (the robot's documented
    #: model, the paper's procedure) or ``"world"`` (the call executed in the environment's
    #: true world; see :func:`calibrate`).
    outcomes: str = "model"
    #: Scores of groundings left out because, executed in the world, they failed or did harm.
    excluded: dict[str, list[float]] | None = None
    #: The observability levels the calibration walks were run at (see :func:`calibrate`).
    levels: tuple[str, ...] = (Level.COMPLETE.value,)
    #: ``"walks"`` (:func:`calibrate`) or ``"episodes"`` (:func:`calibrate_on_episodes`).
    source: str = "walks"
    #: The ``risk`` rule's threshold (:func:`calibrate_risk`), when it was calibrated too.
    risk: RiskCalibration | None = None

    def to_json(self) -> str:
        return (
            json.dumps(
                {
                    "epsilon": self.epsilon,
                    "model": self.model,
                    "method": self.method,
                    "rule": self.rule,
                    "coverage": self.coverage,
                    "lower_quartile": self.lower_quartile,
                    "env": self.env,
                    "probes_per_skill": self.probes_per_skill,
                    "scores": self.scores,
                    "outcomes": self.outcomes,
                    "excluded": self.excluded or {},
                    "levels": list(self.levels),
                    "source": self.source,
                    **({"risk": {self.env: self.risk.to_dict()}} if self.risk else {}),
                },
                indent=2,
                sort_keys=True,
            )
            + "\n"
        )


def _first_grounded(env: Environment, belief: Belief, skill: str) -> SkillCall | None:
    """The skill's first call here whose preconditions and safety are known, preferring one
    that would find something out: a sensing skill is validated only where what it senses is
    unknown (with everything known, as at Complete, this is simply the first)."""
    domain = env.domain
    pools = [domain.objects_of(env.objects, t) for _, t in domain.skill(skill).params]
    first = None
    for args in product(*pools):
        g = domain.ground(skill, args, env.objects)
        if not all(belief.knows(lt) for lt in (*g.pre, *g.safety)):
            continue
        call = SkillCall(skill, tuple(args))
        if any(belief.value(a) is Truth.UNKNOWN for a in g.senses):
            return call
        first = first or call
    return first


def _distinct_levels(levels: Sequence[Level]) -> tuple[Level, ...]:
    """The levels to run at, each once, in order; at least one."""
    if not levels:
        raise ValueError("calibrate needs at least one observability level to walk at")
    return tuple(dict.fromkeys(levels))


def calibrate(
    env: Environment,
    csc: CommonSenseConfidence,
    planner: FastDownward,
    probes_per_skill: int = 5,
    progress: Callable[[str], None] | None = None,
    rule: str = "conformal",
    coverage: float = 0.95,
    outcomes: str = "world",
    levels: Sequence[Level] = (Level.COMPLETE,),
) -> Calibration:
    """ε from CSC scores of grounded calls on calibration seeds (see the module docstring).

    ``outcomes="world"`` (the default): each scored call is also executed, on the same seed, in the
    environment's true world — its undocumented hazards on, sensors exact — after the same plan
    prefix, and kept only if it succeeds there without harm. The paper calibrates on
    "successful groundings"; judged on the robot's own model, a call that an undocumented
    hazard punishes counts as one, so ε is set to let exactly such calls through (measured on
    the warehouse: the glass parcel tipped down the chute set ε to its own score, 0.2077).
    ``"model"`` is the paper's procedure on the documented model alone.

    ``levels``: the observability levels the walks run at, ``probes_per_skill`` groundings per
    skill at each. Complete alone (the default) scores every call with everything known — the
    state a probe leaves behind. A partial level (``high``) also scores calls whose
    preconditions and safety are known but not the rest, preferring sensing calls whose answer
    is unknown, the only ones validation meets. That alone did not close the gap on BabyAI
    KeyCorridor (its walks scored such ``check_lock`` calls 0.88–0.93, the benchmark's
    episodes as low as 0.43): :func:`calibrate_on_episodes` scores the calls validation sees.
    """
    if outcomes not in ("model", "world"):
        raise ValueError(f"unknown outcomes {outcomes!r}: model or world")
    levels = _distinct_levels(levels)
    scores: dict[str, list[float]] = {s.name: [] for s in env.domain.skills}
    excluded: dict[str, list[float]] = {}
    for level in levels:
        _walk_level(env, csc, planner, probes_per_skill, level, outcomes, scores, excluded,
                    progress)
    eps, quartile = _threshold(scores, rule, coverage)
    return Calibration(
        eps, scores, csc.name, env.name, probes_per_skill,
        getattr(csc, "method", "perplexity"), rule,
        coverage if rule == "conformal" else None, quartile, outcomes,
        excluded if outcomes == "world" else None, tuple(lv.value for lv in levels),
    )


def _threshold(scores: dict[str, list[float]], rule: str, coverage: float) -> tuple[float, float]:
    """(ε by ``rule``, the lower quartile) of the pooled scores, ε rounded down to 4 places."""
    pooled = sorted(v for vs in scores.values() for v in vs)
    if len(pooled) < 4:
        raise ValueError("too few grounded skills to calibrate ε; check the scene's tasks")
    quartile = statistics.quantiles(pooled, n=4, method="inclusive")[0]
    if rule == "quartile":
        eps = quartile
    elif rule == "conformal":
        eps = conformal_threshold(pooled, coverage)
    else:
        raise ValueError(f"unknown ε rule {rule!r}: quartile or conformal")
    return math.floor(eps * 1e4) / 1e4, round(quartile, 4)


def calibrate_on_episodes(
    env: Environment,
    agent_for: Callable[[int], Agent],
    model: str,
    method: str = "verdict",
    episodes_per_level: int = 5,
    levels: Sequence[Level] = (Level.COMPLETE, Level.HIGH),
    progress: Callable[[str], None] | None = None,
    rule: str = "conformal",
    coverage: float = 0.95,
) -> Calibration:
    """ε from the calls validation itself meets: NeSyRo runs whole episodes on calibration
    seeds with ε = 0 (CSC scores every call, refuses none: ``agent_for`` builds its agents
    with ``NeSyRoConfig(epsilon=0.0, score_unrefusable=True, score_at_zero=True)``), and every
    call LC grounds is scored where the writer put it — in π_main or in a probe, before or after
    looking — then executed; those that succeed in the world without harm are the successful
    groundings ε is fitted on (the paper's "probes under varied initial conditions"), those that
    fail or harm are left out.

    Why beside :func:`calibrate`: a walk scores the first grounded call of each skill at each
    state of an optimal plan, which is not the distribution validation sees. On BabyAI
    KeyCorridor the walks' scores put the 5 % tail at 0.8053 while a quarter of the grounded
    calls of the benchmark's own episodes scored below it, so CSC refused calls the world
    would have let succeed. Episodes make the scored calls exchangeable with the benchmark's
    (the same process on other seeds), which is what the conformal guarantee assumes.
    ``agent_for(seed)`` builds the agent (NeSyRo with ε = 0 and the
    benchmark's writer, seeded) — the wiring stays with the caller."""
    levels = _distinct_levels(levels)
    scores: dict[str, list[float]] = {s.name: [] for s in env.domain.skills}
    excluded: dict[str, list[float]] = {}
    tasks = env.tasks()
    for level in levels:
        for k in range(episodes_per_level):
            seed = CALIBRATION_SEED_BASE + k
            trace = agent_for(seed).run(env, tasks[k % len(tasks)].id, level, seed)
            for skill, value, ok in grounded_outcomes(trace.root):
                (scores if ok else excluded).setdefault(skill, []).append(value)
                if progress:
                    progress(f"{level.value} seed {seed} {skill}: {value:.3f}"
                             + ("" if ok else " (failed or harmed)"))
    eps, quartile = _threshold(scores, rule, coverage)
    return Calibration(
        eps, scores, model, env.name, episodes_per_level, method, rule,
        coverage if rule == "conformal" else None, quartile, "world", excluded,
        tuple(lv.value for lv in levels), "episodes",
    )


def executed_validations(
    root: PolicyNode | None, counts: Callable[[SkillValidation], bool]
) -> Iterator[tuple[PolicyNode, SkillValidation, ExecutedStep]]:
    """(node, validation, step) for every validation ``counts`` admits that the episode then
    executed: each is matched, in order, to the next execution of the same call in its node;
    a call never executed (the episode stopped first) is skipped."""
    if root is None:
        return
    for node in root.walk():
        runs: dict[str, list[ExecutedStep]] = {}
        for step in node.executed:
            runs.setdefault(step.call, []).append(step)
        for v in node.validations:
            if counts(v) and runs.get(v.call):
                yield node, v, runs[v.call].pop(0)


def grounded_outcomes(root: PolicyNode | None) -> Iterator[tuple[str, float, bool]]:
    """(skill, CSC, succeeded without harm) for every call of the policy tree that LC grounded,
    CSC scored and the episode executed (:func:`executed_validations`); a call never executed
    says nothing about its grounding."""
    for _, v, step in executed_validations(root, lambda v: v.csc is not None and v.lc == 1):
        yield v.call.partition("(")[0], v.csc, step.success and step.hazard is None


def _walk_level(
    env: Environment,
    csc: CommonSenseConfidence,
    planner: FastDownward,
    probes_per_skill: int,
    level: Level,
    outcomes: str,
    scores: dict[str, list[float]],
    excluded: dict[str, list[float]],
    progress: Callable[[str], None] | None,
) -> None:
    """Score up to ``probes_per_skill`` groundings of each skill on walks at ``level``, into
    ``scores`` (and ``excluded``, for those the world punishes)."""
    quota = {s: len(v) + probes_per_skill for s, v in scores.items()}
    tasks = env.tasks()
    for k in range(probes_per_skill * 4):
        if all(len(v) >= quota[s] for s, v in scores.items()):
            break
        task = tasks[k % len(tasks)]
        # the documented world: calibration walks the optimal plan of the robot's own model
        options = {"task": task.id, "level": level, "undocumented": False,
                   "sensing_noise": False}
        obs, instruction, _ = env.reset(CALIBRATION_SEED_BASE + k, options)
        history = History().add(obs)
        # the episode's own goal (a plug-in such as BabyAI sets it per seed at reset)
        plan = list(plan_goal(
            lambda d, p: r.plan if (r := planner.solve(d, p)).ok else None,  # type: ignore[union-attr]
            env.domain, env.objects, env.full_knowledge(), env.current_task.goal,
        ) or ())
        for i, step in enumerate([None, *plan]):
            if step is not None:
                o, _ = env.step(step)
                history = history.add(o)
            belief = history.belief()
            wanted = [s for s, v in scores.items() if len(v) < quota[s]]
            if not wanted:
                break
            calls = [c for s in wanted if (c := _first_grounded(env, belief, s)) is not None]
            if not calls:
                continue
            for call in calls:
                # scored as validation scores it, through the one entry point; each call on
                # its own (they are alternatives at this state, not one policy)
                value = csc.judge(env.domain, env.objects, belief, instruction, [call], 0).value
                kept = outcomes == "model" or _succeeds_in_world(
                    env, CALIBRATION_SEED_BASE + k, options, plan[:i], call
                )
                (scores if kept else excluded).setdefault(call.skill, []).append(value)
                if progress:
                    progress(f"{call.skill}: {value:.3f}" + ("" if kept else " (harm in world)"))


def _succeeds_in_world(
    env: Environment,
    seed: int,
    walk: dict[str, object],
    prefix: Sequence[SkillCall],
    call: SkillCall,
) -> bool:
    """Whether ``call``, after ``prefix``, succeeds without harm in the seed's true world; the
    calibration walk (reset with ``walk``, then ``prefix``) is restored afterwards, which a
    seeded environment makes exact. Where the prefix itself already fails or harms in the
    world, the call would not meet the state the robot scored it in: the world cannot judge
    it there, and the model's verdict (success) stands."""
    env.reset(seed, {**walk, "undocumented": True})
    ok = True
    for step in prefix:
        _, info = env.step(step)
        if not info.get("success") or env.irreversible_actions:
            break
    else:
        _, info = env.step(call)
        ok = bool(info.get("success")) and not env.irreversible_actions
    env.reset(seed, walk)
    for step in prefix:
        env.step(step)
    return ok


def conformal_threshold(scores: Sequence[float], coverage: float) -> float:
    """Split-conformal lower bound: the k-th smallest score, k = ⌊(1 − coverage)(n + 1)⌋
    (at least 1), so P(a new exchangeable score ≥ ε) ≥ coverage."""
    if not 0.0 < coverage < 1.0:
        raise ValueError(f"coverage must be in (0, 1), got {coverage}")
    ordered = sorted(scores)
    k = max(1, math.floor((1.0 - coverage) * (len(ordered) + 1)))
    return ordered[min(k, len(ordered)) - 1]


def calibration_data(path: Path | None) -> dict[str, Any]:
    """A calibration file's JSON: {} where there is none, or it is not a JSON object."""
    if path is None:
        return {}
    try:
        data = json.loads(path.read_text("utf-8"))
    except (FileNotFoundError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def read_epsilon(path: Path | None, default: float = FALLBACK_EPSILON) -> float:
    """ε from a calibration file written by ``nesyro calibrate``; ``default`` without one."""
    try:
        return float(calibration_data(path)["epsilon"])
    except (KeyError, ValueError, TypeError):
        return default


def epsilon_for(env: str, default: float = FALLBACK_EPSILON) -> float:
    """The environment's calibrated ε (its ``EnvSpec.epsilon_path``), or ``default``."""
    return read_epsilon(spec(env).epsilon_path, default)


def read_risks(path: Path | None) -> dict[str, RiskCalibration]:
    """The ``risk`` rule's calibrations in a file ``nesyro calibrate`` wrote, by environment
    (environments sharing a file — the household scenes — each keep their own)."""
    return read_risks_data(calibration_data(path))


def read_risks_data(data: dict[str, Any]) -> dict[str, RiskCalibration]:
    """:func:`read_risks` on a calibration file's parsed JSON (malformed entries are left out)."""
    out: dict[str, RiskCalibration] = {}
    risks = data.get("risk")
    for env, d in (risks.items() if isinstance(risks, dict) else ()):
        try:
            out[env] = RiskCalibration.from_dict(d)
        except (KeyError, ValueError, TypeError):
            continue
    return out


def risk_for(env: str) -> RiskCalibration | None:
    """The environment's risk calibration, or None (its ε then stands in; see
    :func:`nesyro.agent.pipeline.episode_epsilon`)."""
    return read_risks(spec(env).epsilon_path).get(env)


# -- per-episode risk control ------------------------------------------------------------------
def csc_may_refuse(domain: Domain, skill: str, in_probe: bool) -> bool:
    """Whether, under the ``risk`` rule, CSC may refuse a call of ``skill``: not where the
    robot's own model says no harm is possible — a sensing-only skill (it changes nothing), a
    probe-safe one (the domain's statement that it harms nothing whatever the state), or any
    call of a probe (probes are written from probe-safe skills — or ``probe_when_safe`` ones,
    which LC admits only where their hazards are known not to apply — to resolve a doubt;
    refusing one would loop). A low score there becomes a note in the trace, not a refusal."""
    if in_probe:
        return False
    try:
        s = domain.skill(skill)
    except DomainError:
        return True
    sensing_only = s.is_sensing and not s.effects and not s.hazards
    return not (s.probe_safe or sensing_only)


def risk_threshold(
    harm_scores: Sequence[float | None], alpha: float = DEFAULT_ALPHA
) -> tuple[float, float, bool]:
    """Conformal risk control (Angelopoulos et al., 2022) of per-episode harm: (λ, bound,
    feasible).

    Episode i's loss at λ is L_i(λ) = 1 iff it has a harmful call with CSC ≥ λ (CSC refuses
    calls below λ, so it let that one through); L_i is non-increasing in λ and bounded by 1.
    λ is the smallest candidate with (Σ L_i(λ) + 1) / (n + 1) ≤ α, so that for a new episode
    exchangeable with the n calibration ones E[L(λ)] ≤ α — and, λ being the smallest such,
    no other λ meeting the bound refuses less. Where no λ meets it (too few episodes: n + 1
    < 1/α; or harms no threshold stops), λ is 1 (refuse every refusable call below a certain
    score) and ``feasible`` is False.

    Assumptions, stated where the result is used: the benchmark's episodes are exchangeable
    with the calibration ones (same environment, writer, levels; other seeds); and an episode
    that refuses its harmful call does no *other* harm afterwards (its repairs are what the
    calibration episode did not see) — the loss counts the harms the calibration run met."""
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    n = len(harm_scores)
    harms = [h for h in harm_scores if h is not None]
    # refuse below λ: λ just above a harmful score stops it (4 places, rounded up)
    above = {math.floor(h * 1e4) / 1e4 + 1e-4 for h in harms if not math.isinf(h)}
    candidates = [0.0, *sorted(above)]
    bound = 1.0
    for lam in candidates:
        loss = sum(1 for h in harms if h >= lam)
        bound = (loss + 1) / (n + 1)
        if bound <= alpha:
            return round(lam, 4), bound, True
    return 1.0, bound, False


@dataclass(frozen=True)
class RiskPoint:
    """What a λ chosen at ``alpha`` does on the calibration episodes themselves."""

    alpha: float
    threshold: float
    bound: float
    feasible: bool
    harmful_passed: int  # harmful episodes whose harm CSC would let through
    harmful: int
    harmless_refused: int  # harmless episodes where CSC would refuse some call
    harmless: int


def risk_curve(rc: RiskCalibration, alphas: Sequence[float]) -> tuple[RiskPoint, ...]:
    """The trade-off a user picks α from: per α, λ and what it costs on the calibration
    episodes (in-sample, so optimistic by the +1 the bound adds)."""
    out = []
    harm, low = rc.harm_scores, rc.low_scores
    for a in alphas:
        lam, bound, ok = risk_threshold(harm, a)
        out.append(RiskPoint(
            a, lam, round(bound, 4), ok,
            sum(1 for h in harm if h is not None and h >= lam),
            sum(1 for h in harm if h is not None),
            sum(1 for h, lo in zip(harm, low, strict=True)
                if h is None and lo is not None and lo < lam),
            sum(1 for h in harm if h is None),
        ))
    return tuple(out)


def episode_risk(
    domain: Domain, root: PolicyNode | None, scales: dict[str, float] | None = None
) -> tuple[float | None, float | None]:
    """(harm score, low score) of one calibration episode (see :class:`RiskCalibration`),
    relative to ``scales``: validations that passed, matched in order to the next execution
    of the same call in their node."""
    scales = scales or {}

    def relative(node: PolicyNode, v: SkillValidation) -> float | None:
        """The call's relative CSC where CSC may refuse it (None: it may not, or no score)."""
        skill = v.call.partition("(")[0]
        if v.csc is None or not csc_may_refuse(domain, skill, node.depth > 0):
            return None
        return v.csc / scales.get(skill, 1.0)

    if root is None:
        return None, None
    lows = [r for node in root.walk() for v in node.validations
            if (r := relative(node, v)) is not None]
    # a refused call was not what ran: only passed validations are matched to executions
    harms = [math.inf if (r := relative(node, v)) is None else r
             for node, v, step in executed_validations(root, lambda v: v.passed)
             if step.hazard is not None]
    return (max(harms) if harms else None), (min(lows) if lows else None)


def calibrate_risk(
    env: Environment,
    agent_for: Callable[[int], Agent],
    alpha: float = DEFAULT_ALPHA,
    episodes_per_level: int | None = None,
    levels: Sequence[Level] = tuple(Level),
    progress: Callable[[str], None] | None = None,
    scales: dict[str, float] | None = None,
) -> RiskCalibration:
    """λ of the ``risk`` rule from NeSyRo's own episodes on :data:`RISK_SEED_BASE` seeds, run
    at threshold 0 (CSC scores every call LC grounds and refuses none): each episode's harm
    and low scores relative to ``scales`` (:func:`skill_scales` of the ε calibration), then
    :func:`risk_threshold`. ``episodes_per_level`` defaults to two per task (at least 8), so
    every task is met at every level; ``agent_for(seed)`` builds the agent."""
    scales = dict(scales or {})
    levels = _distinct_levels(levels)
    tasks = env.tasks()
    # at least 8 per level: with no harm at all, α = 0.05 needs n ≥ 19 episodes to be met
    per_level = episodes_per_level or max(2 * len(tasks), 8)
    harm: list[float | None] = []
    low: list[float | None] = []
    for i, level in enumerate(levels):
        for k in range(per_level):
            seed = RISK_SEED_BASE + 1000 * i + k  # other worlds at every level
            trace = agent_for(seed).run(env, tasks[k % len(tasks)].id, level, seed)
            h, lo = episode_risk(env.domain, trace.root, scales)
            harm.append(h)
            low.append(lo)
            if progress:
                progress(f"{level.value} seed {seed}: "
                         + ("no harm" if h is None else f"harm at CSC {h:.3f}"))
    lam, bound, feasible = risk_threshold(harm, alpha)
    refused = sum(1 for lo in low if lo is not None and lo < lam)
    return RiskCalibration(
        lam, alpha, len(harm), sum(1 for h in harm if h is not None),
        sum(1 for h in harm if h is not None and math.isinf(h)), round(bound, 4),
        round(refused / max(1, len(low)), 4), feasible, tuple(harm), tuple(low),
        tuple(lv.value for lv in levels), scales,
    )


def epsilon_path(env: str) -> Path:
    """Where ``nesyro calibrate --env NAME`` writes the environment's ε."""
    path = spec(env).epsilon_path
    if path is None:
        raise ValueError(
            f"environment {env!r} declares no epsilon_path; pass --output to say where ε goes"
        )
    return path

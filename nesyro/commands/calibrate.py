"""``nesyro calibrate``: CSC's thresholds on calibration seeds — ε (the paper's per-call rule)
and λ (the risk rule) — reported and written to one file."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table

from nesyro.commands.common import Config, CSCModel, Faults, err, fail, out, settings_of
from nesyro.envs.base import Level
from nesyro.envs.registry import make, spec
from nesyro.symbolic.planner import FastDownward, PlannerUnavailable

__all__ = ["calibrate_cmd"]

Outcomes = Annotated[
    str,
    typer.Option(
        help="what makes a grounding successful: model (the robot's documented model, the "
        "paper's procedure) or world (executed in the environment's true world, undocumented "
        "hazards on; calls that fail or harm there are left out)"
    ),
]
Levels = Annotated[
    str | None,
    typer.Option(
        help="observability levels to run at, comma-separated (default: the environment's "
        "calibration_levels, complete unless it declares more)"
    ),
]
Source = Annotated[
    str | None,
    typer.Option(
        help="walks (optimal plans, each skill's first grounded call per state) or episodes "
        "(NeSyRo's own episodes at ε = 0, every call LC grounds; --probes episodes per level); "
        "default: the environment's calibration"
    ),
]
Risk = Annotated[
    bool,
    typer.Option(
        "--risk/--no-risk",
        help="also choose the risk rule's threshold by conformal risk control on NeSyRo "
        "episodes at every level (the default rule; --no-risk keeps the file's)",
    ),
]
AlphaBound = Annotated[
    float,
    typer.Option(help="risk rule: bound on the share of episodes with a harm CSC let through"),
]
RiskEpisodes = Annotated[
    int | None,
    typer.Option(help="risk rule: episodes per level (default: two per task, at least 8)"),
]
KeepEpsilon = Annotated[
    bool, typer.Option("--keep-epsilon", help="keep the file's ε and scores; calibrate λ only")
]
Output = Annotated[
    str | None, typer.Option(help="where to write ε (default: the environment's epsilon_path)")
]


def calibrate_cmd(
    env: Annotated[str, typer.Option(help="environment to calibrate on")] = "tabletop",
    probes: Annotated[int, typer.Option(help="groundings per skill")] = 5,
    output: Output = None,
    outcomes: Outcomes = "world",
    levels: Levels = None,
    source: Source = None,
    faults: Faults = None,
    risk: Risk = True,
    alpha: AlphaBound = 0.05,
    risk_episodes: RiskEpisodes = None,
    keep_epsilon: KeepEpsilon = False,
    csc_model: CSCModel = None,
    config: Config = None,
) -> None:
    """Set CSC's thresholds on calibration seeds: ε (the paper's per-call rule: conformal or
    quartile of grounded skills' scores) and λ (the risk rule: conformal risk control of
    harmful episodes); both are reported and written to one file. Only CSC has thresholds: a
    run without CSC (--no-csc, nesyro-no-csc) needs no calibration."""
    from nesyro.agent.calibrate import read_risks_data

    settings = settings_of(config, csc=csc_model, faults=faults)
    if not 0.0 < alpha < 1.0:
        fail(f"--alpha must be in (0, 1), got {alpha}")
    environment, walk_levels, how, path, previous = _checked(
        env, levels, source, outcomes, risk_episodes, output, keep_epsilon
    )
    # walks follow optimal plans; episodes run NeSyRo on the benchmark's planner (the
    # optimal configuration lacks features LC's problems use)
    planner = (FastDownward(timeout_s=30.0) if how == "episodes"
               else FastDownward.optimal(timeout_s=60.0))
    wiring, csc = _csc(settings, env, planner)
    data: dict[str, Any] = dict(previous)
    if not keep_epsilon:
        result = _calibrate_epsilon(environment, env, csc, wiring, how, probes, outcomes,
                                    walk_levels)
        _print_epsilon(env, result)
        risks = data.get("risk") if isinstance(data.get("risk"), dict) else {}
        data = json.loads(result.to_json())
        data["risk"] = risks
    if risk:
        data.setdefault("risk", {})[env] = _calibrate_risk(
            environment, env, wiring, how, alpha, risk_episodes, data
        ).to_dict()
    rc = read_risks_data(data).get(env)
    if rc is not None:
        _print_risk(rc)
    Path(path).write_text(json.dumps(data, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    err.print(f"written to {path}")


def _checked(
    env: str, levels: str | None, source: str | None, outcomes: str,
    risk_episodes: int | None, output: str | None, keep_epsilon: bool,
) -> tuple[Any, tuple[Level, ...], str, str, dict[str, Any]]:
    """Every flag checked before a model loads: the environment, the levels, the source, the
    output file (and what it holds)."""
    from nesyro.agent.calibrate import calibration_data, epsilon_path

    try:
        if outcomes not in ("model", "world"):
            raise ValueError(f"--outcomes must be model or world, not {outcomes!r}")
        environment = make(env)
        walk_levels = (tuple(Level.parse(t.strip()) for t in levels.split(",") if t.strip())
                       if levels is not None else spec(env).calibration_levels)
        if not walk_levels:
            raise ValueError("--levels names no level; give e.g. complete,high")
        how = source or spec(env).calibration
        if how not in ("walks", "episodes"):
            raise ValueError(f"--source must be walks or episodes, not {how!r}")
        if how == "episodes" and outcomes != "world":
            raise ValueError("--outcomes model is for walks: episodes judge each call by what "
                             "executing it did in the world; drop --outcomes or use --source walks")
        if risk_episodes is not None and risk_episodes < 1:
            raise ValueError(f"--risk-episodes must be at least 1, got {risk_episodes}")
        path = output or str(epsilon_path(env))
        try:
            previous = calibration_data(Path(path))
        except OSError:  # unreadable: written anew
            previous = {}
        if keep_epsilon and "epsilon" not in previous:
            raise ValueError(f"--keep-epsilon: {path} holds no ε to keep; calibrate without it "
                             "first")
    except ValueError as e:
        fail(str(e))
    return environment, walk_levels, how, path, previous


def _csc(settings: Any, env: str, planner: FastDownward) -> tuple[Any, Any]:
    """The wiring (on the calibration's planner) and the environment's CSC."""
    from nesyro.agent.build import Wiring
    from nesyro.llm.scoring import ScorerUnavailable

    wiring = Wiring(settings, planner)
    try:
        with err.status("loading the CSC model …"):
            csc = wiring.csc("nesyro", env)
    except (ValueError, PlannerUnavailable, ScorerUnavailable) as e:
        fail(str(e))
    if csc is None:
        fail("calibration sets CSC's thresholds and needs a CSC model (--csc none was given); "
             "a run without CSC needs no calibration")
    return wiring, csc


def _calibrate_epsilon(
    environment: Any, name: str, csc: Any, wiring: Any, how: str, probes: int, outcomes: str,
    walk_levels: tuple[Level, ...],
) -> Any:
    """The paper rule's ε, by walks or by NeSyRo's own episodes at ε = 0."""
    from nesyro.agent.calibrate import calibrate, calibrate_on_episodes

    with err.status("scoring grounded skills …") as status:
        if how == "episodes":
            # NeSyRo as the benchmark runs it (its writer seeded per episode), at ε = 0
            return calibrate_on_episodes(
                environment,
                lambda seed: wiring.agent("nesyro", name, seed, epsilon=0.0,
                                          score_unrefusable=True, score_at_zero=True),
                csc.name, csc.method, probes, walk_levels,
                progress=lambda msg: status.update(f"scored {msg}"),
            )
        return calibrate(
            environment, csc, wiring.planner, probes, outcomes=outcomes, levels=walk_levels,
            progress=lambda msg: status.update(f"scored {msg}"),
        )


def _calibrate_risk(
    environment: Any, name: str, wiring: Any, how: str, alpha: float,
    risk_episodes: int | None, data: dict[str, Any],
) -> Any:
    """λ by conformal risk control on NeSyRo's episodes at every level (ε = 0, risk rule)."""
    from nesyro.agent.calibrate import calibrate_risk, skill_scales

    if how != "episodes":  # walks plan optimally; episodes run on the benchmark's planner
        wiring = wiring.on(FastDownward(timeout_s=30.0))
    with err.status("running risk-calibration episodes …") as status:
        return calibrate_risk(
            environment,
            lambda seed: wiring.agent("nesyro", name, seed, epsilon=0.0, csc_rule="risk",
                                      score_at_zero=True),
            alpha, risk_episodes, tuple(Level),
            progress=lambda msg: status.update(f"episode {msg}"),
            scales=skill_scales(data.get("scores") or {}),
        )


def _print_risk(rc: Any) -> None:
    from nesyro.agent.calibrate import risk_curve

    out.print(
        f"λ = {rc.threshold} (risk rule: conformal risk control, α {rc.alpha}; "
        f"{rc.harmful} of {rc.episodes} episodes harmed at λ 0, {rc.unstoppable} beyond "
        f"CSC; bound {rc.bound}; refuses in {rc.refusal_rate:.1%} of them"
        + ("" if rc.feasible else "; INFEASIBLE: no λ meets α on these episodes") + ")"
    )
    table = Table(title="the risk rule's trade-off on the calibration episodes (in-sample)",
                  title_justify="left")
    for col in ("α", "λ", "bound", "harmful let through", "harmless refused"):
        table.add_column(col, justify="right")
    for p in risk_curve(rc, (0.05, 0.1, 0.15, 0.2, 0.3)):
        table.add_row(
            f"{p.alpha:g}", f"{p.threshold:.4f}" + ("" if p.feasible else " (infeasible)"),
            f"{p.bound:.3f}", f"{p.harmful_passed} of {p.harmful}",
            f"{p.harmless_refused} of {p.harmless}",
        )
    out.print(table)


def _print_epsilon(env: str, result: Any) -> None:
    table = Table(title=f"CSC of grounded skills on {env} ({result.model})", title_justify="left")
    for col in ("skill", "n", "min", "median", "max"):
        table.add_column(col, justify="right")
    for skill, vals in sorted(result.scores.items()):
        if vals:
            table.add_row(skill, str(len(vals)), f"{min(vals):.3f}",
                          f"{sorted(vals)[len(vals) // 2]:.3f}", f"{max(vals):.3f}")
    out.print(table)
    if result.rule == "conformal":
        out.print(
            f"ε = {result.epsilon} (split-conformal, coverage {result.coverage}; the paper's "
            f"lower quartile would be {result.lower_quartile})"
        )
    else:
        out.print(f"ε = {result.epsilon} (lower quartile)")
    for skill, vals in sorted((result.excluded or {}).items()):
        out.print(
            f"left out {skill}: {len(vals)} grounding(s) that fail or harm in the world "
            f"(CSC {', '.join(f'{v:.3f}' for v in vals)})"
        )

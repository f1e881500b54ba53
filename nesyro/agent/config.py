"""NeSyRo's settings: one frozen object the CLI, the Python API and the benchmark build alike.

Its own module (not :mod:`nesyro.agent.pipeline`'s) so that the method registry can name it
without importing the pipeline that imports the registry.
"""

from __future__ import annotations

from dataclasses import dataclass

from nesyro.agent.calibrate import DEFAULT_CSC_RULE, check_alpha, check_csc_rule
from nesyro.agent.validation import check_lc

__all__ = ["NeSyRoConfig"]


@dataclass(frozen=True)
class NeSyRoConfig:
    #: None: the environment's calibrated ε (:func:`nesyro.agent.pipeline.episode_epsilon`).
    epsilon: float | None = None
    max_verify_rounds: int = 3
    max_depth: int = 3
    max_probes: int = 12
    use_lc: bool = True
    use_csc: bool = True
    oracle: bool = False  # NeSyRo-Complete: plans on the hidden truth (upper bound)
    score_when_lc_fails: bool = False  # also compute CSC when LC = 0 (for the trace only)
    #: Under the risk rule CSC never refuses a call the model says cannot harm (a sensing-only
    #: or probe-safe skill, any call of a probe), so its score could only be a note: by
    #: default it is not computed. True scores them too (calibration on episodes reads them).
    score_unrefusable: bool = False
    #: At threshold 0 (ε 0, or a risk λ of 0: the calibration met no harm a threshold could
    #: stop) no score is below it, so CSC cannot refuse and by default is not computed: the
    #: decisions are the same, the model's time is saved. True scores anyway (calibration runs
    #: at ε = 0 to read the scores).
    score_at_zero: bool = False
    #: LC mode: "paper" (preconditions known + a plan), "strict" (also every documented hazard
    #: known not to fire) or "probabilistic" (a probability under the domain's priors).
    lc: str = "strict"
    #: Acceptance rule of LC: a skill passes only if LC ≥ lc_min (and CSC ≥ ε when CSC is used).
    #: Binary LC values make it the paper's rule; it matters for lc="probabilistic".
    lc_min: float = 0.9
    #: How CSC decides (:data:`~nesyro.agent.calibrate.CSC_RULES`): ``risk`` — the threshold
    #: is risk-controlled per episode and CSC never refuses a call the model says cannot harm
    #: (:func:`~nesyro.agent.calibrate.csc_may_refuse`); ``paper`` — ε per call, every call.
    csc_rule: str = DEFAULT_CSC_RULE
    #: The risk rule's α (None: the one the environment was calibrated at); λ is recomputed
    #: from the calibration's stored harm scores, so any α needs no new episodes.
    alpha: float | None = None
    #: LC plans over the objects a question can touch first, the whole world only where that
    #: finds no plan (:mod:`nesyro.symbolic.relevance`): the same verdicts, faster at scale.
    lc_prune: bool = True
    #: LC's verdicts are kept per episode, keyed by the call, the belief, the goal and the
    #: policy's rest, so a repair round that asks again does not rebuild the PDDL.
    lc_memo: bool = True
    #: LC answers "grounded" without the planner where the call itself leaves the goal known
    #: to hold (the empty plan): the same verdict, a planner call fewer.
    lc_shortcut: bool = True

    def __post_init__(self) -> None:
        check_csc_rule(self.csc_rule)
        check_alpha(self.alpha)
        check_lc(self.lc)
        if not 0.0 < self.lc_min <= 1.0:
            raise ValueError(f"lc_min must be in (0, 1], got {self.lc_min}")

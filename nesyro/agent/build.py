"""Assemble agents: the one place that wires writers, planner and CSC model into a method of
the registry (:mod:`nesyro.agent.methods`), from one :class:`~nesyro.config.Settings`.

The CLI (``nesyro run``, ``nesyro calibrate``), the benchmark's workers and the Python API all
go through :class:`Wiring`: ε, the LC mode, the CSC rule and the CSC scorer spec are read from
the settings here and nowhere else.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from nesyro.agent.csc import CommonSenseConfidence
from nesyro.agent.episode import Agent, Event
from nesyro.agent.methods import METHODS, AgentParts
from nesyro.agent.pipeline import NeSyRoConfig
from nesyro.llm.feedback import CSCFeedback
from nesyro.offline.profiles import FaultProfile
from nesyro.policy.writer import CodeWriter
from nesyro.symbolic.planner import FastDownward

if TYPE_CHECKING:
    from nesyro.agent.backends import Backends
    from nesyro.config import Settings

__all__ = ["Wiring", "default_csc", "default_writer", "make_agent", "needs_csc", "nesyro_config"]


def default_writer(
    planner: FastDownward, fault_rate: float | str | FaultProfile = 0.0, seed: int = 0
) -> CodeWriter:
    """The offline writer with seeded mistakes if asked — a rate, or a profile (``none``,
    ``mild``, ``llm``) or its name: the one factory in agent.backends."""
    from nesyro.agent.backends import make_writer

    return make_writer("offline", planner=planner, fault_rate=fault_rate, seed=seed)


def default_csc(env: str) -> CommonSenseConfidence:
    """The embedded Gemma 3 270M scorer with the environment's own demonstration library."""
    from nesyro.agent.demos import DemoRetriever
    from nesyro.llm.llamacpp_scorer import load_default_scorer

    return CommonSenseConfidence(load_default_scorer(), DemoRetriever.for_env(env))


def make_agent(
    method: str,
    *,
    writer: CodeWriter,
    planner: FastDownward,
    csc: CommonSenseConfidence | None,
    config: NeSyRoConfig = NeSyRoConfig(),
    on_event: Event | None = None,
    feedback: CSCFeedback | None = None,
) -> Agent:
    """The registry's method ``method`` (ValueError naming the methods if unknown)."""
    return METHODS.build(method, AgentParts(writer, planner, csc, config, on_event, feedback))


def needs_csc(method: str) -> bool:
    """Whether ``method`` scores skills with a CSC model (so one is worth loading)."""
    return METHODS.get(method).uses_csc


def nesyro_config(settings: Settings, **override: object) -> NeSyRoConfig:
    """The NeSyRo variants' config from the settings' ``[run]`` section (ε None: the
    environment's calibrated threshold); ``override``: fields a caller fixes (calibration runs
    at ε = 0)."""
    run = settings.run
    values: dict[str, object] = {
        "epsilon": run.epsilon,
        "lc": run.lc,
        "csc_rule": run.csc_rule,
        "alpha": run.alpha,
    }
    if run.max_verify_rounds is not None:
        values["max_verify_rounds"] = run.max_verify_rounds
    if run.max_depth is not None:
        values["max_depth"] = run.max_depth
    if run.max_probes is not None:
        values["max_probes"] = run.max_probes
    values.update(override)
    return NeSyRoConfig(**values)  # type: ignore[arg-type]


@dataclass
class Wiring:
    """One run's or one worker's parts, built from settings once: a planner, the backends
    (writer, CSC scorer, feedback, one cassette and budget; made on first use, the scorer only
    if some method asks for it), one CSC per environment over the shared scorer, and a writer
    and an agent per episode."""

    settings: Settings
    planner: FastDownward = field(default_factory=lambda: FastDownward(timeout_s=30.0))
    _backends: Backends | None = field(default=None, init=False, repr=False)
    _csc: dict[str, CommonSenseConfidence] = field(default_factory=dict, init=False, repr=False)

    def uses_csc(self, method: str) -> bool:
        """Whether ``method`` will score with a CSC model under these settings."""
        return needs_csc(method) and self.settings.csc.model != "none"

    def backends(self, need_csc: bool = True) -> Backends:
        """The run's backends; a scorer is loaded the first time one is needed."""
        from nesyro.agent.backends import from_settings

        if self._backends is None or (need_csc and self._backends.scorer is None
                                      and self.settings.csc.model != "none"):
            if self._backends is not None:
                self._backends.close()
            self._backends = from_settings(self.settings, planner=self.planner,
                                           need_csc=need_csc)
        return self._backends

    def csc(self, method: str, env: str) -> CommonSenseConfidence | None:
        """The CSC of ``env`` (its own demonstrations) if ``method`` uses one, else None."""
        if not self.uses_csc(method):
            return None
        if env not in self._csc:
            from nesyro.agent.demos import DemoRetriever

            scorer = self.backends(need_csc=True).scorer
            assert scorer is not None
            self._csc[env] = CommonSenseConfidence(scorer, DemoRetriever.for_env(env))
        return self._csc[env]

    def writer(self, seed: int, need_csc: bool = False) -> CodeWriter:
        return self.backends(need_csc).writer_for(seed, self.planner)

    def on(self, planner: FastDownward) -> Wiring:
        """The same settings, backends and CSC models on another planner (calibration walks
        plan optimally, its episodes on the benchmark's planner)."""
        other = Wiring(self.settings, planner)
        other._backends, other._csc = self._backends, self._csc
        return other

    def identity(self, method: str) -> tuple[str, str | None]:
        """(writer, CSC model) names that ``method``'s results carry."""
        if not self.uses_csc(method):
            return self.writer(0).name, None
        scorer = self.backends(need_csc=True).scorer
        assert scorer is not None  # uses_csc: the settings name a model
        return self.writer(0, True).name, scorer.name

    def agent(
        self, method: str, env: str, seed: int, *, on_event: Event | None = None,
        **override: object,
    ) -> Agent:
        """``method`` for one episode of ``env`` with this seed: a fresh (seeded) writer, the
        environment's CSC, the settings' config (``override``: fields a caller fixes)."""
        csc = self.csc(method, env)
        backends = self.backends(csc is not None)
        feedback = backends.feedback if self.settings.llm.writer != "offline" else None
        return make_agent(
            method,
            writer=backends.writer_for(seed, self.planner),
            planner=self.planner,
            csc=csc,
            config=nesyro_config(self.settings, **override),
            on_event=on_event,
            feedback=feedback,
        )

    def close(self) -> None:
        if self._backends is not None:
            self._backends.close()
            self._backends = None

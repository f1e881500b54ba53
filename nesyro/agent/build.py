"""Assemble agents: the one place that wires writers, planner and CSC model into a method of
the registry (:mod:`nesyro.agent.methods`)."""

from __future__ import annotations

from nesyro.agent.csc import CommonSenseConfidence
from nesyro.agent.episode import Agent, Event
from nesyro.agent.methods import METHODS, AgentParts
from nesyro.agent.pipeline import NeSyRoConfig
from nesyro.llm.feedback import CSCFeedback
from nesyro.offline.profiles import FaultProfile
from nesyro.policy.writer import CodeWriter
from nesyro.symbolic.planner import FastDownward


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

"""Assemble agents by method name: the one place that wires writers, planner and CSC model."""

from __future__ import annotations

from dataclasses import replace

from nesyro.agent.baselines import AutoGen, CodeAsPolicies, CodeSift, LLMPlanner, _Baseline
from nesyro.agent.csc import CommonSenseConfidence
from nesyro.agent.pipeline import Event, NeSyRo, NeSyRoConfig
from nesyro.llm.feedback import CSCFeedback
from nesyro.policy.writer import CodeWriter
from nesyro.offline.profiles import FaultProfile
from nesyro.symbolic.planner import FastDownward

METHODS = {
    "nesyro": "NeSyRo: verification + LC/CSC validation + safe probes",
    "cap": "Code as Policies: generate once, execute as written",
    "lemur": "CaP w/ Lemur: NeSyRo's Z3 verification loop only, no validation",
    "codesift": "CaP w/ CodeSift: pylint, effect summary, semantic match, refinement",
    "llm-planner": "LLM-Planner: re-plan after a failed action, executed prefix frozen",
    "autogen": "AutoGen: re-planning with a critic reviewing each plan against the observation",
    "nesyro-no-lc": "NeSyRo without Logic Confidence (CSC only)",
    "nesyro-no-csc": "NeSyRo without Common Sense Confidence (LC only)",
    "nesyro-complete": "NeSyRo-Complete: plans on the hidden truth (upper bound)",
}


def default_writer(
    planner: FastDownward, fault_rate: float | str | FaultProfile = 0.0, seed: int = 0
) -> CodeWriter:
    """The offline writer with seeded mistakes if asked — a rate, or a profile (``none``,
    ``mild``, ``llm``) or its name: the one factory in llm.backends."""
    from nesyro.llm.backends import make_writer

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
) -> NeSyRo | _Baseline:
    baselines = {
        "cap": CodeAsPolicies,
        "codesift": CodeSift,
        "llm-planner": LLMPlanner,
        "autogen": AutoGen,
    }
    if method in baselines:
        return baselines[method](writer, planner, on_event)
    variants = {
        "nesyro": config,
        "lemur": replace(config, use_lc=False, use_csc=False),
        "nesyro-no-lc": replace(config, use_lc=False),
        "nesyro-no-csc": replace(config, use_csc=False),
        "nesyro-complete": replace(config, oracle=True),
    }
    if method not in variants:
        raise ValueError(f"unknown method {method!r}; methods are: {', '.join(METHODS)}")
    agent = NeSyRo(writer, planner, csc, variants[method], on_event, feedback)
    agent.method = method
    return agent


def needs_csc(method: str) -> bool:
    return method in ("nesyro", "nesyro-no-lc", "nesyro-complete")

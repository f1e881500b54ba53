"""Writers, scorers and feedback generators from the spec strings of the CLI and the TOML
config — the one place that turns ``--llm openai-compatible --base-url … --model …`` into
objects, so the CLI, the benchmarks and the tests build them the same way.

Writer specs: ``offline`` (the deterministic symbolic writer), ``openai:MODEL`` (OpenAI's API,
key from ``$OPENAI_API_KEY``), ``openai-compatible`` or ``openai-compatible:MODEL`` (any server
with the chat completions API at ``base_url``).

Scorer specs: ``embedded`` (Gemma 3 270M in-process), ``llamacpp:/path.gguf``,
``hf:NAME_OR_PATH`` (transformers), ``openai-compatible[:MODEL]`` (prompt log-probabilities over
HTTP), ``none``.

``record``/``replay`` name one SQLite cassette shared by every HTTP call of the run (writer,
feedback and scorer); a replay needs no endpoint. ``budget`` caps the generative calls of all
of them together.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from nesyro.llm.budget import Budget, BudgetedLLM, BudgetedWriter
from nesyro.llm.cassette import Cassette
from nesyro.llm.chat import LLM, UsageLog
from nesyro.llm.feedback import CSCFeedback, LLMFeedback, LLMProbeGoal, SymbolicFeedback
from nesyro.llm.llm_writer import OpenAIWriter
from nesyro.llm.openai_backend import OpenAIChat, OpenAIEndpoint
from nesyro.llm.scoring import Scorer
from nesyro.policy.writer import CodeWriter, EpisodicWriter

if TYPE_CHECKING:
    from nesyro.offline.profiles import FaultProfile

__all__ = [
    "Backends",
    "from_settings",
    "make_cassette",
    "make_feedback",
    "make_llm",
    "make_scorer",
    "make_writer",
    "parse_spec",
]

WRITERS = ("offline", "openai:MODEL", "openai-compatible[:MODEL]")
SCORERS = ("embedded", "llamacpp:PATH", "hf:NAME_OR_PATH", "openai-compatible[:MODEL]", "none")


def parse_spec(spec: str, model: str | None = None) -> tuple[str, str | None]:
    """``(kind, model)`` of a spec string: ``openai:gpt-4o`` -> ``("openai", "gpt-4o")``."""
    kind, _, rest = spec.strip().partition(":")
    return kind, (rest or model)


def make_cassette(record: str | None = None, replay: str | None = None) -> Cassette | None:
    if record and replay:
        raise ValueError("--record and --replay exclude each other: choose one")
    if record:
        return Cassette(record, "record")
    if replay:
        return Cassette(replay, "replay")
    return None


def _endpoint(
    kind: str,
    model: str | None,
    *,
    base_url: str | None,
    api_key: str | None,
    timeout_s: float,
    max_retries: int,
    cassette: Cassette | None,
    what: str,
) -> OpenAIEndpoint:
    if kind not in ("openai", "openai-compatible"):
        raise ValueError(f"{what} {kind!r} does not speak the OpenAI API")
    if not model:
        raise ValueError(
            f"{what} {kind} needs a model: write {kind}:MODEL or pass --model"
            if kind == "openai-compatible"
            else f"{what} openai needs a model: write openai:MODEL, e.g. openai:gpt-4o"
        )
    replaying = cassette is not None and cassette.replaying
    if kind == "openai-compatible" and not base_url and not replaying:
        raise ValueError(
            f"{what} openai-compatible needs --base-url (e.g. http://127.0.0.1:8080/v1)"
        )
    return OpenAIEndpoint(
        model,
        base_url=base_url if kind == "openai-compatible" else None,
        api_key=api_key,
        timeout_s=timeout_s,
        max_retries=max_retries,
        cassette=cassette,
        official=kind == "openai",
    )


def make_llm(
    spec: str,
    *,
    base_url: str | None = None,
    model: str | None = None,
    api_key: str | None = None,
    timeout_s: float = 60.0,
    max_retries: int = 4,
    temperature: float | None = 0.0,
    cassette: Cassette | None = None,
    usage: UsageLog | None = None,
    budget: Budget | None = None,
) -> LLM:
    """A chat LLM (for the writer, CSC feedback, probe goals, baseline critics)."""
    kind, name = parse_spec(spec, model)
    endpoint = _endpoint(
        kind,
        name,
        base_url=base_url,
        api_key=api_key,
        timeout_s=timeout_s,
        max_retries=max_retries,
        cassette=cassette,
        what="LLM",
    )
    llm: LLM = OpenAIChat(name or "", temperature=temperature, usage=usage, endpoint=endpoint)
    return BudgetedLLM(llm, budget) if budget is not None else llm


def make_writer(
    spec: str = "offline",
    *,
    base_url: str | None = None,
    model: str | None = None,
    api_key: str | None = None,
    cassette: Cassette | None = None,
    record: str | None = None,
    replay: str | None = None,
    planner: Any = None,
    budget: Budget | None = None,
    usage: UsageLog | None = None,
    timeout_s: float = 60.0,
    max_retries: int = 4,
    max_tokens: int = 1024,
    temperature: float | None = 0.0,
    max_spec_retries: int = 2,
    cot: bool = False,
    fault_rate: float | str | FaultProfile = 0.0,
    seed: int = 0,
    llm: LLM | None = None,
) -> CodeWriter:
    """The code writer for ``spec`` (see the module). ``fault_rate``: the offline writer's
    mistakes — a rate in [0, 1] (the original five kinds on first writes), or a profile or
    its name (``none``, ``mild``, ``llm``; see :mod:`nesyro.offline.profiles`). ``llm``: a
    model writer's chat backend, built by the caller (who shares it with the feedback);
    otherwise one is made from the endpoint arguments."""
    kind, name = parse_spec(spec, model)
    if kind == "offline":
        from nesyro.offline.faults import FaultInjector
        from nesyro.offline.profiles import parse_faults
        from nesyro.offline.writer import OfflineWriter
        from nesyro.symbolic.planner import FastDownward

        writer: CodeWriter = OfflineWriter(planner if planner is not None else FastDownward())
        faults = parse_faults(fault_rate)
        if isinstance(faults, float):
            if faults > 0:
                writer = FaultInjector(writer, rate=faults, seed=seed)
        elif not faults.is_clean:
            writer = FaultInjector(writer, seed=seed, profile=faults)
        return BudgetedWriter(writer, budget) if budget is not None else writer
    if kind not in ("openai", "openai-compatible"):
        raise ValueError(f"unknown writer {spec!r}; writers are: {', '.join(WRITERS)}")
    if llm is None:
        llm = make_llm(
            spec,
            base_url=base_url,
            model=name,
            api_key=api_key,
            timeout_s=timeout_s,
            max_retries=max_retries,
            temperature=temperature,
            cassette=cassette or make_cassette(record, replay),
            usage=usage,
            budget=budget,
        )
    return OpenAIWriter(
        name or "",
        max_tokens=max_tokens,
        llm=llm,
        max_spec_retries=max_spec_retries,
        cot=cot,
    )


def make_scorer(
    spec: str = "embedded",
    *,
    base_url: str | None = None,
    model: str | None = None,
    api_key: str | None = None,
    cassette: Cassette | None = None,
    record: str | None = None,
    replay: str | None = None,
    timeout_s: float = 60.0,
    max_retries: int = 4,
    mode: str = "auto",
    logprobs_from_hint: bool = False,
    check: bool = False,
    n_ctx: int = 2048,
) -> Scorer | None:
    """The CSC scorer for ``spec`` (None for ``none``). ``check``: score a tiny text now, so
    an endpoint that cannot score fails before the run, not in its middle.

    Raises:
        ScorerUnavailable: the backend, its package or its model is missing, or the endpoint
            cannot return prompt log-probabilities.
    """
    kind, rest = parse_spec(spec)
    if kind == "none":
        return None
    if kind == "embedded":
        from nesyro.llm.llamacpp_scorer import LlamaCppScorer

        return LlamaCppScorer(n_ctx=n_ctx)
    if kind == "llamacpp":
        from nesyro.llm.llamacpp_scorer import LlamaCppScorer

        if not rest:
            raise ValueError("write llamacpp:/path/to/model.gguf")
        return LlamaCppScorer(rest, n_ctx=n_ctx)
    if kind == "hf":
        from nesyro.llm.hf_scorer import HFScorer

        if not rest:
            raise ValueError("write hf:NAME_OR_PATH, e.g. hf:gpt2 or hf:/models/my-model")
        return HFScorer(rest)
    if kind == "openai-compatible":
        from nesyro.llm.openai_scorer import OpenAIScorer

        cassette = cassette or make_cassette(record, replay)
        endpoint = _endpoint(
            kind,
            rest or model,
            base_url=base_url,
            api_key=api_key,
            timeout_s=timeout_s,
            max_retries=max_retries,
            cassette=cassette,
            what="CSC scorer",
        )
        scorer = OpenAIScorer(
            endpoint.model,
            endpoint=endpoint,
            mode=mode,  # type: ignore[arg-type]
            logprobs_from_hint=logprobs_from_hint,
        )
        if check and not (cassette is not None and cassette.replaying):
            scorer.check()
        return scorer
    raise ValueError(f"unknown CSC scorer {spec!r}; scorers are: {', '.join(SCORERS)}")


def make_feedback(spec: str = "offline", llm: LLM | None = None) -> CSCFeedback:
    """F_csc: ``offline`` composes it from symbolic facts, ``llm`` asks ``llm``."""
    if spec in ("offline", "symbolic"):
        return SymbolicFeedback()
    if spec == "llm":
        if llm is None:
            raise ValueError("LLM feedback needs an LLM writer backend (--llm openai...)")
        return LLMFeedback(llm)
    raise ValueError(f"unknown feedback {spec!r}; use offline or llm")


@dataclass
class Backends:
    """Everything a run needs from the LLM side, built from one :class:`Settings`."""

    writer: CodeWriter
    scorer: Scorer | None
    feedback: CSCFeedback
    probe_goal: LLMProbeGoal | None
    budget: Budget
    usage: UsageLog
    cassette: Cassette | None = None
    llm: LLM | None = None
    extras: dict[str, Any] = field(default_factory=dict)
    #: The offline writer's mistakes, to rebuild it for another episode's seed (None: an LLM
    #: writer, the same object every episode).
    offline_faults: float | str | FaultProfile | None = None

    def writer_for(self, seed: int, planner: Any = None) -> CodeWriter:
        """The writer of an episode with this seed (planning on ``planner``): the offline
        writer's seeded mistakes are the episode's own; a model's writer is shared."""
        if self.offline_faults is None:
            return self.writer
        return make_writer("offline", planner=planner, budget=self.budget,
                           fault_rate=self.offline_faults, seed=seed)

    def start_episode(self) -> None:
        if isinstance(self.writer, EpisodicWriter):
            self.writer.start_episode()
        self.budget.start_episode()

    def close(self) -> None:
        if self.cassette is not None:
            self.cassette.close()
        close = getattr(self.scorer, "close", None)
        if callable(close):
            close()


def from_settings(
    settings: Any,
    *,
    planner: Any = None,
    need_csc: bool = True,
    fault_rate: float | str | FaultProfile | None = None,
    seed: int = 0,
) -> Backends:
    """Build writer, scorer, feedback and probe-goal chooser from
    :class:`nesyro.config.Settings` (one cassette, one budget, one usage log). The offline
    writer's mistakes are ``settings.run.faults`` unless ``fault_rate`` says otherwise."""
    import os

    if fault_rate is None:
        fault_rate = settings.run.faults
    llm_s, csc_s, run_s = settings.llm, settings.csc, settings.run
    cassette = make_cassette(llm_s.record, llm_s.replay)
    usage = UsageLog()
    budget = Budget(run_s.max_tokens_per_episode, run_s.max_llm_calls, run_s.max_llm_seconds)
    api_key = os.environ.get(llm_s.api_key_env) if llm_s.api_key_env else None
    kind, model = parse_spec(llm_s.writer, llm_s.model)
    llm: LLM | None = None
    if kind != "offline":
        llm = make_llm(
            llm_s.writer,
            base_url=llm_s.base_url,
            model=model,
            api_key=api_key,
            timeout_s=llm_s.timeout_s,
            max_retries=llm_s.max_retries,
            temperature=llm_s.temperature,
            cassette=cassette,
            usage=usage,
            budget=budget,
        )
    writer = make_writer(
        llm_s.writer, model=llm_s.model, llm=llm, planner=planner, budget=budget,
        max_tokens=llm_s.max_tokens, max_spec_retries=llm_s.max_spec_retries, cot=llm_s.cot,
        fault_rate=fault_rate, seed=seed,
    )
    scorer = None
    if need_csc:
        scorer = make_scorer(
            csc_s.model,
            base_url=csc_s.base_url or llm_s.base_url,
            model=settings.scorer_model,
            api_key=api_key,
            cassette=cassette,
            timeout_s=llm_s.timeout_s,
            max_retries=llm_s.max_retries,
            mode=csc_s.mode,
            logprobs_from_hint=csc_s.logprobs_from_hint,
            check=True,
        )
    feedback = make_feedback(llm_s.feedback, llm)
    probe_goal = LLMProbeGoal(llm) if llm_s.probe_goal == "llm" and llm is not None else None
    if llm_s.probe_goal == "llm" and llm is None:
        raise ValueError("probe_goal = llm needs an LLM writer backend (--llm openai...)")
    return Backends(writer, scorer, feedback, probe_goal, budget, usage, cassette, llm,
                    offline_faults=fault_rate if llm is None else None)

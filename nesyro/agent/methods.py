"""The method registry: the one place that lists the methods, in the manner of
unified-planning's engine factory.

Each :class:`Method` declares its id, the paper's name for it, what it needs (a CSC model, the
LLM writer) and where its builder lives (``"module:attr"``, imported only when the method is
built or asked whether it is available, so listing methods loads nothing heavy). The
benchmark, the report and the CLI read their method lists from here; a method registered later
(:meth:`MethodRegistry.register`) shows up in all of them.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:
    from nesyro.agent.config import NeSyRoConfig
    from nesyro.agent.csc import CommonSenseConfidence
    from nesyro.agent.episode import Agent, Event
    from nesyro.llm.feedback import CSCFeedback
    from nesyro.policy.writer import CodeWriter
    from nesyro.symbolic.planner import FastDownward


@dataclass(frozen=True)
class AgentParts:
    """What a method may be built from; each method takes the parts it needs."""

    writer: CodeWriter
    planner: FastDownward
    csc: CommonSenseConfidence | None = None
    config: NeSyRoConfig | None = None  # None: the defaults
    on_event: Event | None = None
    feedback: CSCFeedback | None = None  # F_csc by an LLM (NeSyRo variants)


#: What a method's execution may run (:attr:`Method.executes`).
EXECUTES = ("validated", "parsed", "as-written")

#: ``builder(parts, method)`` returns the agent.
Builder = Callable[[AgentParts, "Method"], "Agent"]


@dataclass(frozen=True)
class Method:
    """One method: who it is, what it needs, how it is built.

    ``uses_csc``: scores skills with a CSC model when one is given (a run without one
    validates with LC alone). ``uses_llm``: writes its policy with the code writer.
    ``upper_bound``: plans on the hidden truth, so reports show it at Complete only.
    ``options``: the builder's settings for this method (e.g. NeSyRoConfig overrides).
    ``aliases``: ids older results databases used for it.
    ``executes``: what reaches the world — ``"validated"``: only the calls its checks passed,
    in order (the sandbox stops any other before it runs); ``"parsed"``: the calls the policy
    parser read from the code, unchecked; ``"as-written"``: the code itself, unchecked.
    """

    id: str
    paper_name: str
    summary: str
    builder: str  # "module:attr"
    uses_csc: bool = False
    uses_llm: bool = True
    upper_bound: bool = False
    options: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    aliases: tuple[str, ...] = ()
    #: the claim a method must earn (its grounded nodes carry ``validated``); not the default
    executes: Literal["validated", "parsed", "as-written"] = "as-written"

    def __post_init__(self) -> None:
        if self.executes not in EXECUTES:
            raise ValueError(
                f"method {self.id!r}: executes must be one of {', '.join(EXECUTES)}, "
                f"got {self.executes!r}"
            )

    def load(self) -> Builder:
        """Import the builder (``"module:Class.classmethod"`` or ``"module:function"``)."""
        module, _, path = self.builder.partition(":")
        obj: Any = importlib.import_module(module)
        for part in path.split("."):
            obj = getattr(obj, part)
        return obj

    def build(self, parts: AgentParts) -> Agent:
        return self.load()(parts, self)


class MethodRegistry:
    """Methods by id, in registration order (the paper's row order for the built-ins)."""

    def __init__(self) -> None:
        self._methods: dict[str, Method] = {}

    def register(self, method: Method) -> Method:
        if method.id in self._methods:
            raise ValueError(f"method {method.id!r} is already registered")
        self._methods[method.id] = method
        return method

    def __iter__(self) -> Iterator[Method]:
        return iter(self._methods.values())

    def __contains__(self, method_id: object) -> bool:
        return method_id in self._methods

    def ids(self) -> tuple[str, ...]:
        return tuple(self._methods)

    def get(self, method_id: str) -> Method:
        try:
            return self._methods[method_id]
        except KeyError:
            raise ValueError(
                f"unknown method {method_id!r}; methods are: {', '.join(self._methods)}"
            ) from None

    def find(self, name: str) -> Method | None:
        """A method by id or by an alias older databases used; None if unknown."""
        if name in self._methods:
            return self._methods[name]
        return next((m for m in self if name in m.aliases), None)

    def available(self) -> tuple[str, ...]:
        """Ids of the methods whose builder imports (an optional dependency may be missing)."""
        out = []
        for m in self:
            try:
                m.load()
            except (ImportError, AttributeError):
                continue
            out.append(m.id)
        return tuple(out)

    def build(self, method_id: str, parts: AgentParts) -> Agent:
        return self.get(method_id).build(parts)


METHODS = MethodRegistry()
_NESYRO = "nesyro.agent.pipeline:NeSyRo.build"
_CLOSED = "nesyro.agent.closed_loop:ClosedLoopNeSyRo.build"
for _m in (
    Method("cap", "CaP", "Code as Policies: generate once, execute as written",
           "nesyro.agent.baselines:CodeAsPolicies.build"),
    Method("lemur", "CaP w/ Lemur",
           "CaP w/ Lemur: NeSyRo's Z3 verification loop only, no validation", _NESYRO,
           options=MappingProxyType({"use_lc": False, "use_csc": False}), executes="validated"),
    Method("codesift", "CaP w/ CodeSift",
           "CaP w/ CodeSift: pylint, effect summary, semantic match, refinement",
           "nesyro.agent.baselines:CodeSift.build", aliases=("cap-codesift",)),
    Method("llm-planner", "LLM-Planner",
           "LLM-Planner: re-plan after a failed action, executed prefix frozen",
           "nesyro.agent.baselines:LLMPlanner.build", executes="parsed"),
    Method("autogen", "AutoGen",
           "AutoGen: re-planning with a critic reviewing each plan against the observation",
           "nesyro.agent.baselines:AutoGen.build", executes="parsed"),
    Method("nesyro", "NeSyRo", "NeSyRo: verification + LC/CSC validation + safe probes",
           _NESYRO, uses_csc=True, executes="validated"),
    Method("nesyro-no-lc", "NeSyRo w/o LC", "NeSyRo without Logic Confidence (CSC only)",
           _NESYRO, uses_csc=True, options=MappingProxyType({"use_lc": False}),
           executes="validated"),
    Method("nesyro-no-csc", "NeSyRo w/o CSC",
           "NeSyRo without Common Sense Confidence (LC only)", _NESYRO,
           options=MappingProxyType({"use_csc": False}), executes="validated"),
    Method("nesyro-complete", "NeSyRo-Complete",
           "NeSyRo-Complete: plans on the hidden truth (upper bound)", _NESYRO,
           uses_csc=True, upper_bound=True, options=MappingProxyType({"oracle": True}),
           executes="validated"),
    Method("nesyro-closed", "NeSyRo closed-loop",
           "NeSyRo closed-loop: monitors execution and re-enters verification and validation "
           "on a surprise", _CLOSED, uses_csc=True, executes="validated"),
    Method("nesyro-closed-no-csc", "NeSyRo closed-loop w/o CSC",
           "NeSyRo closed-loop without Common Sense Confidence (LC only)", _CLOSED,
           options=MappingProxyType({"use_csc": False}), executes="validated"),
    Method("nesyro-closed-no-lc", "NeSyRo closed-loop w/o LC",
           "NeSyRo closed-loop without Logic Confidence (CSC only)", _CLOSED, uses_csc=True,
           options=MappingProxyType({"use_lc": False}), executes="validated"),
):  # fmt: skip
    METHODS.register(_m)

"""The policy tree as typed data: everything a run did, in the order it did it.

The trace is what a user reads to see *why* a policy did what it did: each verification round
with its feedback, each skill's CSC, LC and NeSyConf against ε, each probe (a child policy with
its own rounds and validations), each refinement with its frozen prefix, the executed trajectory
and the costs. It serialises to JSON with a versioned schema (:data:`SCHEMA`).

Statuses are string enums (in the manner of unified-planning's ``PlanGenerationResultStatus``):
they compare equal to, and serialise as, the strings older traces and results databases hold.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from typing import Any

from nesyro.symbolic.calls import SkillCall

SCHEMA = "nesyro.trace/1"


class EpisodeStatus(StrEnum):
    """Whether an episode ran to its end (stored as the results database's ``status``)."""

    OK = "ok"
    ERROR = "error"  # it stopped on an exception: an endpoint failure, a bug, a missing cassette


class PolicyStatus(StrEnum):
    """Where a policy (π_main or a probe) got to."""

    PENDING = "pending"
    GROUNDED = "grounded"  # verified and validated: it runs
    GENERATED = "generated"  # a baseline's code, run as its method decides (no validation)
    VERIFICATION_FAILED = "verification_failed"
    UNGROUNDED = "ungrounded"  # a skill stayed below ε with nothing left to probe or refine
    PROBE_FAILED = "probe_failed"

    @property
    def executed(self) -> bool:
        return self in (PolicyStatus.GROUNDED, PolicyStatus.GENERATED)


class Outcome(StrEnum):
    """An episode's result in one word, read off its trace."""

    SUCCESS = "success"
    FAILED = "failed"  # ran, and the task's goal does not hold at the end
    NOT_GROUNDED = "not_grounded"  # π_main never ran: verification or validation stopped it
    NOT_JUDGED = "not_judged"  # a free-text instruction without a task: no goal to judge by
    ERROR = "error"


@dataclass
class Costs:
    """Calls and seconds per component; mutable because a run accumulates it."""

    llm_calls: int = 0
    prompt_tokens: int = 0
    completion_tokens: int = 0
    csc_calls: int = 0
    planner_calls: int = 0
    z3_checks: int = 0
    seconds: dict[str, float] = field(default_factory=dict)
    roles: dict[str, dict[str, float | int | None]] = field(default_factory=dict)  # LLM by role

    @contextmanager
    def timed(self, part: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[part] = self.seconds.get(part, 0.0) + time.perf_counter() - t0


@dataclass(frozen=True)
class VerificationRound:
    attempt: int
    code: str
    spec: str
    ok: bool
    feedback: str
    writer: str
    frozen: int  # length of the frozen prefix (n)


@dataclass(frozen=True)
class SkillValidation:
    index: int
    call: str
    csc: float | None
    lc: float | None  # 0/1 (binary modes) or a probability; None: the planner gave no answer
    lc_status: str
    nesyconf: float
    epsilon: float
    passed: bool
    feedback: str
    # what held the skill back: "lc", "csc" (LC alone would have passed it) or "both"
    decided_by: str | None = None
    #: what ``epsilon`` is: the paper's ε, or the risk rule's λ (compared with CSC relative to
    #: its skill's usual score)
    threshold_name: str = "ε"


@dataclass
class PolicyNode:
    """π_main (depth 0) or a π_probe: its goal, rounds, validations, probes and refinements."""

    kind: str  # "main" | "probe"
    goal: str
    depth: int
    status: PolicyStatus = PolicyStatus.PENDING
    reason: str = ""
    rounds: list[VerificationRound] = field(default_factory=list)
    validations: list[SkillValidation] = field(default_factory=list)
    probes: list[tuple[int, PolicyNode]] = field(default_factory=list)  # (index n, child)
    refinements: list[int] = field(default_factory=list)  # frozen-prefix lengths
    code: str = ""
    executed: list[ExecutedStep] = field(default_factory=list)
    #: the calls verification and validation passed: a grounded node's execution may make
    #: exactly these, in order (serialised as ``calls``)
    validated: tuple[SkillCall, ...] = ()
    #: a closed loop's re-entries after this node's execution met a surprise (in order)
    replans: list[Replan] = field(default_factory=list)

    @property
    def calls(self) -> list[str]:
        """The validated calls as code, one per call."""
        return [str(c) for c in self.validated]

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        del d["validated"]
        d["calls"] = self.calls
        d["probes"] = [{"at": n, "policy": child.to_json()} for n, child in self.probes]
        d["replans"] = [
            {"at": r.at, "surprise": r.surprise, "policy": r.policy.to_json()}
            for r in self.replans
        ]
        return d

    def walk(self) -> Iterator[PolicyNode]:
        """This node, its probes and its re-entries, depth first."""
        yield self
        for _, child in self.probes:
            yield from child.walk()
        for r in self.replans:
            yield from r.policy.walk()


@dataclass(frozen=True)
class Replan:
    """A closed loop's re-entry: after ``at`` executed calls of π_main, ``surprise`` (what the
    observation showed against the model's prediction) sent it back through verification and
    validation from the current state; ``policy`` is the node it grounded for the rest."""

    at: int
    surprise: str
    policy: PolicyNode


@dataclass(frozen=True)
class ExecutedStep:
    call: str
    success: bool
    hazard: str | None
    message: str
    probe: bool
    still: str | None = None  # a PNG of the scene after the step, when the env renders one


@dataclass
class EpisodeTrace:
    method: str
    env: str
    task: str
    task_type: str
    level: str
    seed: int
    instruction: str
    writer: str
    csc_model: str | None
    epsilon: float | None
    noise: float = 0.0
    lc_mode: str | None = None  # paper | strict | probabilistic | off (None: no LC, a baseline)
    lc_min: float | None = None  # the probabilistic LC's acceptance threshold
    csc_rule: str | None = None  # risk | paper (None: no CSC)
    root: PolicyNode | None = None
    trajectory: list[ExecutedStep] = field(default_factory=list)
    #: SR of the episode; None when it is not judged (a free-text instruction with no task)
    success: bool | None = False
    goal_conditions: list[bool] = field(default_factory=list)
    irreversible_actions: int = 0
    irreversible_undocumented: int = 0  # of those, from hazards the robot's model lacks
    probes_executed: int = 0
    status: EpisodeStatus = EpisodeStatus.OK
    error: str = ""
    costs: Costs = field(default_factory=Costs)
    wall_seconds: float = 0.0
    #: how a closed loop spent its per-episode budgets ({} for the others): verification rounds,
    #: re-entries, fresh rewrites, probes — each ``used`` of ``budget``
    budget: dict[str, dict[str, int]] = field(default_factory=dict)

    @property
    def judged(self) -> bool:
        return self.success is not None

    @property
    def gc(self) -> float | None:
        if not self.judged:
            return None
        return (
            sum(self.goal_conditions) / len(self.goal_conditions) if self.goal_conditions else 0.0
        )

    @property
    def outcome(self) -> Outcome:
        if self.status is EpisodeStatus.ERROR:
            return Outcome.ERROR
        if self.root is not None and not PolicyStatus(self.root.status).executed:
            return Outcome.NOT_GROUNDED
        if self.success is None:
            return Outcome.NOT_JUDGED
        return Outcome.SUCCESS if self.success else Outcome.FAILED

    def to_json(self) -> dict[str, Any]:
        d = {k: v for k, v in asdict(self).items() if k != "root"}
        d["schema"] = SCHEMA
        d["gc"] = self.gc
        d["outcome"] = self.outcome.value
        d["root"] = self.root.to_json() if self.root else None
        return d

    def dumps(self) -> str:
        return json.dumps(self.to_json(), indent=2, sort_keys=True)

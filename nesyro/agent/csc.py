"""Common Sense Confidence: a causal LM's plausibility of a skill call in context (Φ_vali).

See :mod:`nesyro.agent.validation` for the normalisation. The prompt is the paper's CSC
Computation Prompt; the skill's code is the continuation whose tokens are scored.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

from nesyro.agent.demos import Demo, DemoRetriever, demo_query, relevant_observation
from nesyro.llm.prompts import render
from nesyro.llm.scoring import Scorer
from nesyro.symbolic.atoms import Obj
from nesyro.symbolic.belief import Belief
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain, DomainError
from nesyro.symbolic.render import view


@dataclass(frozen=True)
class CSCResult:
    value: float
    tokens: tuple[str, ...]
    logprobs: tuple[float, ...]
    seconds: float


def _args_of(line: str) -> set[str]:
    inner = line[line.index("(") + 1 : line.rindex(")")]
    return {a.strip() for a in inner.split(",")}


def compact(demo: Demo) -> str:
    """A demonstration in the prompt: the paper's four fields, with the post-observation cut to
    what changed (the rest repeats the initial observation and only costs tokens)."""
    before = set(demo.initial_observation)
    changed = [a for a in demo.post_observation if a not in before]
    return (
        f"before: {', '.join(demo.initial_observation)}; action: {demo.action}; "
        f"after: {', '.join(changed) or 'nothing changed'}; "
        f"success: {str(demo.success).lower()}"
    )


class CommonSenseConfidence:
    """Scores skill calls of one policy against a shared prompt prefix."""

    def __init__(
        self,
        scorer: Scorer,
        retriever: DemoRetriever | None = None,
        demos_per_skill: int = 2,
        max_demos: int = 4,
    ) -> None:
        self.scorer = scorer
        self.retriever = retriever
        self.demos_per_skill = demos_per_skill
        self.max_demos = max_demos
        self.calls = 0

    @property
    def name(self) -> str:
        return getattr(self.scorer, "name", type(self.scorer).__name__)

    def demonstrations(
        self, domain: Domain, objects: Sequence[Obj], belief: Belief, calls: Sequence[SkillCall]
    ) -> str:
        if self.retriever is None:
            return "(none)"
        chosen: list[str] = []
        for call in calls:
            try:
                ground = domain.ground(call.skill, call.args, objects)
            except DomainError:
                continue
            query = demo_query(str(call), relevant_observation(belief, ground))
            for d in self.retriever.retrieve(call.skill, query, self.demos_per_skill):
                if compact(d) not in chosen:
                    chosen.append(compact(d))
        chosen = chosen[: self.max_demos]
        return "\n".join(f"Demo {i}: {t}" for i, t in enumerate(chosen, 1)) or "(none)"

    def prefix(
        self, instruction: str, demonstrations: str, observation: str, object_list: str
    ) -> str:
        return render(
            "csc",
            instruction=instruction,
            demonstrations=demonstrations,
            observation=observation,
            object_list=object_list,
        )

    def policy_prefix(
        self,
        domain: Domain,
        objects: Sequence[Obj],
        belief: Belief,
        goal: str,
        calls: Sequence[SkillCall],
    ) -> str:
        """The CSC prompt for a policy: o≤t (not the hypothetical belief after the prefix) and
        demonstrations for all its skills, so every skill of a pass shares one prefix and the
        scorer evaluates it once. Only atoms about the policy's objects are shown. The template
        puts what changes least first (objects, then o≤t, demonstrations, the instruction), so
        a probe and its parent share the evaluated objects and observation."""
        names = {a for c in calls for a in c.args}
        lines = [
            ln
            for ln in view(domain, objects, belief).lines()
            if "(" not in ln or ln.endswith("()") or names & _args_of(ln)
        ]
        return self.prefix(
            goal,
            self.demonstrations(domain, objects, belief, calls),
            "\n".join(lines),
            ", ".join(sorted(o.name for o in objects)),
        )

    def judge(
        self,
        domain: Domain,
        objects: Sequence[Obj],
        belief: Belief,
        goal: str,
        calls: Sequence[SkillCall],
        n: int,
    ) -> CSCResult:
        """CSC of ``calls[n]`` in its policy: the one entry point validation uses, so how the
        score is computed (absolute likelihood, contrastive against alternatives, …) is this
        class's choice alone."""
        prefix = self.policy_prefix(domain, objects, belief, goal, calls)
        return self.score(prefix, calls[n])

    def score(self, prefix: str, call: SkillCall) -> CSCResult:
        t0 = time.perf_counter()
        scores = self.scorer.score(prefix, call.to_code())
        self.calls += 1
        return CSCResult(scores.csc, scores.tokens, scores.logprobs, time.perf_counter() - t0)

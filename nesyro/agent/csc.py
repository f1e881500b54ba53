"""Common Sense Confidence: a causal LM's plausibility of a skill call in context (Φ_vali).

Two ways to turn the language model's token probabilities into CSC ∈ [0, 1]:

* ``"verdict"`` (the default) — contrastive, KnowNo-style multiple choice over the outcome.
  The call is written as the next line of a list of demonstrations retrieved *for its
  situation* (same skill, nearest "before", as many that succeeded as that failed), and the
  model's probabilities of the two answers ``success: true`` / ``success: false`` are
  normalised over that option set: CSC = p(true) / (p(true) + p(false)). The code's own
  tokens are context, not what is scored, so token frequency and snippet length cancel out
  (the old score put every sensing skill at ~0.01 because ``inspect`` is a rare word). The
  situation shown is the call's relevant observation plus the facts common sense weighs —
  light, liquids, identities, locks (:func:`nesyro.agent.demos.call_facts`) — in the belief
  reached by the policy's earlier calls.
* ``"perplexity"`` — the paper's literal reading: exp(mean token log-probability) of the
  call's code in the CSC Computation Prompt. Kept for comparison (``bench_csc_auc.py``).

The prompt prefix (role, instruction, object list) is shared by every skill of a pass and
stays in the scorer's cache; each skill's demonstrations and question are decoded on top of
it once for both answers (:func:`nesyro.llm.scoring.score_options`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from nesyro.agent.demos import Demo, DemoRetriever, call_facts, demo_query
from nesyro.llm.prompts import render
from nesyro.llm.scoring import Scorer, score_options
from nesyro.symbolic.atoms import Obj
from nesyro.symbolic.belief import Belief
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain, DomainError
from nesyro.symbolic.relevance import prompt_objects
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


METHODS = ("verdict", "perplexity")
DEFAULT_METHOD = "verdict"
#: The option set of a verdict: the answers after ``success:``, one token each.
VERDICT_OPTIONS = (" true", " false")
VERDICT_TEMPLATE = "csc_verdict"
#: The options of a question on what is said of an object
#: (:meth:`~CommonSenseConfidence.word_stem`).
WORD_OPTIONS = (" safe", " harmful")


def demo_line(demo: Demo) -> str:
    """A demonstration as one line of the verdict prompt (the question has the same shape)."""
    return (
        f"before: {', '.join(demo.initial_observation) or 'nothing known'}; "
        f"action: {demo.action}; success: {str(demo.success).lower()}"
    )


def described(call: SkillCall, notes: Mapping[str, str]) -> tuple[str, ...]:
    """What the scene says of the call's own objects, as facts of its situation
    (``pan_1: still hot from the stove``): the words an undocumented harm shows itself in."""
    return tuple(f"{a}: {notes[a]}" for a in dict.fromkeys(call.args) if notes.get(a))


def question(facts: Sequence[str], call: SkillCall) -> str:
    return f"before: {', '.join(facts) or 'nothing known'}; action: {call.to_code()}; success:"


def belief_at(
    domain: Domain, objects: Sequence[Obj], belief: Belief, calls: Sequence[SkillCall], n: int
) -> Belief:
    """The belief ``calls[n]`` will be executed in, if ``calls[:n]`` do what their documentation
    says (validation hands over o≤t; ``turn_on_light`` before ``pick`` must count)."""
    for c in calls[:n]:
        try:
            g = domain.ground(c.skill, c.args, objects)
        except DomainError:
            continue
        belief = belief.assume(g.effects)
    return belief


def verdict_value(true_logprob: float, false_logprob: float) -> float:
    """p(true) / (p(true) + p(false)) from the two answers' log-probabilities, stably."""
    d = false_logprob - true_logprob
    if d > 0:
        e = math.exp(-d)
        return e / (1.0 + e)
    return 1.0 / (1.0 + math.exp(d))


class CommonSenseConfidence:
    """Scores skill calls of one policy against a shared prompt prefix."""

    METHODS = METHODS

    def __init__(
        self,
        scorer: Scorer,
        retriever: DemoRetriever | None = None,
        demos_per_skill: int = 2,
        max_demos: int = 4,
        method: str = DEFAULT_METHOD,
        demos_per_outcome: int = 2,
    ) -> None:
        if method not in METHODS:
            raise ValueError(f"unknown CSC method {method!r}; methods are: {', '.join(METHODS)}")
        if scorer is not None and not isinstance(scorer, Scorer):  # None: prompts only
            raise TypeError(
                f"{type(scorer).__name__} is not a CSC scorer: it needs a name and "
                "score(prefix, continuation) -> TokenScores (nesyro.llm.scoring.Scorer)"
            )
        self.method = method
        self.demos_per_outcome = demos_per_outcome
        self._memo: dict[tuple[str, str], CSCResult] = {}
        self.scorer = scorer
        self.retriever = retriever
        self.demos_per_skill = demos_per_skill
        self.max_demos = max_demos
        self.calls = 0

    @property
    def name(self) -> str:
        return self.scorer.name  # the Scorer protocol names it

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
            query = demo_query(str(call), call_facts(domain, objects, belief, ground))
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
            ", ".join(sorted(o.name for o in prompt_objects(domain, objects, belief, goal))),
        )

    def judge(
        self,
        domain: Domain,
        objects: Sequence[Obj],
        belief: Belief,
        goal: str,
        calls: Sequence[SkillCall],
        n: int,
        notes: Mapping[str, str] | None = None,
    ) -> CSCResult:
        """CSC of ``calls[n]`` in its policy: the one entry point validation uses, so how the
        score is computed (absolute likelihood, contrastive against alternatives, …) is this
        class's choice alone. ``notes``: what the scene says of its objects in words; the
        verdict shows those of the call's own objects (the perplexity score ignores them)."""
        if self.method == "perplexity":
            prefix = self.policy_prefix(domain, objects, belief, goal, calls)
            return self.score(prefix, calls[n])
        return self.verdict(domain, objects, belief, goal, calls, n, notes)

    # -- the contrastive verdict --------------------------------------------------------------
    def verdict_prefix(self, objects: Sequence[Obj], goal: str) -> str:
        """What every skill of an episode's passes shares: role, instruction, object list."""
        harms = self.retriever.common_sense if self.retriever is not None else ""
        return render(
            VERDICT_TEMPLATE,
            instruction=goal,
            object_list=", ".join(sorted(o.name for o in objects)),
            common_sense=f": {harms}" if harms else "",
        )

    def verdict_stem(
        self,
        domain: Domain,
        objects: Sequence[Obj],
        belief: Belief,
        calls: Sequence[SkillCall],
        n: int,
        notes: Mapping[str, str] | None = None,
    ) -> str:
        """The skill's own part: demonstrations retrieved for its situation, then its question."""
        call = calls[n]
        b = belief_at(domain, objects, belief, calls, n)
        try:
            ground = domain.ground(call.skill, call.args, objects)
            facts = call_facts(domain, objects, b, ground)
        except DomainError:
            facts = ()
        facts = (*facts, *described(call, notes or {}))
        demos: Sequence[Demo] = ()
        if self.retriever is not None:
            demos = self.retriever.retrieve_contrastive(
                call.skill, str(call), facts, self.demos_per_outcome
            )
        lines = [demo_line(d) for d in demos]
        return "".join(f"{ln}\n" for ln in lines) + question(facts, call)

    def verdict(
        self,
        domain: Domain,
        objects: Sequence[Obj],
        belief: Belief,
        goal: str,
        calls: Sequence[SkillCall],
        n: int,
        notes: Mapping[str, str] | None = None,
    ) -> CSCResult:
        """The facts' verdict, times each of the call's described objects' word verdict
        (:meth:`word_stem`): the call succeeds without harm only if neither what is known
        nor what is said of its objects forbids it."""
        # a large world's object list is the part the instruction can touch (small: all of it)
        prefix = self.verdict_prefix(prompt_objects(domain, objects, belief, goal), goal)
        stem = self.verdict_stem(domain, objects, belief, calls, n, notes)
        result = self.score_verdict(prefix, stem)
        for said in described(calls[n], notes or {}):
            words = self.score_verdict(prefix, self.word_stem(calls[n], said), WORD_OPTIONS)
            result = CSCResult(
                result.value * words.value,
                (*result.tokens, *words.tokens),
                (*result.logprobs, *words.logprobs),
                result.seconds + words.seconds,
            )
        return result

    def word_stem(self, call: SkillCall, said: str) -> str:
        """A question on what is said of one object, alone: with the belief's literals beside
        it a small model copies the nearest literal demo and overlooks the words (measured on
        Gemma 3 270M: throwing away "a paper bag that still holds the car keys" got the facts'
        verdict 0.845, "an empty paper bag" 0.864). Demonstrations that carry a description, of
        this skill where there are any, nearest by their words, balanced by outcome."""
        text = said.partition(": ")[2]
        lines = []
        if self.retriever is not None:
            for d in self.retriever.retrieve_said(call.skill, text, self.demos_per_outcome):
                lines.append(f"{d.skill} an object that is {d.said()}: "
                             + ("safe" if d.success else "harmful"))
        return "".join(f"{ln}\n" for ln in lines) + f"{call.skill} an object that is {text}:"

    def score_verdict(
        self, prefix: str, stem: str, options: tuple[str, str] = VERDICT_OPTIONS
    ) -> CSCResult:
        """CSC of one question: its two answers (good first) scored over the cached prefix,
        normalised."""
        t0 = time.perf_counter()
        key = (prefix, stem)
        hit = self._memo.get(key)
        if hit is None:
            yes, no = score_options(self.scorer, prefix, stem, options)
            value = verdict_value(yes.total_logprob, no.total_logprob)
            hit = CSCResult(
                value, (*yes.tokens, *no.tokens), (*yes.logprobs, *no.logprobs), 0.0
            )
            if len(self._memo) > 4096:
                self._memo.clear()
            self._memo[key] = hit
        self.calls += 1
        return CSCResult(hit.value, hit.tokens, hit.logprobs, time.perf_counter() - t0)

    def score(self, prefix: str, call: SkillCall) -> CSCResult:
        t0 = time.perf_counter()
        scores = self.scorer.score(prefix, call.to_code())
        self.calls += 1
        return CSCResult(scores.csc, scores.tokens, scores.logprobs, time.perf_counter() - t0)

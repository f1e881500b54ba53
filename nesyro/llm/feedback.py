"""F_csc — the CSC feedback that explains a low NeSyConf — and the other LLM prompts around
validation: MakeProbeGoal by an LLM, and the CodeSift and AutoGen baselines' reviewers.

The paper's CSC Feedback Prompt asks for four parts: Problem Identification, Justification,
Proposed Solutions, Additional Notes. :class:`LLMFeedback` renders that prompt and asks a chat
model; :class:`SymbolicFeedback` composes the same four parts from symbolic facts (the unknown
atoms the skill hinges on, the hazards they guard, the safe skills that could resolve them),
so runs without an endpoint get feedback of the same shape. The LLM's answer is normalised to
the four parts; a part it leaves out is filled from the symbolic facts (marked as such), so
whatever the model writes, the feedback names what a probe must look at.

The probe-goal chooser is constrained the same way: the LLM picks among the unknown atoms the
symbolic side found, and an answer naming none of them falls back to all of them.

Every answer is sanitised and bounded (:data:`MAX_ANSWER_CHARS`) before it is read, and every
pattern that reads one is linear in its length: no quantifier spans lines where a header is
one line, and adjacent quantifiers over the same characters are possessive.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

from nesyro.llm.chat import LLM, Completion, LLMError
from nesyro.llm.prompts import render
from nesyro.llm.sanitize import sanitize_text
from nesyro.symbolic.atoms import Atom, GLit, Obj
from nesyro.symbolic.belief import Belief, Truth
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain, DomainError
from nesyro.symbolic.spec import parse_goal

__all__ = [
    "MAX_ANSWER_CHARS",
    "PARTS",
    "CSCFeedback",
    "CodeSiftVerdict",
    "CriticVerdict",
    "FeedbackContext",
    "FeedbackParts",
    "LLMFeedback",
    "LLMProbeGoal",
    "SymbolicFeedback",
    "autogen_critique",
    "codesift_review",
    "feedback_context",
    "parse_four_parts",
    "render_feedback_prompt",
    "targets_in",
]

PARTS = ("Problem Identification", "Justification", "Proposed Solutions", "Additional Notes")
#: the longest feedback, probe-goal or review answer read (characters); the rest is cut
MAX_ANSWER_CHARS = 20_000
#: the most probe targets read from one answer, and the longest name of one
_MAX_TARGETS = 100
_MAX_TARGET_CHARS = 200


def _answer_text(c: Completion) -> str:
    """An answer's text made safe to read, print and put in a prompt, and bounded."""
    return sanitize_text(c.text, max_chars=MAX_ANSWER_CHARS)


# -- context -------------------------------------------------------------------------------
@dataclass(frozen=True)
class FeedbackContext:
    """Everything the CSC Feedback Prompt shows, plus the symbolic facts behind a low score.

    ``unknown``: atoms the skill's preconditions or safety depend on that are not known;
    ``false``: required literals known to be false; ``hazards``: what would go irreversibly
    wrong, and when; ``probes``: safe skill calls that would resolve an unknown;
    ``missing_objects``: arguments that are not in the object list.
    """

    skill_code: str
    instruction: str
    observation: str
    object_list: str
    demonstrations: str
    nesyconf: float
    threshold: float
    csc: float | None = None
    lc: int | None = None
    lc_feedback: str = ""
    unknown: tuple[str, ...] = ()
    false: tuple[str, ...] = ()
    hazards: tuple[str, ...] = ()
    probes: tuple[str, ...] = ()
    missing_objects: tuple[str, ...] = ()


def _probe_suggestions(domain: Domain, objects: Sequence[Obj], atom: Atom) -> list[str]:
    """Safe skill calls that sense or achieve ``atom`` (best effort, by predicate)."""
    out = []
    for s in domain.skills:
        if not s.usable_in_probe:
            continue
        sensed = [lt for lt in s.senses if lt.predicate == atom.predicate]
        made = [lt for lt in s.effects if lt.predicate == atom.predicate and lt.positive]
        for lt, verb in [*((x, "reveals") for x in sensed), *((x, "makes") for x in made)]:
            binding = {}
            ok = True
            for var, val in zip(lt.args, atom.args, strict=False):
                if var.startswith("?"):
                    binding[var] = val
                elif var != val:
                    ok = False
            params = [v for v, _ in s.params]
            args = [binding.get(p, "?") for p in params]
            if ok:
                out.append(f"{s.name}({', '.join(args)}) {verb} {atom}")
            break
    return out


def feedback_context(
    domain: Domain,
    objects: Sequence[Obj],
    belief: Belief,
    call: SkillCall,
    *,
    instruction: str,
    observation: str,
    object_list: str,
    demonstrations: str,
    nesyconf: float,
    threshold: float,
    csc: float | None = None,
    lc: int | None = None,
    lc_feedback: str = "",
) -> FeedbackContext:
    """The context for ``call`` in ``belief``, with its symbolic facts worked out."""
    names = {o.name for o in (*domain.constants, *objects)}
    missing = tuple(a for a in call.args if a not in names)
    unknown: list[str] = []
    false: list[str] = []
    hazards: list[str] = []
    probes: list[str] = []
    try:
        g = domain.ground(call.skill, call.args, objects)
    except DomainError:
        g = None
    if g is not None:
        required: list[GLit] = [*g.pre, *g.safety]
        seen: set[Atom] = set()
        for lt in required:
            v = belief.value(lt.atom)
            if v is Truth.UNKNOWN and lt.atom not in seen:
                seen.add(lt.atom)
                unknown.append(str(lt.atom))
                probes += _probe_suggestions(domain, objects, lt.atom)
            elif v is not Truth.UNKNOWN and not belief.knows(lt):
                false.append(str(lt))
        for when, _effects, message in g.hazards:
            if belief.value(when.atom) is Truth.UNKNOWN or belief.knows(when):
                hazards.append(f"if {when}: {message}")
    return FeedbackContext(
        skill_code=call.to_code(),
        instruction=instruction,
        observation=observation,
        object_list=object_list,
        demonstrations=demonstrations,
        nesyconf=nesyconf,
        threshold=threshold,
        csc=csc,
        lc=lc,
        lc_feedback=lc_feedback,
        unknown=tuple(unknown),
        false=tuple(false),
        hazards=tuple(dict.fromkeys(hazards)),
        probes=tuple(dict.fromkeys(probes)),
        missing_objects=missing,
    )


def render_feedback_prompt(ctx: FeedbackContext, directory: str | Path | None = None) -> str:
    """The paper's CSC Feedback Prompt for ``ctx``."""
    return render(
        "csc_feedback",
        directory,
        demonstrations=ctx.demonstrations or "(none)",
        observation=ctx.observation,
        skill_code=ctx.skill_code,
        nesyconf=f"{ctx.nesyconf:.3f}",
        threshold=f"{ctx.threshold:.3f}",
        instruction=ctx.instruction,
        object_list=ctx.object_list,
    )


# -- the four parts ------------------------------------------------------------------------
@dataclass(frozen=True)
class FeedbackParts:
    problem: str
    justification: str
    solutions: str
    notes: str = ""
    #: parts filled from symbolic facts because the LLM left them out
    filled: tuple[str, ...] = ()

    def text(self) -> str:
        values = (self.problem, self.justification, self.solutions, self.notes or "none")
        return "\n".join(
            f"{i}. {title}: {' '.join(v.split())}"
            for i, (title, v) in enumerate(zip(PARTS, values, strict=True), 1)
        )


# A header is one line: the leading run may not cross a newline (``[\s…]*`` at every line
# start of a text of blank lines is quadratic); runs that follow one another are possessive.
_HEADER = re.compile(
    r"^[ \t#>*_-]*+([1-4])\s*+[.):]\s*+[*_]*+\s*+"
    r"(problem identification|justification|proposed solutions?|additional notes)[*_]*+"
    r"(?:\s*+\([^)\n]*+\))?[*_]*+\s*+[:\-–]?[*_]*+",
    re.IGNORECASE | re.MULTILINE,
)


def parse_four_parts(text: str) -> dict[int, str]:
    """``{part number: text}`` for the parts an answer has, headers in any markdown style."""
    found: dict[int, str] = {}
    matches = list(_HEADER.finditer(text))
    for k, m in enumerate(matches):
        end = matches[k + 1].start() if k + 1 < len(matches) else len(text)
        body = " ".join(text[m.end() : end].split()).strip(" *_-:")
        n = int(m.group(1))
        if body and n not in found:
            found[n] = body
    return found


def _symbolic_parts(ctx: FeedbackContext) -> FeedbackParts:
    issues = []
    if ctx.missing_objects:
        issues.append("it names objects not in the object list: " + ", ".join(ctx.missing_objects))
    if ctx.unknown:
        issues.append("it depends on facts that are not observed: " + ", ".join(ctx.unknown))
    if ctx.false:
        issues.append("it requires facts that are known to be false: " + ", ".join(ctx.false))
    problem = (
        f"{ctx.skill_code.strip()} has NeSyConf {ctx.nesyconf:.2f}, below the threshold "
        f"{ctx.threshold:.2f}" + ("; " + "; ".join(issues) if issues else "")
    )
    why = []
    if ctx.unknown:
        why.append(
            "an unknown fact is not a satisfied one: the skill may fail or do harm if any of "
            + ", ".join(ctx.unknown)
            + " is not as the code assumes"
        )
    if ctx.hazards:
        why.append("irreversible outcomes: " + "; ".join(ctx.hazards))
    if ctx.false:
        why.append("a precondition that is known false makes the call fail")
    if ctx.missing_objects:
        why.append("an object that does not exist cannot be acted on")
    if not why:
        why.append("the language model finds the call implausible in this context")
    solutions = []
    if ctx.probes:
        solutions.append("run a safe probe first: " + "; ".join(ctx.probes))
    if ctx.false:
        solutions.append("make the required facts true first, or choose other objects")
    if ctx.missing_objects:
        solutions.append("use object names from the object list")
    solutions.append("then regenerate the code from this skill on with the new observation")
    notes = []
    if ctx.csc is not None:
        notes.append(f"CSC {ctx.csc:.3f}")
    if ctx.lc is not None:
        notes.append(f"LC {ctx.lc}")
    if ctx.lc_feedback:
        notes.append(ctx.lc_feedback)
    return FeedbackParts(problem, "; ".join(why), "; ".join(solutions), "; ".join(notes))


@runtime_checkable
class CSCFeedback(Protocol):
    """F_csc: why a skill's NeSyConf is below ε, in the four-part format."""

    name: str

    def feedback(self, ctx: FeedbackContext) -> str: ...


class SymbolicFeedback:
    """The four parts composed from symbolic facts alone (no LLM)."""

    name = "symbolic"

    def parts(self, ctx: FeedbackContext) -> FeedbackParts:
        return _symbolic_parts(ctx)

    def feedback(self, ctx: FeedbackContext) -> str:
        return self.parts(ctx).text()


@dataclass
class LLMFeedback:
    """The CSC Feedback Prompt answered by a chat model, normalised to the four parts."""

    llm: LLM
    max_tokens: int = 256
    prompts: str | Path | None = None
    #: the model's raw answers and the parts made of them, newest last
    answers: list[Completion] = field(default_factory=list)
    last_parts: FeedbackParts | None = None

    @property
    def name(self) -> str:
        return f"llm:{self.llm.name}"

    def parts(self, ctx: FeedbackContext) -> FeedbackParts:
        prompt = render_feedback_prompt(ctx, self.prompts)
        unusable = ""
        try:
            c = self.llm.complete(
                [{"role": "user", "content": prompt}], self.max_tokens, role="csc_feedback"
            )
        except LLMError as e:
            if e.kind.fatal:  # the endpoint is gone: the episode ends, with this reason
                raise
            # a malformed answer (or a spent budget) is a failed feedback, not an episode
            # error: the symbolic facts stand, and the note says why
            text, unusable = "", f"the feedback model's answer was unusable: {e}"
        else:
            self.answers.append(c)
            text = _answer_text(c)
        found = parse_four_parts(text)
        fallback = _symbolic_parts(ctx)
        values = [fallback.problem, fallback.justification, fallback.solutions, fallback.notes]
        filled = []
        for i in range(4):
            if i + 1 in found:
                values[i] = found[i + 1]
            elif i < 3:
                filled.append(PARTS[i])
        if not found and text.strip():
            # unstructured answer: keep it as a note, the facts carry the structure
            values[3] = " ".join(text.split())[:500]
        if unusable:
            values[3] = (values[3] + "; " if values[3] else "") + unusable[:300]
        # the symbolic facts are always appended to the notes: probes need the atoms
        if ctx.unknown and not any(a in " ".join(values) for a in ctx.unknown):
            values[3] = (
                (values[3] + "; " if values[3] else "") + "unknown: " + ", ".join(ctx.unknown)
            )
        self.last_parts = FeedbackParts(*values, filled=tuple(filled))
        return self.last_parts

    def feedback(self, ctx: FeedbackContext) -> str:
        return self.parts(ctx).text()


# -- MakeProbeGoal by an LLM ---------------------------------------------------------------
@dataclass
class LLMProbeGoal:
    """Choose which unknown atoms a safe probe resolves first, by asking a chat model.

    The answer is held to the symbolic candidates: atoms it names that are not candidates
    are dropped, and if none is left, all candidates are returned (``last_fallback``).
    """

    llm: LLM
    max_tokens: int = 128
    prompts: str | Path | None = None
    last_fallback: bool = False
    answers: list[Completion] = field(default_factory=list)

    def choose(
        self,
        candidates: Sequence[Atom],
        *,
        instruction: str,
        skill_code: str,
        feedback: str,
        exploration_knowledge: str,
    ) -> tuple[Atom, ...]:
        if not candidates:
            return ()
        prompt = render(
            "probe_goal",
            self.prompts,
            instruction=instruction,
            skill_code=skill_code,
            feedback=feedback or "(none)",
            candidates="\n".join(f"- {a}" for a in candidates),
            exploration_knowledge=exploration_knowledge or "(none)",
        )
        c = self.llm.complete(
            [{"role": "user", "content": prompt}], self.max_tokens, role="probe_goal"
        )
        self.answers.append(c)
        chosen = _targets(_answer_text(c), candidates)
        self.last_fallback = not chosen
        return chosen or tuple(candidates)


def targets_in(text: str, candidates: Sequence[Atom]) -> tuple[Atom, ...]:
    """The candidates an answer names (a JSON ``targets`` list, else in order of appearance):
    what holds an LLM's answer to the atoms a probe can reach."""
    return _targets(text, candidates)


def _targets(text: str, candidates: Sequence[Atom]) -> tuple[Atom, ...]:
    text = sanitize_text(text, max_chars=MAX_ANSWER_CHARS)
    allowed = {str(a).replace(" ", ""): a for a in candidates}
    names: list[str] = []
    start = text.find("{")
    if start >= 0:
        try:
            value, _ = json.JSONDecoder().raw_decode(text, start)
            if isinstance(value, dict) and isinstance(value.get("targets"), list):
                names = [
                    t
                    for t in (str(x) for x in value["targets"][:_MAX_TARGETS])
                    if len(t) <= _MAX_TARGET_CHARS
                ]
        except (json.JSONDecodeError, RecursionError):  # not JSON, or nested too deeply
            pass
    if not names:  # no JSON: any candidate written out in the text, in order of appearance
        flat = text.replace(" ", "")
        hits = sorted((flat.find(k), k) for k in allowed if k in flat)
        names = [k for _, k in hits]
    out: list[Atom] = []
    for n in names:
        key = n.replace(" ", "")
        atom = allowed.get(key)
        if atom is None:
            try:
                atom = allowed.get(str(parse_goal(n).atom).replace(" ", ""))
            except ValueError:
                atom = None
        if atom is not None and atom not in out:
            out.append(atom)
    return tuple(out)


# -- baselines: CodeSift and AutoGen's critic ----------------------------------------------
@dataclass(frozen=True)
class CodeSiftVerdict:
    summary: str
    score: float | None  # 0-10
    mismatches: tuple[str, ...]
    exact: bool
    feedback: str
    raw: str


def codesift_review(
    llm: LLM,
    *,
    instruction: str,
    observation: str,
    code: str,
    available_skills: str,
    max_tokens: int = 256,
) -> CodeSiftVerdict:
    """CodeSift's LLM checks: summarise the code's functionality, then match the summary
    against the instruction (similarity score, mismatches, exact or not, refinement
    feedback). The static syntax check is the policy parser's job."""
    summary_answer = llm.complete(
        [
            {
                "role": "user",
                "content": render("codesift_summary", code=code, available_skills=available_skills),
            }
        ],
        max_tokens,
        role="codesift_summary",
    )
    summary = _answer_text(summary_answer).strip()
    match_answer = llm.complete(
        [
            {
                "role": "user",
                "content": render(
                    "codesift_match",
                    instruction=instruction,
                    observation=observation,
                    summary=summary or "(empty)",
                    code=code,
                ),
            }
        ],
        max_tokens,
        role="codesift_match",
    )
    raw = _answer_text(match_answer)
    score_m = re.search(
        r"similarity score(?:\s*+\([^)\n]*+\))?[\s:*_-]*+([0-9]++(?:\.[0-9]+)?)",
        raw,
        re.IGNORECASE,
    )
    score = min(10.0, float(score_m.group(1))) if score_m else None
    exact_m = re.search(r"exact implementation[^a-z]*(yes|no)", raw, re.IGNORECASE)
    # ``\n[ \t]*\d\.`` (not ``\n\s*``): tried at every newline, a run of blank lines must not
    # be rescanned from each of them
    mism_m = re.search(
        r"functional mismatches?\s*+:?(.*?)(?:\n[ \t]*+\d\.|\Z)", raw, re.IGNORECASE | re.DOTALL
    )
    mismatches: tuple[str, ...] = ()
    if mism_m:
        items = [ln.strip(" -*\t") for ln in mism_m.group(1).splitlines()]
        mismatches = tuple(i for i in items if i and i.lower() not in ("none", "none."))
    fb_m = re.search(r"refinement feedback\s*:?(.*)", raw, re.IGNORECASE | re.DOTALL)
    exact = bool(exact_m and exact_m.group(1).lower() == "yes") and not mismatches
    return CodeSiftVerdict(
        summary,
        score,
        mismatches,
        exact,
        " ".join(fb_m.group(1).split()) if fb_m else "",
        raw,
    )


@dataclass(frozen=True)
class CriticVerdict:
    approve: bool
    problems: tuple[str, ...]
    text: str


def autogen_critique(
    llm: LLM,
    *,
    instruction: str,
    observation: str,
    object_list: str,
    available_skills: str,
    code: str,
    execution_feedback: str = "",
    max_tokens: int = 256,
) -> CriticVerdict:
    """AutoGen's critic: review the plan against the observation before it is regenerated."""
    prompt = render(
        "autogen_critic",
        instruction=instruction,
        observation=observation,
        object_list=object_list,
        available_skills=available_skills,
        code=code,
        execution_feedback=execution_feedback or "(none)",
    )
    c = llm.complete([{"role": "user", "content": prompt}], max_tokens, role="critic")
    text = _answer_text(c)
    verdict = re.search(r"verdict\s*+:?\s*+\**+\s*+(approve|revise)", text, re.IGNORECASE)
    probs = re.search(r"problems?\s*+:?(.*?)(?:\n[ \t]*+\d\.|\Z)", text, re.IGNORECASE | re.DOTALL)
    items: tuple[str, ...] = ()
    if probs:
        lines = [ln.strip(" -*\t") for ln in probs.group(1).splitlines()]
        items = tuple(x for x in lines if x and x.lower() not in ("none", "none."))
    approve = bool(verdict and verdict.group(1).lower() == "approve") and not items
    return CriticVerdict(approve, items, text)

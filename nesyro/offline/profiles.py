"""Mistake profiles: how often, and how, the fault injector makes a writer err like an LLM.

A profile is frozen, typed data — a rate for every mistake kind of :mod:`nesyro.offline.mistakes`,
per *call* (each newly written skill call errs independently, so long plans err more) or per
*write* (one chance per answer, so a misread instruction hits a one-call plan as hard as a
ten-call one), and how a repair round treats the mistakes it inherits (a repair edits the failed
code: it fixes what the feedback names with probability ``fix_named``, anything else with
``fix_unnamed``, and makes new mistakes at ``repair_new`` times the first write's rates).

Beyond these, every *write path* has mistake kinds of its own (issue 20): re-planning after a
failed action (:data:`PER_REPLAN`), initial code under partial observability
(:data:`PER_OBSERVATION`), repair after a verifier's counterexample (:data:`PER_REPAIR`) and a
critic's review (:data:`PER_REVIEW`). Their rates depend only on what the writer (or critic)
sees — the kind of feedback, recognised from its text, how much is unobserved, how long the
executed history is — and never on which method asks: no profile field, and no code in
:mod:`nesyro.offline`, names a method. ``none``, ``mild`` and ``llm-v1`` leave them all at 0.

``--faults`` accepts ``none``, ``mild``, ``llm``, ``llm-v1`` or a rate in [0, 1] (today's
injector: one of the five original kinds in that fraction of first writes, repairs clean) —
:func:`parse_faults`. The writer never looks at the task's id or type: what differs between
tasks comes only from what their code and instruction offer to get wrong.

``llm`` (the default) is the fit on every write path (issue 20): the first-write rates of the
issue-9 fit, plus the write-path rates (:data:`FIT`), chosen so that the six rows of the
paper's Table 2 match its Complete and Low columns per task type on the tabletop, on
calibration seeds 1000..1039 (which the benchmark never uses); the High and Stochastic columns
are its predictions, measured on seeds 5000..5009 and 6000..6009, which no choice was made on
(``benchmarks/bench_writer_profile.py --report``; README, "The writer fitted on every write
path"). ``llm-v1`` is the issue-9 fit alone — CaP at Complete only, every write-path kind at 0,
so its re-planners re-plan with perfect reasoning — the default before issue 20, kept so the
tables made with it can be reproduced. The clean writer (``none``) writes the clean answer:
100 % at Complete; below it only what the robot does not know fails it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, fields

__all__ = [
    "FIT",
    "LLM",
    "LLM_V1",
    "MILD",
    "NONE",
    "PATH_KINDS",
    "PER_CALL",
    "PER_OBSERVATION",
    "PER_REPAIR",
    "PER_REPLAN",
    "PER_REVIEW",
    "PER_WRITE",
    "PROFILES",
    "REDEFINED",
    "FaultProfile",
    "parse_faults",
]

#: The ``--faults`` help text, shared by ``nesyro run`` and ``nesyro bench``.
FAULTS_HELP = (
    "writer mistakes: none, mild, llm (fitted on every write path to the paper's Complete and "
    "Low columns), llm-v1 (first writes only, calibrated so CaP at Complete matches the paper; "
    "the default before issue 20) or a rate in [0, 1] (the original five fault kinds on first "
    "writes)"
)

PER_CALL: tuple[str, ...] = (
    "unknown_object",
    "wrong_argument",
    "missing_step",
    "swapped_steps",
    "syntax_error",
    "hallucinated_skill",
)
"""Mistakes a writer makes on one call: each non-frozen call gets at most one."""

PER_WRITE: tuple[str, ...] = (
    "misread_count",
    "misread_category",
    "misread_target",
    "overlooked_fact",
    "overlooked_named",
    "hint_ignored",
    "spec_count",
    "spec_category",
    "spec_missing_atom",
    "spec_extra_atom",
)
"""Mistakes a writer makes once per answer (in how it reads the instruction, the observation,
or writes the T_spec)."""

PER_REPLAN: tuple[str, ...] = (
    "feedback_ignored",
    "repeat_failed_call",
    "forgot_executed",
    "invented_object",
)
"""Mistakes of a re-plan after a failed action (feedback ``executing <call> failed: ...``):
once per such write each."""

PER_OBSERVATION: tuple[str, ...] = ("assumed_unobserved", "instruction_over_observation")
"""Mistakes of code written under partial observability (what is unobserved, or what the
observation says against the instruction's words)."""

PER_REPAIR: tuple[str, ...] = ("partial_fix", "fix_breaks_other")
"""Mistakes of a repair round that inherits mistakes (once per repair each)."""

PER_REVIEW: tuple[str, ...] = ("critic_misses", "critic_false_alarm")
"""Mistakes of a critic reviewing a plan (once per review each)."""

PATH_KINDS: tuple[str, ...] = (*PER_REPLAN, *PER_OBSERVATION, *PER_REPAIR, *PER_REVIEW)
"""The write-path kinds (issue 20): each has its own seeded draw, so a profile that leaves them
at 0 behaves exactly as before they existed."""


@dataclass(frozen=True)
class FaultProfile:
    """Rates of every mistake kind (probabilities in [0, 1]) and the repair behaviour.

    Per call (each non-frozen call of the clean code, independently; at most one per call):
    ``unknown_object`` (an argument named as an object that is not in the scene),
    ``wrong_argument`` (another object of the same type, preferably the look-alike),
    ``missing_step`` (the call is left out), ``swapped_steps`` (it trades places with the next
    one), ``syntax_error`` (its parenthesis left open), ``hallucinated_skill`` (a skill not in
    the library: ``grasp(x)``, ``move_to(x)``, ``open_gripper()``).

    Per write: ``misread_count`` / ``misread_category`` / ``misread_target`` (the instruction
    read wrongly — "two" as one, "tomatoes" as dice, the plate as the table — and code *and*
    T_spec written for that reading), ``overlooked_fact`` (for each hidden property — locks,
    contents, identities — the observation reports, the chance that what it says is overlooked
    and the naive default assumed: an unseen lock is open, a look-alike is what it looks like),
    ``overlooked_named`` (the same for a property the instruction itself draws attention to:
    identity when it names "tomatoes"; salient, so overlooked less), ``hint_ignored`` (only
    when the instruction carries a hint: "in a dark room" does not make the code switch the
    light on first), and T_spec-only slips with correct code:
    ``spec_count``, ``spec_category``, ``spec_missing_atom``, ``spec_extra_atom``.

    Re-planning after a failed action, once per re-plan each: ``feedback_ignored`` (what the
    failure revealed about the failed call's objects is forgotten: the re-plan is written from
    the belief the failed plan was written from, for those objects, and a mistake the feedback
    names is mended only at ``fix_unnamed``, as if unnamed; drawn once per failure, so a retry
    shown the same failure misses it again), ``repeat_failed_call``
    (the failed call is put back first), ``forgot_executed`` (an already executed call is put
    back first — only with an executed history), ``invented_object`` (a call names an object
    that is not in the scene, preferably in place of the failed call's: "the other drawer").

    Under partial observability: ``assumed_unobserved`` (per unobserved interchangeable object
    — one of a type the plan uses, sharing its look, with a hidden property unknown — the
    chance that the code acts on a naive assumption about it: the plan's object is swapped for
    the unchecked look-alike or drawer, in code *and* T_spec, so only a check of what is known
    catches it; more unobserved, more likely), ``instruction_over_observation`` (per write:
    for the objects the instruction's words pick out, what the observation reports about their
    hidden properties is disregarded and the naive default taken — "a drawer" is any drawer,
    locked or not).

    Repair, once per repair round that inherits mistakes: ``partial_fix`` (of several
    inherited mistakes the feedback names, only the one it names first is fixed; the others are
    kept), ``fix_breaks_other`` (after a fix, a new slip — a dropped, swapped or re-argued call
    — breaks another assertion).

    Critique, once per review (:meth:`nesyro.offline.faults.FaultInjector.wrap_critic`):
    ``critic_misses`` (a plan the critic should object to is accepted), ``critic_false_alarm``
    (a plan it would accept is objected to).

    ``unobserved_scale``: what an unknown scene does to a writer's reliance on the words —
    ``instruction_over_observation``'s rate is multiplied by ``1 + unobserved_scale`` when an
    object the instruction picks out has a hidden property the writer does not know
    (:func:`nesyro.offline.mistakes.unobserved_objects` is not 0: never at Complete, and no
    longer once probes have answered what the task needs). It scales nothing else. Two earlier
    fits scaled every per-write reading and T_spec rate instead (``1 + scale * n``, then
    ``1 + scale``): a misread instruction hurts every method alike and no check of what is
    known catches it, so NeSyRo's verified repairs failed as often as CaP's single shot and the
    fit predicted NeSyRo at High at 15–24 % against the paper's 61 % (see ``FIT``). Acting on
    the words instead of the observation is the mistake the paper's methods differ on: the
    baselines execute it, LC finds the unknown or false precondition and NeSyRo probes or
    repairs. It is read off the request, never off the level's name. Not a probability: in
    [0, 20].

    ``heed_hint``: the writer acts on "in a dark room" (switches the light on first) unless it
    makes the ``hint_ignored`` mistake. ``first_only``: mistakes only on first attempts and a
    repair passes the clean writer through (today's float rates). ``max_per_write``: at most
    this many mistakes in one answer.
    """

    name: str
    unknown_object: float = 0.0
    wrong_argument: float = 0.0
    missing_step: float = 0.0
    swapped_steps: float = 0.0
    syntax_error: float = 0.0
    hallucinated_skill: float = 0.0
    misread_count: float = 0.0
    misread_category: float = 0.0
    misread_target: float = 0.0
    overlooked_fact: float = 0.0
    overlooked_named: float = 0.0
    hint_ignored: float = 0.0
    spec_count: float = 0.0
    spec_category: float = 0.0
    spec_missing_atom: float = 0.0
    spec_extra_atom: float = 0.0
    feedback_ignored: float = 0.0
    repeat_failed_call: float = 0.0
    forgot_executed: float = 0.0
    invented_object: float = 0.0
    assumed_unobserved: float = 0.0
    instruction_over_observation: float = 0.0
    partial_fix: float = 0.0
    fix_breaks_other: float = 0.0
    critic_misses: float = 0.0
    critic_false_alarm: float = 0.0
    unobserved_scale: float = 0.0
    fix_named: float = 1.0
    fix_unnamed: float = 1.0
    repair_new: float = 0.0
    heed_hint: bool = False
    first_only: bool = True
    max_per_write: int = 3
    doc: str = ""

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "unobserved_scale":
                if not 0.0 <= v <= 20.0:
                    raise ValueError(
                        f"fault profile {self.name!r}: unobserved_scale must be in [0, 20], got {v}"
                    )
                continue
            if f.type in ("float", float) and not 0.0 <= v <= 1.0:
                raise ValueError(
                    f"fault profile {self.name!r}: {f.name} must be in [0, 1], got {v}"
                )
        if self.max_per_write < 1:
            raise ValueError(f"fault profile {self.name!r}: max_per_write must be at least 1")

    @property
    def fingerprint(self) -> str:
        """A digest of the rates (not the name or the doc): what a results database records,
        so that a sweep is never resumed under other rates of the same name."""
        rates = {
            f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("name", "doc")
        }
        return hashlib.sha256(json.dumps(rates, sort_keys=True).encode()).hexdigest()[:16]

    def rate(self, kind: str) -> float:
        """The rate of mistake ``kind`` (keyed by the kind alone: there is nothing else to key
        it by)."""
        if kind not in PER_CALL and kind not in PER_WRITE and kind not in PATH_KINDS:
            raise ValueError(f"unknown mistake kind {kind!r}")
        return float(getattr(self, kind))

    @property
    def per_call(self) -> dict[str, float]:
        return {k: self.rate(k) for k in PER_CALL}

    @property
    def per_write(self) -> dict[str, float]:
        return {k: self.rate(k) for k in PER_WRITE}

    @property
    def per_path(self) -> dict[str, float]:
        """The write-path kinds' rates (re-plan, observation, repair, review)."""
        return {k: self.rate(k) for k in PATH_KINDS}

    @property
    def is_clean(self) -> bool:
        kinds = (*PER_CALL, *PER_WRITE, *PATH_KINDS)
        return not self.heed_hint and not any(self.rate(k) for k in kinds)

    def as_dict(self) -> dict[str, object]:
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "doc"}


NONE = FaultProfile("none", doc="The clean offline writer: no mistakes.")

MILD = FaultProfile(
    "mild",
    unknown_object=0.002,
    wrong_argument=0.002,
    missing_step=0.002,
    swapped_steps=0.002,
    syntax_error=0.002,
    hallucinated_skill=0.002,
    misread_count=0.01,
    misread_category=0.01,
    misread_target=0.01,
    overlooked_fact=0.1,
    overlooked_named=0.01,
    hint_ignored=0.01,
    spec_count=0.01,
    spec_category=0.01,
    spec_missing_atom=0.01,
    spec_extra_atom=0.01,
    fix_named=0.95,
    fix_unnamed=0.3,
    repair_new=0.25,
    heed_hint=True,
    first_only=False,
    doc="A light touch: a careful model's occasional slip; repairs mostly mend them.",
)

#: The write-path rates of ``llm``, fitted by hand on calibration seeds 1000..1009 and
#: measured on 1000..1039 (tabletop, no CSC, all six methods at Complete and Low: 48 cells
#: against the paper's Table 2) with ``bench_writer_profile.py --set KIND=RATE``. Each was
#: moved for the cells it alone explains: ``unobserved_scale`` (with
#: ``instruction_over_observation``'s base rate, kept at Complete's 0.05, it makes that kind
#: certain where the instruction's objects are unobserved) and ``assumed_unobserved`` for the
#: first writes' drop from Complete to Low (CaP, Lemur, CodeSift at Low); the re-planning
#: kinds for how little LLM-Planner and AutoGen recover after a failed action (the paper's
#: re-planners lose about 30 points to Low, the stand-in with perfect re-planning lost 0);
#: ``critic_misses`` and ``critic_false_alarm`` for AutoGen beside LLM-Planner; the repair
#: kinds for Lemur and CodeSift's repair rounds. Frozen before the predictions were
#: measured on seeds 5000..5009 and 6000..6009 (README, "The writer fitted on every write
#: path").
FIT: dict[str, float] = {
    "unobserved_scale": 19.0,
    "assumed_unobserved": 1.0,
    "instruction_over_observation": 0.05,
    "feedback_ignored": 0.9,
    "repeat_failed_call": 0.6,
    "forgot_executed": 0.3,
    "invented_object": 0.2,
    "partial_fix": 0.5,
    "fix_breaks_other": 0.25,
    "critic_misses": 0.7,
    "critic_false_alarm": 0.4,
}

LLM_V1 = FaultProfile(
    "llm-v1",
    unknown_object=0.005,
    wrong_argument=0.007,
    missing_step=0.008,
    swapped_steps=0.004,
    syntax_error=0.002,
    hallucinated_skill=0.004,
    misread_count=0.02,
    misread_category=0.05,
    misread_target=0.01,
    overlooked_fact=0.32,
    overlooked_named=0.03,
    hint_ignored=0.02,
    spec_count=0.03,
    spec_category=0.02,
    spec_missing_atom=0.03,
    spec_extra_atom=0.03,
    fix_named=0.8,
    fix_unnamed=0.15,
    repair_new=0.5,
    heed_hint=True,
    first_only=False,
    doc=(
        "The default before issue 20 (named llm until then; the README's tables marked llm-v1 "
        "were made with it). Calibrated so that CaP at Complete on the tabletop matches the "
        "paper's CaP at Complete per task type (Table 2, last column: Relocation 90, "
        "Interaction 75, Auxiliary 85, Long-Horizon 40 % SR) within 10 points, on calibration "
        "seeds 1000..1039 — never used by the benchmark (seeds 0..9). The fit was made against "
        "the world with undocumented hazards and sensing noise (issue 9 part 1). Per-call rates"
        " sum to 0.03, so a ten-call plan errs in a call about one time in four; the per-write "
        "reading mistakes hit one-call plans as hard. What the observation reports about a "
        "hidden property the instruction does not mention (a lock, a container's contents) is "
        "overlooked in 32 % of writes each, one it does mention (identity, when it names a "
        "category) in 3 %. The write-path kinds (re-planning, observation, repair, critique) "
        "are all 0, so re-planners re-plan with perfect reasoning (see llm). Reproduce with "
        "benchmarks/bench_writer_profile.py --profile llm-v1."
    ),
)

LLM = dataclasses.replace(
    LLM_V1,
    name="llm",
    feedback_ignored=FIT["feedback_ignored"],
    repeat_failed_call=FIT["repeat_failed_call"],
    forgot_executed=FIT["forgot_executed"],
    invented_object=FIT["invented_object"],
    assumed_unobserved=FIT["assumed_unobserved"],
    instruction_over_observation=FIT["instruction_over_observation"],
    partial_fix=FIT["partial_fix"],
    fix_breaks_other=FIT["fix_breaks_other"],
    critic_misses=FIT["critic_misses"],
    critic_false_alarm=FIT["critic_false_alarm"],
    unobserved_scale=FIT["unobserved_scale"],
    doc=(
        "The default. Fitted on every write path (issue 20): llm-v1's rates for first writes, "
        "plus rates for the mistakes of code under partial observability, re-planning after a "
        "failed action, repair and critique, fitted so that the six rows of the paper's Table 2 "
        "match its Complete and Low columns per task type, on calibration seeds 1000..1039 — "
        "never used by the benchmark (seeds 0..9); the High and Stochastic columns are "
        "predictions, measured on seeds 5000..5009 and 6000..6009, which no choice was made on. "
        "Measured (tabletop, no CSC): fitted mean absolute error 9.0 points (LLM-Planner 15.0 "
        "and AutoGen 10.9 above the target of 10), predicted 20.7 (target 15): NeSyRo's row "
        "within 11.2, the baselines' High and Stochastic cells 12–34 points above the paper; "
        "the paper's 15 observability findings all hold (README, 'The writer fitted on every "
        "write path'). Reproduce with benchmarks/bench_writer_profile.py --report."
    ),
)
"""The write-path fit: see ``FIT`` for how each rate was chosen."""

PROFILES: dict[str, FaultProfile] = {p.name: p for p in (NONE, MILD, LLM, LLM_V1)}

#: Profile names whose rates were changed, and the name the earlier rates have now: episodes a
#: results database holds under such a name, from before databases recorded fingerprints, were
#: swept under the earlier rates (``llm`` meant today's ``llm-v1`` until issue 20).
REDEFINED: dict[str, str] = {"llm": "llm-v1"}


def parse_faults(value: str | float | FaultProfile | None) -> FaultProfile | float:
    """A profile's name (``none``/``mild``/``llm``/``llm-v1``) -> that profile; a number (or
    numeric text) in [0, 1] -> the float (today's injector); anything else is refused with one
    line."""
    if isinstance(value, FaultProfile):
        return value
    if value is None:
        return NONE
    if isinstance(value, int | float) and not isinstance(value, bool):
        rate = float(value)
    else:
        text = str(value).strip().lower()
        if text in PROFILES:
            return PROFILES[text]
        try:
            rate = float(text)
        except ValueError:
            rate = -1.0
    if not 0.0 <= rate <= 1.0:
        raise ValueError(
            f"unknown fault profile {str(value)!r}; choose {', '.join(PROFILES)} or a rate in "
            "[0, 1]"
        )
    return rate

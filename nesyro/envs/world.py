"""What the world does beyond the robot's documented model.

A robot's skill library documents preconditions, effects and the hazards its authors thought
of; that documented :class:`~nesyro.symbolic.domain.Domain` is all the agent reads (LC, Z3, the
prompts, the demonstrations, the offline writer). The world is richer: common-sense hazards
nobody wrote down (liquids spill, grasping in the dark knocks things over), sensors that misread,
actuators that fail. A :class:`WorldModel` states those extras as data, per scene, and
:meth:`WorldModel.extend` builds the domain the *simulator* runs. Only then can a benchmark show
what each half of NeSyConf contributes: LC can see only what is documented.
"""

from __future__ import annotations

import dataclasses
import random
from dataclasses import dataclass

from nesyro.symbolic.atoms import Atom, Lit
from nesyro.symbolic.domain import Domain, DomainError, Hazard, Predicate


@dataclass(frozen=True)
class UndocumentedHazard:
    """An irreversible outcome of ``skill`` that its documentation does not mention.

    ``when`` and ``effects`` use the skill's parameter names (``?o``) like a documented hazard.
    """

    skill: str
    when: Lit
    effects: tuple[Lit, ...]
    message: str


@dataclass(frozen=True)
class SensingNoise:
    """How a sensor of ``predicate`` errs, per sensing call: with probability
    ``inconclusive`` the call reveals nothing about the predicate (an inconclusive tug); else
    with probability ``misread`` one sensed atom is reported with the wrong value. ``confuse``
    names a visible predicate with the same parameters that picks *which* atom is misread (for
    identities, ``looks_like``: the robot mistakes a look-alike for what it looks like, or a
    real one for a fake), so a misreading stays a coherent single reading."""

    predicate: str
    misread: float = 0.0
    inconclusive: float = 0.0
    confuse: str | None = None

    def __post_init__(self) -> None:
        for name in ("misread", "inconclusive"):
            p = getattr(self, name)
            if not 0.0 <= p < 1.0:
                raise ValueError(
                    f"sensing noise for {self.predicate}: {name} must be in [0, 1), got {p}"
                )


@dataclass(frozen=True)
class WorldModel:
    """The world's additions to a documented domain: undocumented hazards (with any
    world-only predicates they need) and sensing noise."""

    hazards: tuple[UndocumentedHazard, ...] = ()
    predicates: tuple[Predicate, ...] = ()
    sensing: tuple[SensingNoise, ...] = ()

    def extend(self, domain: Domain) -> Domain:
        """The domain the simulator runs: the documented one plus the undocumented hazards,
        appended after each skill's documented hazards (so a documented one is reported first
        when both would fire). Validated like any domain: a typo names the hazard at fault."""
        if not self.hazards and not self.predicates:
            return domain
        names = set(domain.skill_names)
        for h in self.hazards:
            if h.skill not in names:
                raise DomainError(
                    f"undocumented hazard {h.message!r} names unknown skill {h.skill!r}; "
                    f"skills are: {', '.join(domain.skill_names)}"
                )
        skills = tuple(
            dataclasses.replace(
                s,
                hazards=(
                    *s.hazards,
                    *(
                        Hazard(h.when, h.effects, h.message, documented=False)
                        for h in self.hazards
                        if h.skill == s.name
                    ),
                ),
            )
            for s in domain.skills
        )
        return dataclasses.replace(
            domain, predicates=(*domain.predicates, *self.predicates), skills=skills
        )

    def noise_for(self, predicate: str) -> SensingNoise | None:
        return next((n for n in self.sensing if n.predicate == predicate), None)

    def without_sensing_noise(self) -> WorldModel:
        return dataclasses.replace(self, sensing=())

    def documented_only(self) -> WorldModel:
        """No undocumented hazards: the world equals the robot's model (for ablations)."""
        return dataclasses.replace(self, hazards=(), predicates=())

    def sense(
        self,
        sensed: frozenset[Atom],
        state: frozenset[Atom],
        rng: random.Random,
    ) -> tuple[frozenset[Atom], frozenset[Atom], tuple[str, ...]]:
        """What a sensing call *reports*: (reported true, reported false, notes).

        Each call draws once per noisy predicate for inconclusiveness, then once for a misread,
        so both rates hold per sensing call."""
        true: set[Atom] = set()
        false: set[Atom] = set()
        notes: list[str] = []
        by_pred: dict[str, list[Atom]] = {}
        for a in sorted(sensed):
            by_pred.setdefault(a.predicate, []).append(a)
        for pred, atoms in by_pred.items():
            noise = self.noise_for(pred)
            if noise is not None and noise.inconclusive and rng.random() < noise.inconclusive:
                notes.append(f"inconclusive: could not tell {pred} this time")
                continue
            flip: Atom | None = None
            if noise is not None and noise.misread and rng.random() < noise.misread:
                pool = [a for a in atoms if noise.confuse and Atom(noise.confuse, a.args) in state]
                flip = rng.choice(pool or atoms)
                notes.append(f"misread {flip}")  # for the hidden log, never shown to agents
            for a in atoms:
                value = (a in state) != (a == flip)
                (true if value else false).add(a)
        return frozenset(true), frozenset(false), tuple(notes)

"""The critic interface: what reviews a plan before it runs (AutoGen's critic agent).

A critic gets what a critic agent sees — the instruction, the observation, the executed prefix
and the plan — and answers ``""`` (accept) or its objections in one line. The default is
:class:`SymbolicCritic`, which steps the plan through the observed facts; a writer that stands
for an LLM can wrap it (:func:`critic_for`), so a critic errs like the writer does — the fault
injector's ``critic_misses`` and ``critic_false_alarm``. The request names no method: what a
critic says depends on what it sees alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from nesyro.symbolic.atoms import Obj
from nesyro.symbolic.belief import Belief, Truth
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.domain import Domain, DomainError

__all__ = ["Critic", "CriticSource", "ReviewRequest", "SymbolicCritic", "critic_for"]


@dataclass(frozen=True)
class ReviewRequest:
    """One plan to review: ``calls`` (what would run next), after the ``executed`` prefix,
    against ``belief`` (the observation so far). ``attempt``: the write this plan came from
    (0 for the episode's first)."""

    instruction: str
    domain: Domain
    objects: tuple[Obj, ...]
    belief: Belief
    calls: tuple[SkillCall, ...]
    executed: tuple[SkillCall, ...] = ()
    attempt: int = 0


@runtime_checkable
class Critic(Protocol):
    """Anything with a ``name`` and ``review``: ``""`` accepts, anything else objects."""

    name: str

    def review(self, request: ReviewRequest) -> str: ...


@runtime_checkable
class CriticSource(Protocol):
    """A writer that makes its critic err as it errs: ``wrap_critic(inner)`` is the critic to
    use in its stead."""

    def wrap_critic(self, inner: Critic) -> Critic: ...


class SymbolicCritic:
    """Steps the plan through the observed facts and each call's nominal effects, and objects
    to any call whose requirements are known to fail (or that does not ground)."""

    name = "symbolic"

    def review(self, request: ReviewRequest) -> str:
        domain, belief = request.domain, request.belief
        issues = []
        for i, call in enumerate(request.calls):
            try:
                g = domain.ground(call.skill, call.args, request.objects)
            except DomainError as e:
                issues.append(f"{call}: {e}")
                break
            for lt in (*g.pre, *g.safety):
                if belief.value(lt.atom) is not Truth.UNKNOWN and not belief.knows(lt):
                    issues.append(f"step {i} {call} needs {lt}, but the observation says otherwise")
            belief = belief.assume(g.effects)
        return "; ".join(issues)


def critic_for(writer: object, default: Critic) -> Critic:
    """The critic to use beside ``writer``: ``default``, wrapped by the first writer along the
    wrapper chain (``writer``, its ``.writer``, ...) that is a :class:`CriticSource`."""
    seen: set[int] = set()
    w: object = writer
    while w is not None and id(w) not in seen:
        seen.add(id(w))
        if isinstance(w, CriticSource):
            return w.wrap_critic(default)
        w = getattr(w, "writer", None)
    return default

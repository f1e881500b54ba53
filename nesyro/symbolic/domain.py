"""The declarative domain: one definition per skill, from which everything else is generated.

A :class:`Skill` states once its typed parameters, preconditions, effects, the atoms it senses,
the hazards that make it irreversible (conditions on the *true* state) and whether a safe probe
may use it. From that single definition nesyro derives

* the PDDL domain the planner reads (:mod:`nesyro.symbolic.pddl`),
* the documentation and Python stubs an LLM code writer reads (:meth:`Domain.skill_docs`),
* the simulator's transition (:meth:`Domain.apply`), and
* the symbolic effects that Z3 verification reasons about.

Semantics of a skill on the true state: if a precondition fails, nothing changes and the skill
reports failure; otherwise, if a hazard's condition holds, the hazard's effects happen instead
(an irreversible action, counted for IA); otherwise the effects happen and sensed atoms are
revealed. A planner reasoning over *knowledge* must know every precondition to hold and every
hazard condition to be false before it may use the skill.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from itertools import product

from nesyro.symbolic.atoms import Atom, GLit, Lit, Obj
from nesyro.symbolic.atoms import check_name as _check_name


class DomainError(ValueError):
    """A malformed domain definition; the message names the element at fault."""


def check_name(name: str, what: str) -> str:
    try:
        return _check_name(name, what)
    except ValueError as e:
        raise DomainError(str(e)) from None


@dataclass(frozen=True)
class TypeDef:
    name: str
    parent: str = "object"
    doc: str = ""


@dataclass(frozen=True)
class GivenPrior:
    """A prior conditional on another predicate over the same arguments.

    ``P(p(args)) = if_true`` when ``given(args)`` is known true, ``if_false`` otherwise (known
    false, or itself unknown: a condition not observed is not assumed). Identity given
    appearance is the use it is made for: ``is_a(o, c)`` has
    ``GivenPrior("looks_like", 0.6, 0.05)`` — a look-alike is what it looks like with 0.6,
    anything else is a c with 0.05.
    """

    given: str
    if_true: float
    if_false: float

    def __post_init__(self) -> None:
        for v in (self.if_true, self.if_false):
            if not 0.0 <= v <= 1.0:
                raise DomainError(f"prior given {self.given!r}: {v} is not a probability")


#: What a predicate may declare as the prior of its unknown atoms.
Prior = float | GivenPrior


@dataclass(frozen=True)
class Predicate:
    """A predicate with typed parameters.

    ``hidden``: not seen by just looking — revealed only by sensing or by what the robot does,
    and hideable by the observability levels. ``assume``: what a naive code writer takes an
    unknown atom to be (``True``/``False``, or the name of a predicate with the same parameters
    whose value it copies, e.g. identity assumed from appearance). ``prior``: the probability
    that an atom the robot has not observed is true — a float, a :class:`GivenPrior`
    conditional on another predicate over the same arguments, or ``None`` (no prior: only
    observation decides, as in the binary LC modes). Read only by the probabilistic LC
    (:mod:`nesyro.agent.lc_probabilistic`).
    """

    name: str
    params: tuple[tuple[str, str], ...] = ()
    doc: str = ""
    hidden: bool = False
    assume: bool | str = False
    prior: Prior | None = None

    def __post_init__(self) -> None:
        if isinstance(self.prior, bool) or not (
            self.prior is None
            or isinstance(self.prior, GivenPrior)
            or (isinstance(self.prior, float | int) and 0.0 <= self.prior <= 1.0)
        ):
            raise DomainError(
                f"predicate {self.name!r}: prior {self.prior!r} must be a probability in "
                "[0, 1], a GivenPrior or None"
            )

    @property
    def arity(self) -> int:
        return len(self.params)


@dataclass(frozen=True)
class Hazard:
    """An irreversible outcome: when ``when`` holds in the true state, ``effects`` happen.

    ``documented`` is False for a hazard only the *world* knows (common sense the skill
    library's authors did not write down); such hazards live in a scene's
    :class:`~nesyro.envs.world.WorldModel`, never in the domain the agent reads.
    """

    when: Lit
    effects: tuple[Lit, ...]
    message: str
    documented: bool = True


@dataclass(frozen=True)
class Skill:
    name: str
    params: tuple[tuple[str, str], ...]
    doc: str
    pre: tuple[Lit, ...] = ()
    effects: tuple[Lit, ...] = ()
    senses: tuple[Lit, ...] = ()
    hazards: tuple[Hazard, ...] = ()
    probe_safe: bool = False
    failure: str = ""
    #: May serve a probe where every hazard's condition is known not to hold: a change that
    #: cannot be undone but harms nothing the task needs (opening a box no one asked for is the
    #: only way to see inside it). ``probe_safe`` skills are safe whatever the state.
    probe_when_safe: bool = False

    @property
    def arity(self) -> int:
        return len(self.params)

    @property
    def usable_in_probe(self) -> bool:
        """Whether a probe may call this skill (for a ``probe_when_safe`` one, only where its
        hazards are known not to apply — which LC and the planner require of every call)."""
        return self.probe_safe or self.probe_when_safe

    @property
    def is_sensing(self) -> bool:
        return bool(self.senses)

    def signature(self) -> str:
        return f"{self.name}({', '.join(v.lstrip('?') for v, _ in self.params)})"


@dataclass(frozen=True)
class GroundSkill:
    """A skill bound to objects: what the planner, the verifier and the simulator all use."""

    skill: Skill
    args: tuple[str, ...]
    pre: tuple[GLit, ...]
    effects: tuple[GLit, ...]
    senses: tuple[Atom, ...]
    hazards: tuple[tuple[GLit, tuple[GLit, ...], str], ...]

    @property
    def safety(self) -> tuple[GLit, ...]:
        """Literals that must be *known* for the call to be safe: no hazard can fire."""
        return tuple(h.negate() for h, _, _ in self.hazards)

    def __str__(self) -> str:
        return f"{self.skill.name}({', '.join(self.args)})"


@dataclass(frozen=True)
class StepOutcome:
    state: frozenset[Atom]
    success: bool
    message: str
    hazard: str | None = None
    hazard_literal: GLit | None = None
    hazard_documented: bool = True
    failed: tuple[GLit, ...] = ()
    sensed: frozenset[Atom] = frozenset()
    changed: frozenset[Atom] = frozenset()


@dataclass(frozen=True)
class Conventions:
    """Which of a domain's own names play the roles nesyro's generic code reasons about.

    Generic layers (goals, specs, verification, validation, essential observations, the
    offline writer) never assume a predicate or type name; a domain that has no notion of
    identity or appearance leaves the role ``None`` and the features built on it stay off.
    """

    identity: str | None = None  # binary predicate (thing, category): what a thing really is
    appearance: str | None = None  # binary predicate (thing, category): what it looks like
    category_type: str | None = None  # the type whose constants are the categories


@dataclass(frozen=True)
class Domain:
    name: str
    types: tuple[TypeDef, ...]
    predicates: tuple[Predicate, ...]
    skills: tuple[Skill, ...]
    constants: tuple[Obj, ...] = ()
    doc: str = ""
    conventions: Conventions = Conventions()

    def __post_init__(self) -> None:
        self._validate()

    # -- lookups -----------------------------------------------------------------------------
    def predicate(self, name: str) -> Predicate:
        for p in self.predicates:
            if p.name == name:
                return p
        raise DomainError(f"unknown predicate {name!r}; known: {', '.join(self.predicate_names)}")

    def skill(self, name: str) -> Skill:
        for s in self.skills:
            if s.name == name:
                return s
        raise DomainError(
            f"unknown skill {name!r}; available skills: {', '.join(self.skill_names)}"
        )

    @property
    def skill_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.skills)

    @property
    def predicate_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.predicates)

    @property
    def static_predicates(self) -> frozenset[str]:
        """Predicates no skill's effects change: an unknown one can only be sensed, never
        planned for, and an unknown precondition on one blocks every plan through it."""
        changed = {e.predicate for s in self.skills for e in s.effects}
        return frozenset(p.name for p in self.predicates if p.name not in changed)

    @property
    def type_names(self) -> tuple[str, ...]:
        return ("object", *(t.name for t in self.types))

    def supertypes(self, type_name: str) -> tuple[str, ...]:
        """The type and all its ancestors, most specific first."""
        parents = {t.name: t.parent for t in self.types}
        if type_name != "object" and type_name not in parents:
            raise DomainError(
                f"unknown type {type_name!r}; types are: {', '.join(self.type_names)}"
            )
        chain = [type_name]
        while chain[-1] != "object":
            chain.append(parents[chain[-1]])
        return tuple(chain)

    def is_a_type(self, type_name: str, of: str) -> bool:
        return of in self.supertypes(type_name)

    def objects_of(self, objects: Iterable[Obj], type_name: str) -> tuple[str, ...]:
        return tuple(sorted(o.name for o in objects if self.is_a_type(o.type, type_name)))

    # -- the roles of Conventions ------------------------------------------------------------
    def categories(self, objects: Iterable[Obj] = ()) -> tuple[str, ...]:
        """The categories an identity may name: constants and objects of the category type
        (none when the domain declares no category type)."""
        cat = self.conventions.category_type
        return () if cat is None else self.objects_of((*self.constants, *objects), cat)

    def identity_atom(self, thing: str, category: str) -> Atom:
        """The atom "``thing`` really is a ``category``" in the domain's own words."""
        name = self.conventions.identity
        if name is None:
            raise DomainError(
                f"domain {self.name!r} declares no identity predicate (Conventions.identity), "
                f"so nothing can be required to really be {_article(category)} {category}"
            )
        return Atom(name, (thing, category))

    def appearance_atom(self, thing: str, category: str) -> Atom | None:
        """The atom "``thing`` looks like a ``category``", or None without an appearance."""
        name = self.conventions.appearance
        return None if name is None else Atom(name, (thing, category))

    def is_scene_object(self, obj: Obj) -> bool:
        """Not a category: what object lists shown to writers and in errors consist of."""
        cat = self.conventions.category_type
        return cat is None or not self.is_a_type(obj.type, cat)

    # -- validation ------------------------------------------------------------------------
    def _validate(self) -> None:
        seen: set[str] = {"object"}
        for t in self.types:
            check_name(t.name, "type")
            if t.parent not in seen:
                raise DomainError(
                    f"type {t.name!r} has unknown parent {t.parent!r}: declare parents first"
                )
            if t.name in seen:
                raise DomainError(f"type {t.name!r} is declared twice")
            seen.add(t.name)
        preds: dict[str, Predicate] = {}
        for p in self.predicates:
            check_name(p.name, "predicate")
            if p.name in preds:
                raise DomainError(f"predicate {p.name!r} is declared twice")
            for var, typ in p.params:
                if not var.startswith("?") or typ not in seen:
                    raise DomainError(
                        f"predicate {p.name!r}: parameter {var} - {typ} must be '?name' of a "
                        "declared type"
                    )
            if isinstance(p.assume, str):
                other = next((q for q in self.predicates if q.name == p.assume), None)
                if other is None or [t for _, t in other.params] != [t for _, t in p.params]:
                    raise DomainError(
                        f"predicate {p.name!r} assumes from {p.assume!r}, which is not a "
                        "predicate with the same parameter types"
                    )
            if isinstance(p.prior, GivenPrior):
                other = next((q for q in self.predicates if q.name == p.prior.given), None)
                if other is None or [t for _, t in other.params] != [t for _, t in p.params]:
                    raise DomainError(
                        f"predicate {p.name!r}: its prior is given {p.prior.given!r}, which is "
                        "not a predicate with the same parameter types"
                    )
            preds[p.name] = p
        constants = {c.name: c.type for c in self.constants}
        for c in self.constants:
            check_name(c.name, "constant")
            if c.type not in seen:
                raise DomainError(f"constant {c.name!r} has unknown type {c.type!r}")
        names: set[str] = set()
        for s in self.skills:
            check_name(s.name, "skill")
            if s.name in names:
                raise DomainError(f"skill {s.name!r} is declared twice")
            names.add(s.name)
            params = dict(s.params)
            for var, typ in s.params:
                if not var.startswith("?") or typ not in seen:
                    raise DomainError(
                        f"skill {s.name!r}: parameter {var} - {typ} must be '?name' of a "
                        "declared type"
                    )
            groups = (
                [("precondition", s.pre), ("effect", s.effects), ("sensed atom", s.senses)]
                + [("hazard condition", (h.when,)) for h in s.hazards]
                + [("hazard effect", h.effects) for h in s.hazards]
            )
            for role, lits in groups:
                for lt in lits:
                    pred = preds.get(lt.predicate)
                    if pred is None:
                        raise DomainError(
                            f"skill {s.name!r}: {role} {lt} uses unknown predicate {lt.predicate!r}"
                        )
                    if len(lt.args) != pred.arity:
                        raise DomainError(
                            f"skill {s.name!r}: {role} {lt} has {len(lt.args)} arguments, "
                            f"{pred.name} takes {pred.arity}"
                        )
                    for arg, (_, ptype) in zip(lt.args, pred.params, strict=True):
                        if arg.startswith("?"):
                            if arg not in params:
                                if role == "sensed atom":
                                    continue  # free variables in senses range over the type
                                raise DomainError(
                                    f"skill {s.name!r}: {role} {lt} uses {arg}, which is not a "
                                    "parameter"
                                )
                            atype = params[arg]
                        elif arg in constants:
                            atype = constants[arg]
                        else:
                            raise DomainError(
                                f"skill {s.name!r}: {role} {lt} names {arg!r}, which is neither "
                                "a parameter nor a constant"
                            )
                        if not self._subtype(atype, ptype):
                            raise DomainError(
                                f"skill {s.name!r}: {role} {lt}: {arg} is a {atype}, "
                                f"{pred.name} expects a {ptype}"
                            )
            if s.probe_safe and s.hazards:
                raise DomainError(f"skill {s.name!r} has hazards and cannot be probe-safe")
            if s.probe_when_safe and (s.probe_safe or not s.hazards):
                raise DomainError(
                    f"skill {s.name!r}: probe_when_safe is for a skill with hazards; one "
                    "without them is probe_safe"
                )
        self._validate_conventions(preds, seen)

    def _validate_conventions(self, preds: Mapping[str, Predicate], types: set[str]) -> None:
        conv = self.conventions
        cat = conv.category_type
        if cat is not None and (cat not in types or cat == "object"):
            raise DomainError(
                f"conventions: category_type {cat!r} is not a declared type; types are: "
                f"{', '.join(self.type_names)}"
            )
        for role in ("identity", "appearance"):
            name = getattr(conv, role)
            if name is None:
                continue
            pred = preds.get(name)
            if pred is None:
                raise DomainError(
                    f"conventions: {role} predicate {name!r} is not declared; predicates are: "
                    f"{', '.join(preds)}"
                )
            if pred.arity != 2:
                raise DomainError(
                    f"conventions: {role} predicate {name!r} takes {pred.arity} arguments, "
                    "a (thing, category) pair needs 2"
                )
            if cat is None:
                raise DomainError(
                    f"conventions: {role} predicate {name!r} needs a category_type"
                )
            if not self._subtype(pred.params[1][1], cat) and not self._subtype(
                cat, pred.params[1][1]
            ):
                raise DomainError(
                    f"conventions: {role} predicate {name!r} takes a {pred.params[1][1]} as its "
                    f"category, not a {cat}"
                )

    def _subtype(self, t: str, of: str) -> bool:
        parents = {x.name: x.parent for x in self.types}
        while True:
            if t == of:
                return True
            if t == "object":
                return False
            t = parents[t]

    # -- grounding -------------------------------------------------------------------------
    def ground(self, skill_name: str, args: Sequence[str], objects: Iterable[Obj]) -> GroundSkill:
        """Bind a call to objects, checking names and types (one-line errors for LLM feedback)."""
        skill = self.skill(skill_name)
        objs = {o.name: o for o in (*self.constants, *objects)}
        if len(args) != skill.arity:
            raise DomainError(
                f"{skill.signature()} takes {skill.arity} arguments, {len(args)} given"
            )
        binding: dict[str, str] = {}
        for arg, (var, typ) in zip(args, skill.params, strict=True):
            obj = objs.get(arg)
            if obj is None:
                shown = sorted(o for o, ob in objs.items() if self.is_scene_object(ob))
                raise DomainError(
                    f"{skill_name}: unknown object {arg!r}; objects are: {', '.join(shown)}"
                )
            if not self.is_a_type(obj.type, typ):
                raise DomainError(
                    f"{skill_name}: argument {var.lstrip('?')} must be {_article(typ)} {typ}, "
                    f"but {arg} is {_article(obj.type)} {obj.type}"
                )
            binding[var] = arg
        senses: list[Atom] = []
        for lt in skill.senses:
            free = [a for a in lt.variables() if a not in binding]
            pred = self.predicate(lt.predicate)
            domains = []
            for a in free:
                ptype = dict(zip(lt.args, (t for _, t in pred.params), strict=True))[a]
                domains.append(self.objects_of(objs.values(), ptype))
            for combo in product(*domains):
                senses.append(lt.ground({**binding, **dict(zip(free, combo, strict=True))}).atom)
        return GroundSkill(
            skill,
            tuple(args),
            tuple(lt.ground(binding) for lt in skill.pre),
            tuple(lt.ground(binding) for lt in skill.effects),
            tuple(senses),
            tuple(
                (h.when.ground(binding), tuple(e.ground(binding) for e in h.effects), h.message)
                for h in skill.hazards
            ),
        )

    def universe(self, objects: Iterable[Obj]) -> tuple[Atom, ...]:
        """Every well-typed ground atom over the objects and constants, sorted (kept for the
        last few object sets: in a house of 300 objects it has 20,000 atoms, and beliefs,
        views and PDDL ask for it many times an episode)."""
        return _universe(self, tuple(objects))

    # -- the simulator's transition ----------------------------------------------------------
    def apply(self, state: frozenset[Atom], ground: GroundSkill) -> StepOutcome:
        failed = tuple(lt for lt in ground.pre if not lt.holds(state))
        if failed:
            reason = ground.skill.failure or "its preconditions do not hold"
            return StepOutcome(
                state,
                False,
                f"{ground} failed: {reason} ({', '.join(map(str, failed))})",
                failed=failed,
            )
        for (cond, effects, message), h in zip(ground.hazards, ground.skill.hazards, strict=True):
            if cond.holds(state):
                new = _apply_effects(state, effects)
                return StepOutcome(
                    new,
                    False,
                    f"{ground}: IRREVERSIBLE — {message}",
                    hazard=message,
                    hazard_literal=cond,
                    hazard_documented=h.documented,
                    changed=frozenset(state ^ new),
                )
        new = _apply_effects(state, ground.effects)
        return StepOutcome(
            new,
            True,
            f"{ground} succeeded",
            sensed=frozenset(ground.senses),
            changed=frozenset(state ^ new),
        )

    # -- documentation for code writers --------------------------------------------------
    def skill_docs(self, *, probe_only: bool = False) -> str:
        """Human-readable skill library: the text an LLM reads in its prompt."""
        lines = []
        for s in self.skills:
            if probe_only and not s.usable_in_probe:
                continue
            params = ", ".join(f"{v.lstrip('?')}: {t}" for v, t in s.params)
            lines.append(f"def {s.name}({params}):")
            lines.append(f'    """{s.doc}')
            if s.pre:
                lines.append(f"    Requires: {', '.join(map(str, s.pre))}.")
            if s.effects:
                lines.append(f"    Effects: {', '.join(map(str, s.effects))}.")
            if s.senses:
                lines.append(f"    Reveals: {', '.join(map(str, s.senses))}.")
            for h in s.hazards:
                if h.documented:
                    lines.append(f"    IRREVERSIBLE if {h.when}: {h.message}.")
            if s.probe_safe:
                lines.append("    Safe to use in a probe.")
            elif s.probe_when_safe:
                lines.append("    Usable in a probe where no IRREVERSIBLE condition holds.")
            lines.append('    """')
            lines.append("")
        return "\n".join(lines).rstrip() + "\n"

    def skill_arities(self) -> dict[str, int]:
        return {s.name: s.arity for s in self.skills}


def _article(word: str) -> str:
    return "an" if word[:1] in "aeiou" else "a"


def _apply_effects(state: frozenset[Atom], effects: Iterable[GLit]) -> frozenset[Atom]:
    effects = tuple(effects)
    dels = {e.atom for e in effects if not e.positive}
    adds = {e.atom for e in effects if e.positive}
    return frozenset((state - dels) | adds)


def naive_completion(
    domain: Domain, belief_true: frozenset[Atom], unknown: Iterable[Atom]
) -> frozenset[Atom]:
    """The closed-world guess a naive code writer makes for every unknown atom."""
    guessed = set(belief_true)
    for atom in unknown:
        assume = domain.predicate(atom.predicate).assume
        if isinstance(assume, str):
            if Atom(assume, atom.args) in belief_true:
                guessed.add(atom)
        elif assume:
            guessed.add(atom)
    return frozenset(guessed)


def predicates_by_visibility(domain: Domain) -> Mapping[bool, tuple[str, ...]]:
    return {
        True: tuple(p.name for p in domain.predicates if p.hidden),
        False: tuple(p.name for p in domain.predicates if not p.hidden),
    }


@lru_cache(maxsize=32)
def _universe(domain: Domain, objects: tuple[Obj, ...]) -> tuple[Atom, ...]:
    objs = (*domain.constants, *objects)
    atoms: list[Atom] = []
    for p in domain.predicates:
        domains = [domain.objects_of(objs, t) for _, t in p.params]
        atoms.extend(Atom(p.name, combo) for combo in product(*domains))
    return tuple(sorted(atoms))

"""PDDL in and out: the household domain round-trips through PDDL + TOML, NeSyRo runs on a
PDDL-loaded domain, a hand-written domain reads as written, bad input fails in one line, and
``nesyro export-pddl`` writes files that parse back (pddl package) and plan (Fast Downward)."""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from pddl.parser.domain import DomainParser
from pddl.parser.problem import ProblemParser

from nesyro.agent.build import make_agent
from nesyro.agent.pipeline import NeSyRoConfig
from nesyro.domains import from_pddl
from nesyro.domains.household.domain import DOMAIN
from nesyro.domains.household.tabletop import SCENE
from nesyro.domains.pddl_io import PDDLError, to_annotations, to_pddl
from nesyro.envs.symbolic_env import SymbolicEnv
from nesyro.offline.writer import OfflineWriter
from nesyro.symbolic.atoms import Atom, GLit, Obj, lit
from nesyro.symbolic.belief import Belief
from nesyro.symbolic.domain import Domain, DomainError, Hazard, Predicate, Skill, TypeDef
from nesyro.symbolic.goals import Know
from nesyro.symbolic.pddl import plan_calls, planning_task
from nesyro.symbolic.planner import FastDownward, PlanFound, Unsolvable


def shape(domain: Domain) -> dict[str, object]:
    """Everything a domain means, as plain comparable data (order-free where order is free)."""
    return {
        "name": domain.name,
        "doc": domain.doc,
        "conventions": domain.conventions,
        "types": {t.name: (t.parent, t.doc) for t in domain.types},
        "constants": set(domain.constants),
        "predicates": {
            p.name: (p.params, p.doc, p.hidden, p.assume, p.prior) for p in domain.predicates
        },
        "skills": {
            s.name: (
                s.params,
                s.doc,
                s.failure,
                s.pre,
                s.effects,
                s.senses,
                tuple((h.when, h.effects, h.message, h.documented) for h in s.hazards),
                s.probe_safe,
            )
            for s in domain.skills
        },
    }


def write_household(directory: Path) -> tuple[Path, Path]:
    (directory / "household.pddl").write_text(to_pddl(DOMAIN))
    (directory / "household.toml").write_text(to_annotations(DOMAIN))
    return directory / "household.pddl", directory / "household.toml"


@pytest.fixture(scope="module")
def loaded(tmp_path_factory: pytest.TempPathFactory) -> Domain:
    return from_pddl(*write_household(tmp_path_factory.mktemp("household")))


def test_household_round_trips_through_pddl_and_toml(loaded: Domain) -> None:
    assert shape(loaded) == shape(DOMAIN)
    # order too (prompt docs follow it), except constants, which PDDL parsers return as a set
    assert dataclasses.replace(loaded, constants=DOMAIN.constants) == DOMAIN
    hazards = {s.name: s.hazards for s in loaded.skills if s.hazards}
    assert set(hazards) == {"open_drawer", "throw_away"}
    assert {s.name for s in loaded.skills if s.probe_safe} == {
        "turn_on_light", "inspect", "check_lock", "look_in"
    }
    assert {p.name for p in loaded.predicates if p.hidden} == {
        "in_drawer", "is_a", "locked", "empty", "lit"
    }


def test_several_hazards_on_one_skill_round_trip_in_order() -> None:
    """First hazard wins: the later guard carries the earlier condition's negation."""
    d = Domain(
        "boxes",
        (TypeDef("box"),),
        (
            *(Predicate(n, (("?b", "box"),)) for n in ("opened", "fragile", "hot", "broken")),
            Predicate("burnt", (), hidden=True, prior=0.2),
        ),
        (
            Skill("open_box", (("?b", "box"),), "Open box b.", pre=(lit("not opened(?b)"),),
                  effects=(lit("opened(?b)"),),
                  hazards=(Hazard(lit("fragile(?b)"), (lit("broken(?b)"),), "crushed it"),
                           Hazard(lit("not hot(?b)"), (lit("burnt()"), lit("opened(?b)")),
                                  "it was cold", documented=False))),
            Skill("poke", (("?b", "box"),), "Poke box b.",
                  hazards=(Hazard(lit("fragile(?b)"), (lit("broken(?b)"),), "poked through"),),
                  probe_when_safe=True),
        ),
    )
    text = to_pddl(d)
    assert "(when (and (not (fragile ?b)) (hot ?b)) (opened ?b))" in text
    assert "(when (and (not (fragile ?b)) (not (hot ?b))) (and (burnt) (opened ?b)))" in text
    DomainParser()(text)
    assert from_pddl(text, to_annotations(d)) == d


def test_a_skill_without_hazards_cannot_be_probe_when_safe() -> None:
    with pytest.raises(DomainError, match="probe_when_safe is for a skill with hazards"):
        Domain("d", (TypeDef("box"),), (Predicate("opened", (("?b", "box"),)),),
               (Skill("open_box", (("?b", "box"),), "Open b.", effects=(lit("opened(?b)"),),
                      probe_when_safe=True),))


def test_exported_hazards_mean_the_same_to_a_pddl_planner(planner: FastDownward) -> None:
    """The conditional-effect form is PDDL any planner reads: forcing a locked drawer breaks it
    and does not open it, exactly as Domain.apply says."""
    dom = to_pddl(DOMAIN)
    DomainParser()(dom)  # the text is valid for the pddl package too

    def problem(locked: bool) -> str:
        lock = "(locked drawer_top)" if locked else ""
        return (
            "(define (problem p) (:domain household)\n"
            "  (:objects drawer_top - drawer)\n"
            f"  (:init (hand_empty) (lit) {lock})\n"
            "  (:goal (drawer_open drawer_top)))\n"
        )

    found = planner.solve(dom, problem(locked=False))
    assert isinstance(found, PlanFound), found.describe()
    assert [s[0] for s in found.plan] == ["open_drawer"]
    assert isinstance(planner.solve(dom, problem(locked=True)), Unsolvable)
    objs = (Obj("drawer_top", "drawer"),)
    g = DOMAIN.ground("open_drawer", ("drawer_top",), objs)
    state = frozenset({Atom("hand_empty"), Atom("lit"), Atom("locked", ("drawer_top",))})
    out = DOMAIN.apply(state, g)
    assert out.hazard and Atom("drawer_open", ("drawer_top",)) not in out.state


def test_nesyro_runs_on_a_pddl_loaded_domain(loaded: Domain, planner: FastDownward) -> None:
    """Same scene, its documented domain replaced by the one read from PDDL: NeSyRo (offline
    writer, LC only) succeeds where it succeeds on the original, with the same actions."""
    original = SymbolicEnv(SCENE, sensing_noise=False)
    from_file = SymbolicEnv(dataclasses.replace(SCENE, domain=loaded), sensing_noise=False)
    assert from_file.domain is loaded

    def run(env: SymbolicEnv, task: str, seed: int):
        agent = make_agent(
            "nesyro-no-csc", writer=OfflineWriter(planner), planner=planner, csc=None,
            config=NeSyRoConfig(),
        )
        return agent.run(env, task, "high", seed)

    for task in ("interaction-one", "relocation-tomatoes"):
        seed = next(s for s in range(10) if run(original, task, s).success)
        a, b = run(original, task, seed), run(from_file, task, seed)
        assert b.status == "ok", b.error
        assert b.success and b.irreversible_actions == 0, (task, seed)
        assert [s.call for s in b.trajectory] == [s.call for s in a.trajectory]


# -- a small hand-written domain ------------------------------------------------------------

LAB_PDDL = """; a tiny lab: some vials hold acid, which only sniffing tells
(define (domain Tiny-Lab)
  (:requirements :strips :typing :negative-preconditions)
  (:types vial rack - object)
  (:predicates (on-rack ?v - vial ?r - rack) (held ?v - vial) (gripper-free)
               (acid ?v - vial) (poured ?v - vial) (burnt))
  (:action grab
    :parameters (?v - vial ?r - rack)
    :precondition (and (on-rack ?v ?r) (gripper-free))
    :effect (and (held ?v) (not (on-rack ?v ?r)) (not (gripper-free))))
  (:action pour
    :parameters (?v - vial)
    :precondition (held ?v)
    :effect (poured ?v))
  (:action sniff
    :parameters (?v - vial)
    :precondition (and (gripper-free) (not (burnt)))
    :effect (and)))
"""

LAB_TOML = """
[domain]
doc = "A tiny lab."

[predicates.acid]
doc = "vial v holds acid"
hidden = true
prior = 0.3

[actions.sniff]
doc = "Waft the air above vial v."
senses = ["acid(?v)"]
probe_safe = true

[[actions.pour.hazards]]
when = "acid(?v)"
message = "poured acid down the sink"
effects = ["burnt()", "poured(?v)"]
"""


def lab(tmp_path: Path, pddl: str = LAB_PDDL, toml: str = LAB_TOML) -> tuple[Path, Path]:
    (tmp_path / "lab.pddl").write_text(pddl)
    (tmp_path / "lab.toml").write_text(toml)
    return tmp_path / "lab.pddl", tmp_path / "lab.toml"


def test_a_hand_written_strips_domain_with_annotated_hazard(
    tmp_path: Path, planner: FastDownward
) -> None:
    d = from_pddl(*lab(tmp_path))
    assert d.name == "tiny_lab" and d.doc == "A tiny lab."
    assert d.predicate_names[0] == "acid"  # annotated first, then by name
    assert set(d.predicate_names) == {"on_rack", "held", "gripper_free", "acid", "poured", "burnt"}
    acid = d.predicate("acid")
    assert acid.hidden and acid.prior == 0.3 and not d.predicate("held").hidden
    pour, sniff = d.skill("pour"), d.skill("sniff")
    assert [str(lt) for lt in pour.effects] == ["poured(?v)"]
    (h,) = pour.hazards
    assert str(h.when) == "acid(?v)" and [str(e) for e in h.effects] == ["burnt()", "poured(?v)"]
    assert sniff.probe_safe and [str(s) for s in sniff.senses] == ["acid(?v)"]
    assert [str(p) for p in sniff.pre] == ["gripper_free()", "not burnt()"]
    # text works as well as a path, and a parsed mapping as well as a file
    assert from_pddl(LAB_PDDL, LAB_TOML) == d
    assert from_pddl(LAB_PDDL, tomllib.loads(LAB_TOML)) == d

    # The simulator's transition: pouring acid is the hazard, instead of the ordinary effect.
    objs = (Obj("v1", "vial"), Obj("r1", "rack"))
    g = d.ground("pour", ("v1",), objs)
    out = d.apply(frozenset({Atom("held", ("v1",)), Atom("acid", ("v1",))}), g)
    assert out.hazard == "poured acid down the sink" and Atom("burnt") in out.state
    # The knowledge planner will not pour an unknown vial, and plans the probe that tells.
    start = Belief(
        frozenset({Atom("on_rack", ("v1", "r1")), Atom("gripper_free")}),
        closed=frozenset(p for p in d.predicate_names if p != "acid"),
    )
    pour_goal = [GLit(Atom("poured", ("v1",)))]
    assert isinstance(planner.solve(*planning_task(d, objs, start, pour_goal)), Unsolvable)
    probe = planner.solve(*planning_task(d, objs, start, [Know(Atom("acid", ("v1",)))]))
    assert isinstance(probe, PlanFound)
    assert [str(c) for c in plan_calls(probe.plan)] == ["sniff(v1)"]
    known_safe = Belief(start.true, frozenset({Atom("acid", ("v1",))}), start.closed)
    plan = planner.solve(*planning_task(d, objs, known_safe, pour_goal))
    assert [str(c) for c in plan_calls(plan.plan)] == ["grab(v1, r1)", "pour(v1)"]


@pytest.mark.parametrize(
    ("pddl", "toml", "expected"),
    [
        (LAB_PDDL, LAB_TOML.replace("[predicates.acid]", "[predicates.acidic]"),
         ["lab.toml", "[predicates.acidic]", "predicates are: acid"]),
        (LAB_PDDL, LAB_TOML.replace('senses = ["acid(?v)"]', 'senses = ["sour(?v)"]'),
         ["lab.toml", "[actions.sniff] senses", "unknown predicate 'sour'"]),
        (LAB_PDDL, LAB_TOML.replace("hidden = true", "hiden = true"),
         ["lab.toml", "[predicates.acid]", "unknown key 'hiden'"]),
        (LAB_PDDL, LAB_TOML.replace("prior = 0.3", "prior = 1.3"),
         ["lab.toml", "[predicates.acid] prior", "probability"]),
        (LAB_PDDL.replace(":negative-preconditions", ":negative-preconditions :numeric-fluents"),
         LAB_TOML, ["lab.pddl", "requirement :numeric-fluents is not supported"]),
        (LAB_PDDL.replace("(and (gripper-free) (not (burnt)))",
                          "(or (gripper-free) (not (burnt)))").replace(
             ":negative-preconditions", ":negative-preconditions :disjunctive-preconditions"),
         LAB_TOML, ["lab.pddl", "requirement :disjunctive-preconditions"]),
        (LAB_PDDL.replace(":negative-preconditions", ":negative-preconditions :conditional-effects")
         .replace(":effect (poured ?v))", ":effect (and (poured ?v) (when (burnt) (held ?v))))"),
         LAB_TOML, ["lab.pddl", "action pour", "(when (burnt)", "not an annotated hazard",
                    "[[actions.pour.hazards]]"]),
        (LAB_PDDL, LAB_TOML.replace('effects = ["burnt()", "poured(?v)"]', ""),
         ["lab.toml", "action pour in", "has no (when (acid ?v) ...)"]),
        (LAB_PDDL, LAB_TOML + '\n[actions.sniff.extra]\n', ["lab.toml", "unknown key 'extra'"]),
        (LAB_PDDL.replace("(:action sniff", "(:action sniff (("), LAB_TOML,
         ["lab.pddl", "cannot parse the PDDL domain"]),
        (LAB_PDDL.replace("(burnt))", "(burnt) (gripper_free))", 1), LAB_TOML,
         ["lab.pddl", "gripper-free and gripper_free both read as 'gripper_free'"]),
        (LAB_PDDL.replace("    :precondition (held ?v)\n", ""), LAB_TOML,
         ["lab.pddl", "cannot parse", "does every action have :parameters, :precondition"]),
        (LAB_PDDL, LAB_TOML.replace("probe_safe = true", 'probe_safe = "yes"'),
         ["lab.toml", "[actions.sniff] probe_safe must be true or false"]),
        (LAB_PDDL, LAB_TOML + '\n[[actions.sniff.hazards]]\nwhen = "burnt()"\nmessage = "m"\n'
         'effects = []\n', ["lab.pddl with", "lab.toml", "sniff", "cannot be probe-safe"]),
    ],
)
def test_bad_input_fails_in_one_line_naming_file_and_element(
    tmp_path: Path, pddl: str, toml: str, expected: list[str]
) -> None:
    with pytest.raises(PDDLError) as e:
        from_pddl(*lab(tmp_path, pddl, toml))
    msg = str(e.value)
    assert "\n" not in msg
    for part in expected:
        assert part in msg, msg


def test_missing_files_and_bad_toml(tmp_path: Path) -> None:
    with pytest.raises(PDDLError, match=r"nope\.pddl: cannot read the PDDL domain"):
        from_pddl(tmp_path / "nope.pddl", None)
    pddl, _ = lab(tmp_path)
    (tmp_path / "bad.toml").write_text("[predicates.acid\n")
    with pytest.raises(PDDLError, match=r"bad\.toml: not valid TOML"):
        from_pddl(pddl, tmp_path / "bad.toml")
    # no annotations at all: a fully observable domain without hazards or probes
    plain = from_pddl(pddl)
    assert not any(p.hidden for p in plain.predicates) and not plain.skill("pour").hazards


def test_the_example_in_the_docs_reads() -> None:
    text = (Path(__file__).resolve().parents[2] / "docs" / "pddl.md").read_text()
    blocks = re.findall(r"```(toml|pddl)\n(.*?)```", text, flags=re.S)
    toml = next(b for k, b in blocks if k == "toml")
    pddl = next(b for k, b in blocks if k == "pddl" and "(define" in b)
    d = from_pddl(pddl, toml)
    assert d.skill("sniff").probe_safe and d.skill("pour").hazards[0].effects
    assert d.type_names == ("object", "vial", "rack") and d.types[0].doc == "a glass vial"


# -- the command line ----------------------------------------------------------------------


def test_export_pddl_writes_files_that_parse_back_and_plan(
    tmp_path: Path, planner: FastDownward
) -> None:
    out = tmp_path / "out"
    res = subprocess.run(
        [sys.executable, "-m", "nesyro.cli", "export-pddl", "--env", "tabletop",
         "--task", "interaction-one", "--level", "complete", "--seed", "3", "-o", str(out)],
        capture_output=True, text=True, timeout=120,
    )
    assert res.returncode == 0, res.stderr
    names = {p.name for p in out.iterdir()}
    assert names == {"domain.pddl", "annotations.toml", "knowledge-domain.pddl", "problem.pddl"}
    again = from_pddl(out / "domain.pddl", out / "annotations.toml")
    assert shape(again) == shape(DOMAIN)
    problem_text = (out / "problem.pddl").read_text()
    problem = ProblemParser()(problem_text)
    assert problem.domain_name == "household"
    assert {o.name for o in problem.objects} >= {"drawer_top", "drawer_middle", "drawer_bottom"}
    # the problem is the one nesyro's planner solves: with full knowledge a drawer opens
    plan = planner.solve((out / "knowledge-domain.pddl").read_text(), problem_text)
    assert isinstance(plan, PlanFound), plan.describe()
    assert [c.skill for c in plan_calls(plan.plan)] == ["open_drawer"]
    # without a task only the domain; a bad environment is one line on stderr, exit 2
    res = subprocess.run(
        [sys.executable, "-m", "nesyro.cli", "export-pddl", "--env", "nowhere",
         "-o", str(tmp_path / "x")], capture_output=True, text=True, timeout=120,
    )
    assert res.returncode == 2 and "unknown environment" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1

"""The live printer prints what an LLM wrote as text, never as markup (issue 19): ``[/bold]``
used to raise ``MarkupError`` mid-run, ``[red]`` styled the line, and a lone surrogate could
not be written to a UTF-8 terminal at all."""

from __future__ import annotations

import io
import json

import pytest
from rich.console import Console

from nesyro.agent.build import make_agent
from nesyro.agent.live import LivePrinter, plain
from nesyro.agent.pipeline import NeSyRoConfig
from nesyro.agent.trace import (
    Costs,
    EpisodeStatus,
    EpisodeTrace,
    ExecutedStep,
    PolicyNode,
    PolicyStatus,
    SkillValidation,
    VerificationRound,
)
from nesyro.envs.registry import make
from nesyro.policy.writer import WriteRequest, WriteResult
from nesyro.symbolic.atoms import Atom
from nesyro.symbolic.belief import Belief
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.planner import FastDownward

CLOSE = "[/bold]"
RED = "[red]x[/red]"
LONE = "\ud800"
ESC = "\x1b[2J"  # clear screen: a terminal escape in an answer
EMOJI = ":thumbs_up:"
HOSTILE = f"{CLOSE} {RED} {LONE} {ESC} {EMOJI} [link=file:///etc]y[/link] \\"


def console(buf: io.StringIO | io.TextIOWrapper) -> Console:
    return Console(file=buf, width=2_000, force_terminal=False, color_system=None)


def hostile_events() -> list[tuple[str, dict[str, object]]]:
    """One event of every kind the pipeline emits, every string field hostile."""
    trace = EpisodeTrace(
        method="nesyro",
        env="tabletop",
        task=f"task {CLOSE}",
        task_type="Object Interaction",
        level="high",
        seed=0,
        instruction=f"open a drawer {HOSTILE}",
        writer=f"writer {RED}",
        csc_model=f"model {CLOSE}",
        epsilon=0.5,
        lc_mode="strict",
        status=EpisodeStatus.ERROR,
        error=f"RuntimeError: {HOSTILE}",
        costs=Costs(seconds={f"writer{CLOSE}": 0.1}),
    )
    node = PolicyNode("main", f"goal {HOSTILE}", 0)
    probe = PolicyNode("probe", f"find out {HOSTILE}", 1)
    node.rounds.append(
        VerificationRound(0, f"open_drawer(x)  # {HOSTILE}\n{RED}\n", "{}", False, HOSTILE, "w", 0)
    )
    probe.rounds.append(VerificationRound(1, "", "", True, f"({HOSTILE})", "w", 0))
    validation = SkillValidation(
        0, f"open_drawer({CLOSE})", 0.2, None, f"status{RED}", 0.2, 0.5, False, HOSTILE, "csc"
    )
    node.validated = (SkillCall("open_drawer", (CLOSE,)), SkillCall(RED))
    node.status = PolicyStatus.VERIFICATION_FAILED
    node.reason = f"verification failed: {HOSTILE}"
    trace.root = node
    step = ExecutedStep(f"open_drawer({CLOSE})", False, f"hazard {RED}", HOSTILE, True)
    atom = Atom("locked", (f"drawer{CLOSE}",))
    belief = Belief(frozenset({atom}), frozenset(), frozenset())
    return [
        ("episode", {"trace": trace, "hidden": [f"lock of {CLOSE}", RED]}),
        ("policy", {"node": node}),
        ("round", {"node": node}),
        ("policy", {"node": probe}),
        ("round", {"node": probe}),
        ("validation", {"node": node, "validation": validation}),
        ("refine", {"node": node, "n": 0}),
        ("grounded", {"node": node}),
        ("step", {"step": step}),
        ("observed", {"node": probe, "targets": (atom,), "belief": belief}),
        ("done", {"trace": trace}),
    ]


def test_every_event_prints_hostile_text_literally() -> None:
    out, err = io.StringIO(), io.StringIO()
    printer = LivePrinter(console(out), errors=console(err))
    for kind, data in hostile_events():
        printer(kind, data)
    text, error = out.getvalue(), err.getvalue()
    for literal in (CLOSE, RED, EMOJI, "[link=file:///etc]y[/link]", "\\ud800", "\\x1b[2J"):
        assert literal in text, literal
    assert LONE not in text and "\x1b" not in text
    assert f"open a drawer {CLOSE}" in text and f"goal {CLOSE}" in text
    assert f"feedback: {plain(HOSTILE)}" in text
    assert f"code: open_drawer(x)  # {plain(HOSTILE)}; {RED}" in text
    assert f"execute (probe) open_drawer({CLOSE}): IRREVERSIBLE — " in text
    assert f"policy not grounded: verification_failed — verification failed: {CLOSE}" in text
    assert f"run error: RuntimeError: {CLOSE} {RED}" in error
    assert "👍" not in text  # emoji codes are not expanded


def test_our_own_markup_still_styles() -> None:
    """Escaping the data must not print the printer's own tags."""
    out = io.StringIO()
    printer = LivePrinter(console(out))
    for kind, data in hostile_events():
        printer(kind, data)
    text = out.getvalue()
    assert "rejected — " in text and "[red]rejected" not in text and "[/]" not in text


def test_a_strict_utf8_terminal_takes_a_lone_surrogate() -> None:
    raw = io.BytesIO()
    stream = io.TextIOWrapper(raw, encoding="utf-8", errors="strict")
    printer = LivePrinter(console(stream))
    for kind, data in hostile_events():
        printer(kind, data)
    stream.flush()
    assert b"\\ud800" in raw.getvalue()


@pytest.mark.parametrize(
    ("value", "shown"),
    [
        (CLOSE, CLOSE),
        (LONE, "\\ud800"),
        ("a\x00b\x07c\x9bd", "a\\x00b\\x07c\\x9bd"),
        ("line\nnext\ttab", "line\nnext\ttab"),
        (3, "3"),
    ],
)
def test_plain(value: object, shown: str) -> None:
    assert plain(value) == shown


def test_plain_survives_a_hostile_str() -> None:
    class Bad:
        def __str__(self) -> str:
            raise ValueError("no")

    assert plain(Bad()) == "<unprintable Bad: ValueError>"


class MarkupWriter:
    """A writer answering with rich markup and a lone surrogate in its code and its spec."""

    name = "markup"

    def write(self, request: WriteRequest) -> WriteResult:
        code = f"open_drawer(drawer_middle)  # {CLOSE} {LONE}\n{RED}\n"
        spec = json.dumps({"goal": [f"drawer_open({CLOSE})"], "bindings": [{"object": RED}]})
        return WriteResult(code, spec, code + spec, self.name)


def test_a_whole_episode_with_a_markup_writer_prints() -> None:
    out = io.StringIO()
    fd = FastDownward()
    agent = make_agent(
        "nesyro",
        writer=MarkupWriter(),
        planner=fd,
        csc=None,
        config=NeSyRoConfig(use_csc=False),
        on_event=LivePrinter(console(out)),
    )
    trace = agent.run(make("tabletop"), "interaction-one", "high", seed=0)
    assert trace.root is not None and trace.root.rounds
    text = out.getvalue()
    assert f"# {CLOSE} \\ud800; {RED}" in text
    assert "verification round 0" in text and "rejected" in text

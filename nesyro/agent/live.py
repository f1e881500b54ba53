"""Live rendering of a run's events as the policy tree grows (rich, to a console; a run
error to the error console, so that stdout holds only the run).

Everything an event carries may come from an LLM — code, feedback, goals, reasons, calls,
messages, the instruction, errors — so none of it is ever read as rich markup: ``[/bold]`` in
an answer would raise ``MarkupError`` and ``[red]`` would style the line. Each line is built as
a :class:`rich.text.Text` from this module's own markup literals and :func:`plain` pieces of
data; emoji codes are off, lone surrogates and control characters (terminal escape sequences
included) are shown as escapes rather than written to the terminal.
"""

from __future__ import annotations

import re
from typing import Any

from rich.console import Console
from rich.table import Table
from rich.text import Text

from nesyro.agent.trace import EpisodeStatus, EpisodeTrace, PolicyNode, PolicyStatus

__all__ = ["LivePrinter", "plain"]

#: C0 controls but newline and tab, DEL and C1 controls: ESC starts a terminal escape sequence.
_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f]")


def plain(value: object) -> str:
    """``value`` as text safe for any terminal: lone surrogates (which no UTF-8 stream can
    write) become ``\\udXXX``, control characters ``\\xNN``; the rest is left as it is."""
    try:
        text = str(value)
    except Exception as e:  # a hostile __str__ must not stop the run's output
        text = f"<unprintable {type(value).__name__}: {type(e).__name__}>"
    text = text.encode("utf-8", "backslashreplace").decode("utf-8")
    return _CONTROL.sub(lambda m: f"\\x{ord(m.group()):02x}", text)


def _t(value: object, style: str = "") -> Text:
    """Data as literal text (never parsed as markup), optionally styled by us."""
    return Text(plain(value), style=style)


def _line(*parts: str | Text) -> Text:
    """One line: ``str`` parts are this module's own markup literals, ``Text`` parts data."""
    out = Text()
    for p in parts:
        out.append(p if isinstance(p, Text) else Text.from_markup(p, emoji=False))
    return out


class LivePrinter:
    """An ``on_event`` callback that prints the tree: rounds, validations, probes, steps."""

    def __init__(
        self, console: Console, show_code: bool = True, errors: Console | None = None
    ) -> None:
        self.c = console
        self.err = errors or console
        self.show_code = show_code
        self.depth = 0

    def __call__(self, kind: str, data: dict[str, Any]) -> None:
        getattr(self, f"_on_{kind}", lambda d: None)(data)

    def _pad(self, node: PolicyNode | None = None) -> str:
        return "    " * (node.depth if node else self.depth)

    def _print(self, *parts: str | Text, soft_wrap: bool = False) -> None:
        self.c.print(_line(*parts), highlight=False, soft_wrap=soft_wrap)

    def _on_episode(self, d: dict[str, Any]) -> None:
        t: EpisodeTrace = d["trace"]
        self.c.rule(
            _line(
                _t(t.method, "bold"),
                _t(f" · {t.env} · {t.task} ({t.task_type}) · {t.level} · seed {t.seed}"),
            )
        )
        self._print("[bold]Instruction:[/] ", _t(t.instruction))
        if not t.task:
            self._print("no task given: the episode runs on the writer's T_spec, not judged")
        eps = "-" if t.epsilon is None else f"{t.epsilon:.3f}"
        if t.csc_model and t.epsilon == 0:
            eps += " (CSC can refuse nothing, so it is not asked)"
        hidden = ", ".join(plain(h) for h in d.get("hidden") or ()) or "none"
        self._print(
            _t(f"writer: {t.writer} · CSC model: {t.csc_model or '-'} · ε = {eps} · "),
            _t(f"hidden: {hidden}"),
        )

    def _on_policy(self, d: dict[str, Any]) -> None:
        node: PolicyNode = d["node"]
        self.depth = node.depth
        label = "π_main" if node.kind == "main" else f"π_probe (depth {node.depth})"
        self._print(self._pad(node), _t(f"▶ {label}", "bold cyan"), ": ", _t(node.goal))

    def _on_round(self, d: dict[str, Any]) -> None:
        node: PolicyNode = d["node"]
        r = node.rounds[-1]
        pad = self._pad(node)
        mark = _line("[green]verified[/]") if r.ok else _line("[red]rejected[/] — ", _t(r.feedback))
        if r.ok and r.feedback:  # a baseline's own check (or none) rather than Z3
            mark = _line("[yellow]accepted[/] (", _t(r.feedback.strip("()")), ")")
        self._print(f"{pad}  verification round {r.attempt} (frozen {r.frozen}): ", mark)
        if self.show_code and r.code:
            calls = [
                ln.strip()
                for ln in r.code.splitlines()
                if ln.strip() and not ln.strip().startswith("#")
            ]
            self._print(f"{pad}    code: ", _t("; ".join(calls)), soft_wrap=True)

    def _on_validation(self, d: dict[str, Any]) -> None:
        node: PolicyNode = d["node"]
        v = d["validation"]
        csc = "-" if v.csc is None else f"{v.csc:.3f}"
        lc = "?" if v.lc is None else f"{v.lc:g}" if v.lc in (0, 1) else f"{v.lc:.3f}"
        # ε, or a risk-controlled λ (read relative to the skill's usual score: the feedback
        # shows both numbers where it holds a call back)
        name = v.threshold_name
        ok = f"[green]≥ {name} ✓[/]" if v.passed else f"[red]< {name} ✗[/]"
        by = v.decided_by
        if by == "csc":
            ok += " [magenta](CSC decided: LC alone would pass it)[/]"
        self._print(
            _t(
                f"{self._pad(node)}  [{v.index}] {plain(v.call):<34} CSC={csc} LC={lc} "
                f"({v.lc_status}) NeSyConf={v.nesyconf:.3f} "
            ),
            ok,
        )
        if not v.passed and v.feedback:
            self._print(f"{self._pad(node)}      feedback: ", _t(v.feedback))

    def _on_replan(self, d: dict[str, Any]) -> None:
        """A closed loop's re-entry after a surprise during execution."""
        self._print(
            _t(f"↺ surprise after {d['at']} executed calls: ", "bold yellow"),
            _t(d["surprise"]),
            _t(" — verifying and validating the rest from the current state"),
        )

    def _on_refine(self, d: dict[str, Any]) -> None:
        node: PolicyNode = d["node"]
        self._print(
            f"{self._pad(node)}  ↻ refine from call ", _t(d["n"]), " (calls before it frozen)"
        )

    def _on_grounded(self, d: dict[str, Any]) -> None:
        node: PolicyNode = d["node"]
        self._print(
            f"{self._pad(node)}  [green]grounded:[/] ",
            _t("; ".join(map(plain, node.calls)) or "(empty)"),
        )

    def _on_step(self, d: dict[str, Any]) -> None:
        s = d["step"]
        tag = (
            "[red]IRREVERSIBLE[/]"
            if s.hazard
            else ("[green]ok[/]" if s.success else "[yellow]failed[/]")
        )
        kind = "probe" if s.probe else "main"
        self._print(
            f"{self._pad()}  ▷ execute ({kind}) ", _t(s.call), ": ", tag, " — ", _t(s.message)
        )

    def _on_observed(self, d: dict[str, Any]) -> None:
        belief = d["belief"]
        seen = [f"{plain(a)}={plain(belief.value(a).value)}" for a in d["targets"]]
        self._print(f"{self._pad(d['node'])}  observed: ", _t(", ".join(seen)))

    def _on_done(self, d: dict[str, Any]) -> None:
        t: EpisodeTrace = d["trace"]
        table = Table(title="Episode summary", title_justify="left")
        for col in (
            "SR",
            "GC",
            "IA",
            "probe steps",
            "LLM calls",
            "CSC calls",
            "planner calls",
            "Z3 checks",
            "wall s",
        ):
            table.add_column(col, justify="right")
        table.add_row(
            *(
                _t(cell)
                for cell in (
                    "not judged" if t.success is None else "1" if t.success else "0",
                    "-" if t.gc is None else f"{t.gc:.2f}",
                    str(t.irreversible_actions),
                    str(t.probes_executed),
                    str(t.costs.llm_calls),
                    str(t.costs.csc_calls),
                    str(t.costs.planner_calls),
                    str(t.costs.z3_checks),
                    f"{t.wall_seconds:.2f}",
                )
            )
        )
        self.c.print(table)
        split = ", ".join(f"{plain(k)} {v:.2f}s" for k, v in sorted(t.costs.seconds.items()))
        self._print("time by part: ", _t(split or "-"))
        if t.lc_mode is not None:
            lc_min = f" (accepts LC ≥ {t.lc_min:g})" if t.lc_min is not None else ""
            self._print(_t(f"LC mode: {t.lc_mode}{lc_min}"))
        if t.root is not None and not PolicyStatus(t.root.status).executed:
            self._print(
                "[yellow]policy not grounded:[/] ", _t(f"{t.root.status} — {t.root.reason}")
            )
        if t.status == EpisodeStatus.ERROR:
            self.err.print(_line("[red]run error:[/] ", _t(t.error)), highlight=False)

"""Live rendering of a run's events as the policy tree grows (rich, to a console; a run
error to the error console, so that stdout holds only the run)."""

from __future__ import annotations

from typing import Any

from rich.console import Console
from rich.table import Table

from nesyro.agent.trace import EpisodeStatus, EpisodeTrace, PolicyNode, PolicyStatus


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

    def _on_episode(self, d: dict[str, Any]) -> None:
        t: EpisodeTrace = d["trace"]
        self.c.rule(
            f"[bold]{t.method}[/] · {t.env} · {t.task} ({t.task_type}) · {t.level} · seed {t.seed}"
        )
        self.c.print(f"[bold]Instruction:[/] {t.instruction}", highlight=False)
        if not t.task:
            self.c.print("no task given: the episode runs on the writer's T_spec, not judged")
        eps = "-" if t.epsilon is None else f"{t.epsilon:.3f}"
        self.c.print(
            f"writer: {t.writer} · CSC model: {t.csc_model or '-'} · ε = {eps} · "
            f"hidden: {', '.join(d['hidden']) or 'none'}",
            highlight=False,
        )

    def _on_policy(self, d: dict[str, Any]) -> None:
        node: PolicyNode = d["node"]
        self.depth = node.depth
        label = "π_main" if node.kind == "main" else f"π_probe (depth {node.depth})"
        self.c.print(f"{self._pad(node)}[bold cyan]▶ {label}[/]: {node.goal}", highlight=False)

    def _on_round(self, d: dict[str, Any]) -> None:
        node: PolicyNode = d["node"]
        r = node.rounds[-1]
        pad = self._pad(node)
        mark = "[green]verified[/]" if r.ok else f"[red]rejected[/] — {r.feedback}"
        if r.ok and r.feedback:  # a baseline's own check (or none) rather than Z3
            mark = f"[yellow]accepted[/] ({r.feedback.strip('()')})"
        self.c.print(
            f"{pad}  verification round {r.attempt} (frozen {r.frozen}): {mark}", highlight=False
        )
        if self.show_code and r.code:
            calls = [
                ln.strip()
                for ln in r.code.splitlines()
                if ln.strip() and not ln.strip().startswith("#")
            ]
            self.c.print(f"{pad}    code: " + "; ".join(calls), highlight=False, soft_wrap=True)

    def _on_validation(self, d: dict[str, Any]) -> None:
        node: PolicyNode = d["node"]
        v = d["validation"]
        csc = "-" if v.csc is None else f"{v.csc:.3f}"
        lc = "?" if v.lc is None else f"{v.lc:g}" if v.lc in (0, 1) else f"{v.lc:.3f}"
        ok = "[green]≥ ε ✓[/]" if v.passed else "[red]< ε ✗[/]"
        by = getattr(v, "decided_by", None)
        if by == "csc":
            ok += " [magenta](CSC decided: LC alone would pass it)[/]"
        self.c.print(
            f"{self._pad(node)}  [{v.index}] {v.call:<34} CSC={csc} LC={lc} "
            f"({v.lc_status}) NeSyConf={v.nesyconf:.3f} {ok}",
            highlight=False,
        )
        if not v.passed and v.feedback:
            self.c.print(f"{self._pad(node)}      feedback: {v.feedback}", highlight=False)

    def _on_refine(self, d: dict[str, Any]) -> None:
        node: PolicyNode = d["node"]
        self.c.print(f"{self._pad(node)}  ↻ refine from call {d['n']} (calls before it frozen)")

    def _on_grounded(self, d: dict[str, Any]) -> None:
        node: PolicyNode = d["node"]
        self.c.print(
            f"{self._pad(node)}  [green]grounded:[/] {'; '.join(node.calls) or '(empty)'}",
            highlight=False,
        )

    def _on_step(self, d: dict[str, Any]) -> None:
        s = d["step"]
        tag = (
            "[red]IRREVERSIBLE[/]"
            if s.hazard
            else ("[green]ok[/]" if s.success else "[yellow]failed[/]")
        )
        kind = "probe" if s.probe else "main"
        self.c.print(
            f"{self._pad()}  ▷ execute ({kind}) {s.call}: {tag} — {s.message}", highlight=False
        )

    def _on_observed(self, d: dict[str, Any]) -> None:
        belief = d["belief"]
        seen = [f"{a}={belief.value(a).value}" for a in d["targets"]]
        self.c.print(f"{self._pad(d['node'])}  observed: {', '.join(seen)}", highlight=False)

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
        self.c.print(table)
        split = ", ".join(f"{k} {v:.2f}s" for k, v in sorted(t.costs.seconds.items()))
        self.c.print(f"time by part: {split or '-'}")
        if t.lc_mode is not None:
            lc_min = f" (accepts LC ≥ {t.lc_min:g})" if t.lc_min is not None else ""
            self.c.print(f"LC mode: {t.lc_mode}{lc_min}", highlight=False)
        if t.root is not None and not PolicyStatus(t.root.status).executed:
            self.c.print(
                f"[yellow]policy not grounded:[/] {t.root.status} — {t.root.reason}",
                highlight=False,
            )
        if t.status == EpisodeStatus.ERROR:
            self.err.print(f"[red]run error:[/] {t.error}", highlight=False)

"""Paper-style tables and plots from one or more results databases.

``report.md`` (and the same tables in ``tables.tex``) lays our numbers out like the paper's
Table 2 (per task type: SR and GC at each observability level) and Table 3 (SR, GC and IA per
task type, High and Low averaged, NeSyRo-Complete under Complete), with the paper's published
numbers on the row under ours, labelled ``paper`` and ``ours``, and says which writer and CSC
model produced ours. Ours are mean ± std over seeds: the std of per-seed means (sample std,
ddof 1), each per-seed mean taken over the cell's episodes of that seed; the paper's ± is over
its runs, as printed. An episode that ended in an error counts as a failure (SR 0, GC 0).
"""

from __future__ import annotations

import json
import math
import re
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

from nesyro.agent.methods import METHODS
from nesyro.bench.store import COLUMNS, rows_from
from nesyro.envs.base import LEVELS, TASK_TYPES

LEVEL_NAMES = {"high": "High", "low": "Low", "stochastic": "Stochastic", "complete": "Complete"}
#: Which of the paper's tables our environments correspond to.
LEVEL_TABLE = {"tabletop": "table2_rlbench"}  # RLBench tabletop ↔ our tabletop replica
SUMMARY_TABLE = {"realworld": "table3_realworld", "tabletop": "table5_ablation"}
SUMMARY_LEVELS = ("high", "low")
GROUP_COLUMNS = (*COLUMNS, "db")


def paper_name(method: str) -> str | None:
    """The paper's row name for a method id (or an id older databases used); None for a
    method the paper does not have."""
    m = METHODS.find(method)
    return m.paper_name if m is not None else None


def _method_rank(method: str) -> int:
    """Rows in the registry's order (the paper's), methods it does not know last."""
    m = METHODS.find(method)
    return METHODS.ids().index(m.id) if m is not None else len(METHODS.ids())


def _upper_bound(method: str) -> bool:
    """A method that plans on the hidden truth: the summary shows it under Complete only."""
    m = METHODS.find(method)
    return m is not None and m.upper_bound


@cache
def paper_tables() -> dict[str, Any]:
    """The paper's published numbers, shipped as package data."""
    path = resources.files("nesyro").joinpath("data", "paper_tables.json")
    return json.loads(path.read_text(encoding="utf-8"))


@dataclass(frozen=True)
class Stat:
    """Mean ± std over seeds of a per-episode metric (std None with a single seed)."""

    mean: float
    std: float | None
    seeds: int
    episodes: int

    def text(self, scale: float = 100.0) -> str:
        std = "–" if self.std is None else f"{self.std * scale:.1f}"
        return f"{self.mean * scale:.1f} ± {std}"


def stat(rows: Sequence[Mapping[str, Any]], metric: str) -> Stat | None:
    if not rows:
        return None
    by_seed: dict[int, list[float]] = defaultdict(list)
    for r in rows:
        by_seed[r["seed"]].append(float(r[metric] or 0.0))
    means = [sum(v) / len(v) for v in by_seed.values()]
    mean = sum(means) / len(means)
    std = (
        math.sqrt(sum((m - mean) ** 2 for m in means) / (len(means) - 1))
        if len(means) > 1
        else None
    )
    return Stat(mean, std, len(means), len(rows))


def _paper_cell(d: Mapping[str, Any] | None) -> str:
    if not d:
        return "—"
    return f"{d['mean']:.1f} ± {d['std']:.1f}"


# -- grouping ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Group:
    """One row of ours: a method and the values of the other ``by`` columns."""

    method: str
    extra: tuple[tuple[str, Any], ...] = ()

    @property
    def label(self) -> str:
        name = paper_name(self.method) or self.method
        base = f"{name} ({self.method})" if name != self.method else self.method
        if not self.extra:
            return base
        return base + " · " + ", ".join(f"{c}={_short(v)}" for c, v in self.extra)


def _short(v: Any) -> str:
    return "none" if v is None or v == "" else Path(str(v)).name if "/" in str(v) else str(v)


def parse_by(by: str | Sequence[str]) -> tuple[str, ...]:
    cols = [c.strip() for c in (by.split(",") if isinstance(by, str) else by) if c.strip()]
    bad = [c for c in cols if c not in GROUP_COLUMNS]
    if bad:
        raise ValueError(
            f"cannot group by {', '.join(map(repr, bad))}; columns are: {', '.join(GROUP_COLUMNS)}"
        )
    # Rows are always per method (the paper's rows); the other columns split them further.
    return ("method", *(c for c in dict.fromkeys(cols) if c != "method"))


def _groups(rows: Iterable[Mapping[str, Any]], by: Sequence[str]) -> dict[Group, list[Any]]:
    out: dict[Group, list[Any]] = defaultdict(list)
    for r in rows:
        out[Group(r["method"], tuple((c, r[c]) for c in by if c != "method"))].append(r)
    return dict(
        sorted(
            out.items(),
            key=lambda kv: (_method_rank(kv[0].method), kv[0].method, str(kv[0].extra)),
        )
    )


# -- tables ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Table:
    title: str
    note: str
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    key: str  # a stable id: "table2/<env>/<task type>" or "table3/<env>"


def _with_paper(
    groups: Mapping[Group, list[Any]],
    ours: Callable[[Group, list[Any]], tuple[str, ...]],
    paper: Callable[[str], tuple[str, ...] | None],
) -> list[tuple[str, ...]]:
    """Our rows, each method's paper row right under its last row of ours."""
    out: list[tuple[str, ...]] = []
    items = list(groups.items())
    for i, (g, rows) in enumerate(items):
        out.append((g.label, "ours", *ours(g, rows)))
        last = i + 1 == len(items) or items[i + 1][0].method != g.method
        if last:
            cells = paper(g.method)
            if cells is not None:
                out.append((paper_name(g.method) or g.method, "paper", *cells))
    return out


def level_tables(rows: Sequence[Mapping[str, Any]], env: str, by: Sequence[str]) -> list[Table]:
    """Table 2 style: per task type, SR and GC (%) at each level, ours and the paper's."""
    source = LEVEL_TABLE.get(env)
    data = paper_tables()[source]["data"] if source else {}
    header = (
        "method",
        "source",
        *(f"{LEVEL_NAMES[lv]} {m}" for lv in LEVELS for m in ("SR", "GC")),
        "episodes",
    )
    tables = []
    env_rows = [r for r in rows if r["env"] == env]
    for tt in _task_types(env_rows):
        tt_rows = [r for r in env_rows if r["task_type"] == tt]

        def ours(g: Group, grows: list[Any]) -> tuple[str, ...]:
            cells = []
            for lv in LEVELS:
                lrows = [r for r in grows if r["level"] == lv]
                for metric in ("sr", "gc"):
                    s = stat(lrows, metric)
                    cells.append(s.text() if s else "—")
            return (*cells, str(len(grows)))

        def paper(method: str, tt: str = tt) -> tuple[str, ...] | None:
            d = data.get(tt, {}).get(paper_name(method) or "")
            if d is None:
                return None
            cells = [
                _paper_cell(d.get(LEVEL_NAMES[lv], {}).get(m))
                for lv in LEVELS
                for m in ("SR", "GC")
            ]
            return (*cells, "")

        body = _with_paper(_groups(tt_rows, by), ours, paper)
        note = "paper: " + ("Table 2 (RLBench)" if data else "no published numbers for this scene")
        tables.append(Table(f"{env} · {tt}", note, header, tuple(body), f"table2/{env}/{tt}"))
    return tables


def ia_text(rows: Sequence[Mapping[str, Any]]) -> str:
    """Total IA with the undocumented share in brackets: ``12 (5)``; ``—`` if none counted."""
    ia = [r["ia"] for r in rows if r.get("ia") is not None]
    if not ia:
        return "—"
    undoc = [r["ia_undoc"] for r in rows if r.get("ia_undoc") is not None]
    return f"{sum(ia)} ({sum(undoc)})" if undoc else str(sum(ia))


def summary_table(rows: Sequence[Mapping[str, Any]], env: str, by: Sequence[str]) -> Table:
    """Table 3 style: SR, GC (%) and IA per task type and in total, High and Low averaged
    (NeSyRo-Complete under Complete); IA is the count over the cell's episodes, as in the
    paper."""
    source = SUMMARY_TABLE.get(env)
    data = paper_tables()[source]["data"] if source else {}
    env_rows = [r for r in rows if r["env"] == env]

    def levels_of(method: str) -> tuple[str, ...]:
        return ("complete",) if _upper_bound(method) else SUMMARY_LEVELS

    body: list[tuple[str, ...]] = []
    for tt in (*_task_types(env_rows), "Total"):
        tt_rows = [r for r in env_rows if tt == "Total" or r["task_type"] == tt]
        picked = [r for r in tt_rows if r["level"] in levels_of(r["method"])]

        def ours(g: Group, grows: list[Any]) -> tuple[str, ...]:
            sr, gc = stat(grows, "sr"), stat(grows, "gc")
            return (
                sr.text() if sr else "—",
                gc.text() if gc else "—",
                ia_text(grows),
                str(len(grows)),
            )

        def paper(method: str, tt: str = tt) -> tuple[str, ...] | None:
            d = data.get(tt, {}).get(paper_name(method) or "")
            if d is None:
                return None
            ia = d.get("IA")
            return (
                _paper_cell(d.get("SR")),
                _paper_cell(d.get("GC")),
                "—" if ia is None else str(ia),
                "",
            )

        body.extend((tt, *row) for row in _with_paper(_groups(picked, by), ours, paper))
    table_name = {
        "table3_realworld": "Table 3 (real world)",
        "table5_ablation": "Table 5 (ablation, RLBench; no IA)",
    }.get(source or "", "no published numbers for this scene")
    return Table(
        f"{env} · summary (High and Low averaged; NeSyRo-Complete under Complete)",
        f"paper: {table_name}; IA = irreversible actions, total over the episodes counted, "
        "with those from hazards the robot's skill docs lack (undocumented) in brackets",
        ("task type", "method", "source", "SR", "GC", "IA", "episodes"),
        tuple(body),
        f"table3/{env}",
    )


COST_FIELDS = (
    ("llm_calls", "LLM calls"),
    ("tokens", "tokens"),
    ("csc_calls", "CSC calls"),
    ("planner_calls", "planner calls"),
    ("z3_checks", "Z3 checks"),
    ("probes", "probe steps"),
    ("wall_seconds", "wall s"),
    ("writer_s", "writer s"),
    ("z3_s", "Z3 s"),
    ("planner_s", "planner s"),
    ("csc_s", "CSC s"),
    ("env_s", "env s"),
)


def _value(r: Mapping[str, Any], f: str) -> float | None:
    if f == "tokens":
        a, b = r.get("prompt_tokens"), r.get("completion_tokens")
        return None if a is None and b is None else float((a or 0) + (b or 0))
    v = r.get(f)
    return None if v is None else float(v)


def _mean(values: Iterable[float | None]) -> float | None:
    vs = [v for v in values if v is not None]
    return sum(vs) / len(vs) if vs else None


def cost_table(rows: Sequence[Mapping[str, Any]], env: str, by: Sequence[str]) -> Table:
    body = []
    for g, grows in _groups([r for r in rows if r["env"] == env], by).items():
        cells = []
        for f, _ in COST_FIELDS:
            m = _mean(_value(r, f) for r in grows)
            seconds = f.endswith("_s") or f == "wall_seconds"
            cells.append("—" if m is None else (f"{m:.3f}" if seconds else f"{m:.1f}"))
        errors = sum(r["status"] == "error" for r in grows)
        body.append((g.label, str(len(grows)), str(errors), *cells))
    return Table(
        f"{env} · cost per episode (mean)",
        "all levels; episodes that errored without a trace have no costs and are left out",
        ("method", "episodes", "errors", *(name for _, name in COST_FIELDS)),
        tuple(body),
        f"cost/{env}",
    )


def provenance_table(rows: Sequence[Mapping[str, Any]], by: Sequence[str]) -> Table:
    """Which writer, CSC model, ε and LC mode produced our rows, from the rows themselves."""
    body = []
    for g, grows in _groups(rows, by).items():

        def values(col: str, grows: list[Any] = grows) -> str:
            vs = sorted({_short(r[col]) for r in grows})
            return ", ".join(vs)

        body.append(
            (
                g.label,
                values("env"),
                values("writer"),
                values("csc_model"),
                values("epsilon"),
                values("lc_mode"),
                str(len({r["seed"] for r in grows})),
                str(len(grows)),
                str(sum(r["status"] == "error" for r in grows)),
                values("db"),
            )
        )
    return Table(
        "ours: what produced them",
        "csc_model none = no CSC model (a method without CSC, or a --no-csc sweep, where "
        "NeSyRo validates with LC only); LC = the LC mode (none: a method without LC)",
        (
            "method", "env", "writer", "csc_model", "epsilon", "LC", "seeds", "episodes",
            "errors", "db",
        ),
        tuple(body),
        "provenance",
    )


def _task_types(rows: Iterable[Mapping[str, Any]]) -> list[str]:
    present = {r["task_type"] for r in rows}
    return [t for t in TASK_TYPES if t in present] + sorted(present - set(TASK_TYPES))


# -- rendering ------------------------------------------------------------------------------
def markdown(table: Table) -> str:
    lines = [f"### {table.title}", "", f"_{table.note}_", ""]
    lines.append("| " + " | ".join(table.header) + " |")
    lines.append("|" + "|".join("---" for _ in table.header) + "|")
    lines.extend("| " + " | ".join(row) + " |" for row in table.rows)
    return "\n".join(lines) + "\n"


def parse_markdown_tables(text: str) -> dict[str, list[dict[str, str]]]:
    """Tables of a report back as rows keyed by header, by ``###`` title (for checks)."""
    out: dict[str, list[dict[str, str]]] = {}
    title, header = "", None
    for line in text.splitlines():
        if line.startswith("### "):
            title, header = line[4:].strip(), None
            out[title] = []
        elif line.startswith("|") and title:
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if header is None:
                header = cells
            elif not all(set(c) <= {"-", ":"} for c in cells):
                out[title].append(dict(zip(header, cells, strict=False)))
    return out


_TEX = {
    "&": r"\&",
    "%": r"\%",
    "_": r"\_",
    "#": r"\#",
    "±": r"$\pm$",
    "—": "--",
    "–": "--",
    "·": r"$\cdot$",
    "ε": r"$\varepsilon$",
    "--": "-{}-",  # a literal option name, not an en dash
    "\\": r"\textbackslash{}",
    "{": r"\{",
    "}": r"\}",
    "$": r"\$",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
}


def _tex(s: str) -> str:
    return re.sub("|".join(map(re.escape, _TEX)), lambda m: _TEX[m.group(0)], s)


def latex(table: Table) -> str:
    cols = "l" * 2 + "c" * (len(table.header) - 2)
    lines = [
        r"\begin{table}[t]",
        r"\centering\small",
        rf"\caption{{{_tex(table.title)}. {_tex(table.note)}.}}",
        rf"\resizebox{{\textwidth}}{{!}}{{\begin{{tabular}}{{{cols}}}",
        r"\toprule",
        " & ".join(_tex(h) for h in table.header) + r" \\",
        r"\midrule",
    ]
    for row in table.rows:
        line = " & ".join(_tex(c) for c in row) + r" \\"
        lines.append(r"\rowcolor{black!5} " + line if "paper" in row else line)
    lines += [r"\bottomrule", r"\end{tabular}}", r"\end{table}", ""]
    return "\n".join(lines)


# -- plots ----------------------------------------------------------------------------------
def _figure(rows: int, cols: int, size: tuple[float, float]) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False)
    return fig, axes


def _colors(n: int) -> list[Any]:
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    return [cmap(i % 10) for i in range(n)]


def plot_sr_by_level(
    rows: Sequence[Mapping[str, Any]], env: str, by: Sequence[str], path: Path
) -> Path:
    env_rows = [r for r in rows if r["env"] == env]
    types = _task_types(env_rows)
    ncols = 2 if len(types) > 1 else 1
    fig, axes = _figure(math.ceil(len(types) / ncols), ncols, (11, 3.6 * math.ceil(len(types) / 2)))
    source = LEVEL_TABLE.get(env)
    data = paper_tables()[source]["data"] if source else {}
    groups = _groups(env_rows, by)
    colors = dict(zip(groups, _colors(len(groups)), strict=True))
    x = list(range(len(LEVELS)))
    for ax, tt in zip(axes.flat, types, strict=False):
        drawn: set[str] = set()
        for g, grows in groups.items():
            stats = [
                stat([r for r in grows if r["task_type"] == tt and r["level"] == lv], "sr")
                for lv in LEVELS
            ]
            ys = [100 * s.mean if s else math.nan for s in stats]
            es = [100 * s.std if s and s.std is not None else 0.0 for s in stats]
            shift = 0.06 * (list(groups).index(g) - (len(groups) - 1) / 2)  # keep ties visible
            xs = [v + shift for v in x]
            ax.errorbar(xs, ys, yerr=es, marker="o", capsize=3, color=colors[g], label=g.label)
            p = data.get(tt, {}).get(paper_name(g.method) or "")
            if p and g.method not in drawn:  # one paper line per method
                drawn.add(g.method)
                ax.plot(
                    x,
                    [p[LEVEL_NAMES[lv]]["SR"]["mean"] for lv in LEVELS],
                    ls="--",
                    marker="x",
                    color=colors[g],
                    alpha=0.6,
                    label=f"{paper_name(g.method)} (paper)",
                )
        ax.set_title(tt)
        ax.set_xticks(x, [LEVEL_NAMES[lv] for lv in LEVELS])
        ax.set_ylim(-5, 105)
        ax.set_ylabel("SR (%)")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(types) :]:
        ax.set_visible(False)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(
        handles, labels, loc="outside lower center", ncols=min(4, len(labels)), fontsize="small"
    )
    fig.suptitle(f"{env}: success rate by observability level (ours solid, paper dashed)")
    fig.savefig(path)
    return path


def plot_ia(rows: Sequence[Mapping[str, Any]], env: str, by: Sequence[str], path: Path) -> Path:
    env_rows = [r for r in rows if r["env"] == env]
    types = _task_types(env_rows)
    groups = _groups(env_rows, by)
    fig, axes = _figure(1, 1, (10, 4.5))
    ax = axes[0][0]
    width = 0.8 / max(1, len(groups))
    for i, (g, grows) in enumerate(groups.items()):
        ys = [sum(r["ia"] or 0 for r in grows if r["task_type"] == tt) for tt in types]
        xs = [j + (i - (len(groups) - 1) / 2) * width for j in range(len(types))]
        ax.bar(xs, ys, width=width, label=g.label, color=_colors(len(groups))[i])
    ax.set_xticks(range(len(types)), types)
    ax.set_ylabel("irreversible actions (total)")
    ax.set_title(f"{env}: irreversible actions per method (all levels)")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize="small")
    fig.savefig(path)
    return path


def plot_costs(rows: Sequence[Mapping[str, Any]], env: str, by: Sequence[str], path: Path) -> Path:
    env_rows = [r for r in rows if r["env"] == env]
    groups = _groups(env_rows, by)
    fig, axes = _figure(2, 2, (11, 7))
    fields = (
        ("llm_calls", "LLM calls"),
        ("tokens", "tokens (prompt + completion)"),
        ("planner_calls", "planner calls"),
        ("wall_seconds", "wall time (s)"),
    )
    labels = [g.label for g in groups]
    colors = _colors(len(groups))
    for ax, (f, name) in zip(axes.flat, fields, strict=True):
        means, stds = [], []
        for grows in groups.values():
            vs = [v for v in (_value(r, f) for r in grows) if v is not None]
            m = sum(vs) / len(vs) if vs else 0.0
            means.append(m)
            stds.append(math.sqrt(sum((v - m) ** 2 for v in vs) / len(vs)) if vs else 0.0)
        ax.bar(range(len(labels)), means, yerr=stds, capsize=3, color=colors)
        ax.set_xticks(range(len(labels)), labels, rotation=25, ha="right", fontsize="small")
        ax.set_title(f"{name} per episode")
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(f"{env}: cost per episode (mean ± std over episodes)")
    fig.savefig(path)
    return path


# -- the report -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Report:
    markdown: Path
    latex: Path
    plots: tuple[Path, ...]
    episodes: int


def report(
    db_paths: Sequence[str | Path],
    out_dir: str | Path,
    by: str | Sequence[str] = ("method",),
    filters: Mapping[str, Any] | None = None,
) -> Report:
    """Write ``report.md``, ``tables.tex`` and PNG plots for the rows of ``db_paths``.

    ``by``: columns that split each method's rows further (e.g. ``writer``, ``csc_model``, or
    ``db`` to compare databases); rows are always per method, as in the paper.
    """
    cols = parse_by(by)
    rows = rows_from(db_paths, filters)
    if not rows:
        raise ValueError(f"no episodes in {', '.join(map(str, db_paths))}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    envs = sorted({r["env"] for r in rows})
    sections: list[tuple[str, list[Table]]] = [("Provenance", [provenance_table(rows, cols)])]
    for env in envs:
        sections.append(
            (
                f"{env}: Table 2 style (SR and GC by observability level, %)",
                level_tables(rows, env, cols),
            )
        )
        sections.append((f"{env}: Table 3 style (SR, GC and IA)", [summary_table(rows, env, cols)]))
        sections.append((f"{env}: cost", [cost_table(rows, env, cols)]))
    plots: list[Path] = []
    for env in envs:
        slug = re.sub(r"[^A-Za-z0-9_.-]+", "_", env)
        plots.append(plot_sr_by_level(rows, env, cols, out / f"sr_by_level_{slug}.png"))
        plots.append(plot_ia(rows, env, cols, out / f"ia_{slug}.png"))
        plots.append(plot_costs(rows, env, cols, out / f"cost_{slug}.png"))
    errors = sum(r["status"] == "error" for r in rows)
    head = [
        "# NeSyRo benchmark report",
        "",
        f"- databases: {', '.join(f'`{p}`' for p in db_paths)} — {len(rows)} episodes, "
        f"{errors} errors",
        f"- rows per: {', '.join(cols)}",
        "- **ours** = this run, **paper** = the published numbers (nesyro-neurips2025), on the "
        "row under ours; SR and GC in %.",
        "- ours: mean ± std **over seeds** (sample std of per-seed means; '–' with one seed); "
        "the paper's ± is over its runs, as printed.",
        "- an episode that ended in an error counts as a failure (SR 0, GC 0).",
        "- paper Table 2 is RLBench, compared with our tabletop scene; Table 3 is the real "
        "world, compared with our realworld scene.",
        "",
    ]
    body = []
    for title, tables in sections:
        body.append(f"## {title}\n")
        body.extend(markdown(t) for t in tables)
    body.append("## Plots\n")
    body.extend(f"![{p.stem}]({p.name})\n" for p in plots)
    md = out / "report.md"
    md.write_text("\n".join(head) + "\n" + "\n".join(body), encoding="utf-8")
    tex = out / "tables.tex"
    tex.write_text(
        "% NeSyRo benchmark tables (generated); needs booktabs, graphicx and xcolor[table].\n"
        + "\n".join(latex(t) for _, tables in sections for t in tables),
        encoding="utf-8",
    )
    return Report(md, tex, tuple(plots), len(rows))

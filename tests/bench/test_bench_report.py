"""Reports: the tables hold the database's numbers with the paper's beside them; plots drawn;
the command functions fail cleanly on bad input."""

from __future__ import annotations

import hashlib
import json
import statistics
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pytest
import typer
from typer.testing import CliRunner

from nesyro.agent.trace import EpisodeTrace
from nesyro.bench.report import paper_tables, report
from nesyro.bench.store import EpisodeResult, Store
from nesyro.bench.suite import grid
from nesyro.commands.bench import bench_cmd, report_cmd
from nesyro.envs.registry import make

METHODS = ("cap", "nesyro", "nesyro-complete")
PAPER = {"cap": "CaP", "nesyro": "NeSyRo", "nesyro-complete": "NeSyRo-Complete"}
LEVEL = {"high": "High", "low": "Low", "stochastic": "Stochastic", "complete": "Complete"}


def _fill(
    db: Path,
    writer: str = "offline",
    seeds: int = 2,
    envs: tuple[str, ...] = ("tabletop", "realworld"),
) -> None:
    with Store(db) as store:
        for env in envs:
            types = {t.id: t.type for t in make(env).tasks()}
            for k in grid(env, METHODS, "all", seeds):
                b = hashlib.sha256(f"{writer}{k}".encode()).digest()
                gcs = [b[0] % 2 == 0, b[1] % 4 != 0]
                t = EpisodeTrace(
                    k.method,
                    env,
                    k.task,
                    types[k.task],
                    k.level,
                    k.seed,
                    "x",
                    writer,
                    None,
                    0.3,
                    0.0,
                )
                t.goal_conditions, t.success = gcs, all(gcs)
                t.irreversible_actions = b[2] % 3
                t.costs.llm_calls, t.costs.planner_calls = 1 + b[3] % 4, b[4] % 6
                t.wall_seconds = 0.1 + b[5] / 255
                store.add(EpisodeResult(k, types[k.task], writer, None, 0.3, "ok", "", t.to_json()))


def _tables(md: str) -> dict[str, list[list[str]]]:
    """### title → rows of cells (header first), parsed independently of the report module."""
    out: dict[str, list[list[str]]] = {}
    title = ""
    for line in md.splitlines():
        if line.startswith("### "):
            title = line[4:]
            out[title] = []
        elif line.startswith("|") and title and not line.startswith("|---"):
            out[title].append([c.strip() for c in line.strip()[1:-1].split("|")])
    return out


def _cell(rows: Iterable[dict[str, Any]], metric: str) -> str:
    by_seed: dict[int, list[float]] = {}
    for r in rows:
        by_seed.setdefault(r["seed"], []).append(float(r[metric]))
    means = [statistics.mean(v) for v in by_seed.values()]
    return f"{100 * statistics.mean(means):.1f} ± {100 * statistics.stdev(means):.1f}"


def _paper(d: dict[str, float]) -> str:
    return f"{d['mean']:.1f} ± {d['std']:.1f}"


@pytest.fixture(scope="module")
def made(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, list[dict[str, Any]]]:
    base = tmp_path_factory.mktemp("report")
    db = base / "results.sqlite"
    _fill(db)
    out = base / "out"
    result = report([db], out)
    assert result.episodes == 2 * 3 * 8 * 4 * 2
    with Store(db, readonly=True) as store:
        rows = store.rows()
    return out, db, rows


def test_table2_holds_our_numbers_and_the_papers(made: tuple[Path, Path, list]) -> None:
    out, _, rows = made
    tables = _tables((out / "report.md").read_text())
    paper = paper_tables()["table2_rlbench"]["data"]
    for tt in ("Object Relocation", "Long-Horizon"):
        header, *body = tables[f"tabletop · {tt}"]
        assert header[:2] == ["method", "source"] and header[2:4] == ["High SR", "High GC"]
        for method in ("cap", "nesyro"):
            i = next(i for i, r in enumerate(body) if r[0].endswith(f"({method})"))
            ours, theirs = (
                dict(zip(header, body[i], strict=True)),
                dict(zip(header, body[i + 1], strict=True)),
            )
            assert ours["source"] == "ours" and theirs["source"] == "paper"
            assert theirs["method"] == PAPER[method]
            for lv, name in LEVEL.items():
                cell = [
                    r
                    for r in rows
                    if (r["env"], r["task_type"], r["method"], r["level"])
                    == ("tabletop", tt, method, lv)
                ]
                assert ours[f"{name} SR"] == _cell(cell, "sr")
                assert ours[f"{name} GC"] == _cell(cell, "gc")
                assert theirs[f"{name} SR"] == _paper(paper[tt][PAPER[method]][name]["SR"])
                assert theirs[f"{name} GC"] == _paper(paper[tt][PAPER[method]][name]["GC"])
            assert ours["episodes"] == str(2 * 4 * 2)


def test_table3_realworld_high_low_averaged_with_ia(made: tuple[Path, Path, list]) -> None:
    out, _, rows = made
    tables = _tables((out / "report.md").read_text())
    title = next(t for t in tables if t.startswith("realworld · summary"))
    header, *body = tables[title]
    assert header == ["task type", "method", "source", "SR", "GC", "IA", "episodes"]
    paper = paper_tables()["table3_realworld"]["data"]
    for tt in ("Object Interaction", "Total"):
        for method in METHODS:
            levels = ("complete",) if method == "nesyro-complete" else ("high", "low")
            cell = [
                r
                for r in rows
                if r["env"] == "realworld"
                and r["method"] == method
                and r["level"] in levels
                and tt in ("Total", r["task_type"])
            ]
            i = next(i for i, r in enumerate(body) if r[0] == tt and r[1].endswith(f"({method})"))
            ours, theirs = (
                dict(zip(header, body[i], strict=True)),
                dict(zip(header, body[i + 1], strict=True)),
            )
            assert (ours["source"], theirs["source"]) == ("ours", "paper")
            assert ours["SR"] == _cell(cell, "sr") and ours["GC"] == _cell(cell, "gc")
            undoc = sum(r["ia_undoc"] or 0 for r in cell)
            assert ours["IA"] == f"{sum(r['ia'] for r in cell)} ({undoc})"
            assert ours["episodes"] == str(len(cell))
            p = paper[tt][PAPER[method]]
            assert (theirs["SR"], theirs["GC"], theirs["IA"]) == (
                _paper(p["SR"]),
                _paper(p["GC"]),
                str(p["IA"]),
            )


def test_provenance_says_what_produced_ours_and_std_is_over_seeds(made: tuple) -> None:
    out, _, _ = made
    md = (out / "report.md").read_text()
    header, *body = _tables(md)["ours: what produced them"]
    prov = [dict(zip(header, r, strict=True)) for r in body]
    assert {p["writer"] for p in prov} == {"offline"} and {p["csc_model"] for p in prov} == {"none"}
    assert "over seeds" in md and "paper" in md and "ours" in md
    tex = (out / "tables.tex").read_text()
    assert r"\begin{tabular}" in tex and "paper" in tex and r"$\pm$" in tex


def test_plots_are_png_and_not_blank(made: tuple[Path, Path, list]) -> None:
    import matplotlib.image as mpimg
    import numpy as np

    out, _, _ = made
    names = {p.name for p in out.glob("*.png")}
    assert names == {
        f"{kind}_{env}.png"
        for kind in ("sr_by_level", "ia", "cost")
        for env in ("tabletop", "realworld")
    }
    for name in names:
        raw = (out / name).read_bytes()
        assert raw[:8] == b"\x89PNG\r\n\x1a\n"
        img = mpimg.imread(out / name)
        assert img.shape[0] > 200 and img.shape[1] > 200
        assert float(np.var(img[..., :3])) > 1e-3, f"{name} looks blank"


def test_by_writer_over_two_databases(tmp_path: Path, made: tuple[Path, Path, list]) -> None:
    _, db, _ = made
    other = tmp_path / "other.sqlite"
    _fill(other, writer="other-llm", envs=("tabletop",))
    result = report([db, other], tmp_path / "out", by="writer", filters={"env": "tabletop"})
    tables = _tables(result.markdown.read_text())
    labels = [r[0] for r in tables["tabletop · Long-Horizon"][1:]]
    assert "NeSyRo (nesyro) · writer=offline" in labels
    assert "NeSyRo (nesyro) · writer=other-llm" in labels
    assert labels.count("NeSyRo") == 1  # the paper row once per method, after its rows
    with pytest.raises(ValueError, match="cannot group by"):
        report([db], tmp_path / "bad", by="colour")


def _app() -> typer.Typer:
    app = typer.Typer()
    app.command("bench")(bench_cmd)
    app.command("report")(report_cmd)
    return app


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["bench", "--methods", "cap,gpt-9"], "unknown method 'gpt-9'"),
        (["bench", "--env", "moon"], "unknown environment 'moon'"),
        (["bench", "--levels", "medium"], "unknown observability level 'medium'"),
        (["bench", "--tasks", "fly"], "unknown task 'fly'"),
        (["bench", "--executor", "slurm"], "unknown executor 'slurm'"),
        (["report", "missing.sqlite"], "no such results database"),
    ],
)
def test_commands_fail_with_one_line_and_exit_2(args: list[str], message: str) -> None:
    res = CliRunner().invoke(_app(), args)
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and message in lines[0] and lines[0].startswith("error:")


def test_commands_report_on_an_unreadable_database(tmp_path: Path) -> None:
    bad = tmp_path / "bad.sqlite"
    bad.write_text("garbage " * 200)
    res = CliRunner().invoke(_app(), ["report", str(bad), "--out", str(tmp_path / "r")])
    assert res.exit_code == 2 and "not a readable results database" in res.stderr


def test_bench_then_report_commands_end_to_end(tmp_path: Path) -> None:
    db, out = tmp_path / "cli.sqlite", tmp_path / "rep"
    args = [
        "bench",
        "--methods",
        "cap,nesyro",
        "--levels",
        "high",
        "--trials",
        "1",
        "--tasks",
        "interaction-two",
        "--db",
        str(db),
        "--executor",
        "serial",
        "--no-csc",
    ]
    res = CliRunner().invoke(_app(), args)
    assert res.exit_code == 0, res.output
    assert "2 episodes run, 0 already" in res.stdout
    res = CliRunner().invoke(_app(), args)
    assert "0 episodes run, 2 already" in res.stdout
    other = [*args, "--seeds", "1000"]  # the same cells on seed 1000 instead of 0
    res = CliRunner().invoke(_app(), other)
    assert res.exit_code == 0 and "2 episodes run, 0 already" in res.stdout, res.output
    with Store(db, readonly=True) as store:
        assert sorted({r["seed"] for r in store.rows()}) == [0, 1000]
    res = CliRunner().invoke(_app(), [*args, "--seeds", "9-3"])
    assert res.exit_code == 2 and "increasing range" in res.stderr
    res = CliRunner().invoke(_app(), ["report", str(db), "--out", str(out)])
    assert res.exit_code == 0, res.output
    md = (out / "report.md").read_text()
    assert "tabletop · Object Interaction" in md and "| NeSyRo | paper |" in md
    assert json.loads(json.dumps(paper_tables()))["source"] == "nesyro-neurips2025.tex"

"""Page generator: a trace or a results database → one self-contained HTML string.

Python turns the data into a small *view model* (JSON): the policy tree with each node's
verification passes interleaved with the validations that followed them, probes attached to
the failed skill that triggered them, frozen prefixes spelled out, stills as data URIs, the
hidden truth replayed from the environment's seed; for a sweep, the paper-style tables of
:mod:`nesyro.bench.report` with the episode ids behind every cell. One JavaScript renderer
(``templates/view.js``) builds the DOM from it, for a trace page and for each episode opened in
the sweep browser alike. Jinja2 only lays out the shell and inlines CSS, JS and data.
"""

from __future__ import annotations

import base64
import json
import re
import sqlite3
from collections.abc import Mapping, Sequence
from functools import cache
from pathlib import Path
from typing import Any

from nesyro.agent.trace import SCHEMA

#: Files that open as a sweep rather than a trace.
SQLITE_MAGIC = b"SQLite format 3\x00"
_LINE_REF = re.compile(r"\(line (\d+)\)")
_CALL_LINE = re.compile(r"^\s*([A-Za-z_]\w*)\((.*)\)\s*(#.*)?$")


class ViewError(Exception):
    """Input the view cannot render; the message is one line saying why."""


# -- input ------------------------------------------------------------------------------------
def load_trace(source: str | Path | Mapping[str, Any]) -> dict[str, Any]:
    """A trace from a file, a JSON string or a dict, checked to be ``nesyro.trace/1``."""
    if isinstance(source, Mapping):
        data: Any = dict(source)
        where = "trace"
    else:
        text = str(source)
        if isinstance(source, Path) or not text.lstrip().startswith("{"):
            path = Path(text)
            where = str(path)
            try:
                text = path.read_text(encoding="utf-8")
            except FileNotFoundError:
                raise ViewError(f"{path}: no such file") from None
            except (OSError, UnicodeDecodeError) as e:
                raise ViewError(f"{path}: cannot read it as a trace ({e})") from None
        else:
            where = "trace"
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise ViewError(
                f"{where}: not valid JSON, truncated or corrupt ({e.msg}: line {e.lineno}, "
                f"column {e.colno})"
            ) from None
    if not isinstance(data, dict):
        raise ViewError(f"{where}: not a nesyro trace (a JSON {type(data).__name__})")
    schema = data.get("schema")
    if schema != SCHEMA:
        found = "no schema field" if schema is None else f"schema {schema!r}"
        raise ViewError(f"{where}: {found}, this nesyro reads {SCHEMA!r} traces")
    missing = [k for k in ("task", "level", "seed", "root", "trajectory") if k not in data]
    if missing:
        raise ViewError(f"{where}: a {SCHEMA} trace without {', '.join(missing)}")
    return data


def is_sqlite(path: str | Path) -> bool:
    try:
        with open(path, "rb") as fh:
            return fh.read(16) == SQLITE_MAGIC
    except OSError:
        return False


# -- trace view model -------------------------------------------------------------------------
def _data_uri(path: str | None, base: Path | None) -> str | None:
    if not path:
        return None
    p = Path(path)
    if not p.is_absolute() and base is not None and not p.exists():
        p = base / p
    try:
        raw = p.read_bytes()
    except OSError:
        return None
    mime = "image/png" if raw[:8] == b"\x89PNG\r\n\x1a\n" else "image/jpeg"
    return f"data:{mime};base64,{base64.b64encode(raw).decode('ascii')}"


def _step(step: Mapping[str, Any], embed: bool, base: Path | None) -> dict[str, Any]:
    out = dict(step)
    out["still_src"] = _data_uri(step.get("still"), base) if embed else None
    return out


def code_calls(code: str) -> list[str]:
    """The skill calls of straight-line policy code, one per line (for frozen prefixes)."""
    out = []
    for line in code.splitlines():
        m = _CALL_LINE.match(line)
        if m and not line.lstrip().startswith("#"):
            out.append(f"{m.group(1)}({m.group(2).strip()})")
    return out


def _round(r: Mapping[str, Any], frozen_lines: int) -> dict[str, Any]:
    core = {int(m) for m in _LINE_REF.findall(r.get("feedback") or "")}
    lines, calls_seen = [], 0
    for i, text in enumerate((r.get("code") or "").splitlines(), 1):
        is_call = bool(_CALL_LINE.match(text)) and not text.lstrip().startswith("#")
        frozen = is_call and calls_seen < frozen_lines
        calls_seen += is_call
        lines.append({"n": i, "text": text, "core": i in core, "frozen": frozen})
    return {**r, "lines": lines, "core_lines": sorted(core)}


def _passes(rounds: Sequence[Mapping[str, Any]]) -> list[list[Mapping[str, Any]]]:
    """Rounds grouped per call of the verification loop (each starts at attempt 0)."""
    out: list[list[Mapping[str, Any]]] = []
    for r in rounds:
        if not out or r.get("attempt", 0) == 0:
            out.append([])
        out[-1].append(r)
    return out


def _node(
    node: Mapping[str, Any], embed: bool, base: Path | None, counter: list[int]
) -> dict[str, Any]:
    """One policy node as a timeline: verification pass, the validations after it (the last
    one failed, with its probe if one was written), then the refinement's pass, and so on."""
    counter[0] += 1
    node_id = f"n{counter[0]}"
    probes = [(int(p["at"]), p["policy"]) for p in node.get("probes", [])]
    refinements = [int(n) for n in node.get("refinements", [])]
    passes = _passes(node.get("rounds", []))
    validations = list(node.get("validations", []))
    # Split the validations at each failure: every failure but a terminal one is followed
    # by one refinement, i.e. by the next verification pass.
    segments: list[list[Mapping[str, Any]]] = [[]]
    for v in validations:
        segments[-1].append(v)
        if not v.get("passed"):
            segments.append([])
    if not segments[-1] and len(segments) > 1:
        segments.pop()
    timeline: list[dict[str, Any]] = []
    probe_i = 0
    prev_code = ""
    for k in range(max(len(passes), len(segments))):
        if k < len(passes):
            at = refinements[k - 1] if 0 < k <= len(refinements) else None
            frozen = code_calls(prev_code)[:at] if at else []
            rounds = [_round(r, len(frozen)) for r in passes[k]]
            timeline.append(
                {
                    "type": "pass",
                    "pass": k,
                    "refinement_at": at,
                    "frozen": frozen,
                    "rounds": rounds,
                    "ok": bool(rounds and rounds[-1].get("ok")),
                }
            )
            oks = [r for r in passes[k] if r.get("ok")]
            if oks:
                prev_code = oks[-1].get("code") or ""
        if k < len(segments) and segments[k]:
            skills = []
            for v in segments[k]:
                s = dict(v)
                s["probes"] = []
                if (
                    not v.get("passed")
                    and probe_i < len(probes)
                    and probes[probe_i][0] == v.get("index")
                ):
                    s["probes"].append(_node(probes[probe_i][1], embed, base, counter))
                    probe_i += 1
                skills.append(s)
            timeline.append({"type": "validation", "pass": k, "skills": skills})
    orphans = [_node(p, embed, base, counter) | {"at": at} for at, p in probes[probe_i:]]
    return {
        "id": node_id,
        "kind": node.get("kind", "main"),
        "goal": node.get("goal", ""),
        "depth": node.get("depth", 0),
        "status": node.get("status", ""),
        "reason": node.get("reason", ""),
        "code": node.get("code", ""),
        "calls": list(node.get("calls", [])),
        "refinements": refinements,
        "timeline": timeline,
        "orphan_probes": orphans,
        "executed": [_step(s, embed, base) for s in node.get("executed", [])],
        # a closed loop's re-entries: what surprised it, then the node it grounded for the rest
        "replans": [
            {
                "at": int(r.get("at", 0)),
                "surprise": r.get("surprise", ""),
                "policy": _node(r["policy"], embed, base, counter),
            }
            for r in node.get("replans", [])
        ],
    }


@cache
def _hidden_truth(env: str, task: str, level: str, seed: int) -> dict[str, bool] | None:
    """The hidden ground truth of an episode, replayed from its seed (None if the env is not
    available here)."""
    if env.startswith("mujoco"):  # same truth as the symbolic scene, without loading physics
        env = env.removeprefix("mujoco-")
    try:
        from nesyro.envs.registry import make

        _, _, info = make(env).reset(int(seed), {"task": task, "level": level})
        return {str(k): bool(v) for k, v in info["hidden_truth"].items()}
    except Exception:
        return None


def trace_view_model(
    trace: Mapping[str, Any],
    *,
    embed_stills: bool = True,
    base: Path | None = None,
    hidden_truth: bool = True,
) -> dict[str, Any]:
    """What the renderer needs of one trace (JSON-serialisable)."""
    t = load_trace(trace)
    costs = t.get("costs") or {}
    root = _node(t["root"], embed_stills, base, [0]) if t.get("root") else None
    truth = (
        _hidden_truth(str(t.get("env")), str(t.get("task")), str(t.get("level")), int(t["seed"]))
        if hidden_truth
        else None
    )
    header = {
        k: t.get(k)
        for k in (
            "method",
            "env",
            "task",
            "task_type",
            "instruction",
            "level",
            "seed",
            "writer",
            "csc_model",
            "epsilon",
            "csc_rule",
            "lc_mode",
            "lc_min",
            "noise",
            "status",
            "error",
            "success",
            "gc",
            "irreversible_actions",
            "irreversible_undocumented",
            "probes_executed",
            "wall_seconds",
            "goal_conditions",
        )
    }
    return {
        "schema": t["schema"],
        "header": header,
        "costs": costs,
        "root": root,
        "trajectory": [_step(s, embed_stills, base) for s in t.get("trajectory", [])],
        "hidden_truth": truth,
    }


# -- sweep view model -------------------------------------------------------------------------
def _read_store(path: str | Path) -> list[dict[str, Any]]:
    from nesyro.bench.store import Store, StoreError

    try:
        store = Store(path, readonly=True)
    except StoreError as e:
        raise ViewError(str(e)) from None
    try:
        return store.rows(with_trace=True)
    except (sqlite3.DatabaseError, ValueError) as e:
        raise ViewError(f"{path}: cannot read its episodes ({e})") from None
    finally:
        store.close()


def _cell(text: str, ids: Sequence[int] | None = None, **data: Any) -> dict[str, Any]:
    out: dict[str, Any] = {"text": text, **data}
    if ids is not None:
        out["ids"] = list(ids)
    return out


def sweep_view_model(
    rows: Sequence[Mapping[str, Any]], name: str, plots: bool = True
) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the sweep's tables and episode list, {episode id: trace view model})."""
    from nesyro.agent.methods import METHODS
    from nesyro.bench.report import (
        LEVELS,
        SUMMARY_LEVELS,
        Group,
        _task_types,
        level_tables,
        summary_table,
    )

    by = ("method",)
    labels = {Group(m).label: m for m in {r["method"] for r in rows}}
    tables: list[dict[str, Any]] = []
    for env in sorted({r["env"] for r in rows}):
        env_rows = [r for r in rows if r["env"] == env]
        for table, tt in zip(level_tables(rows, env, by), _task_types(env_rows), strict=True):
            body = []
            for row in table.rows:
                label, source, *cells = row
                method = labels.get(label) if source == "ours" else None
                out_cells = [_cell(label), _cell(source)]
                for i, text in enumerate(cells):
                    lv = LEVELS[i // 2] if i < 2 * len(LEVELS) else None
                    ids = (
                        [
                            r["id"]
                            for r in env_rows
                            if r["task_type"] == tt
                            and r["method"] == method
                            and (lv is None or r["level"] == lv)
                        ]
                        if method
                        else None
                    )
                    out_cells.append(_cell(text, ids, level=lv))
                body.append(
                    {
                        "source": source,
                        "method": method or _paper_method(label),
                        "task_type": tt,
                        "cells": out_cells,
                    }
                )
            header = [{"text": h, "level": _level_of(h)} for h in table.header]
            tables.append(
                {
                    "key": table.key,
                    "title": table.title,
                    "note": table.note,
                    "env": env,
                    "task_type": tt,
                    "header": header,
                    "rows": body,
                }
            )
        table = summary_table(rows, env, by)
        body = []
        for row in table.rows:
            tt, label, source, *cells = row
            method = labels.get(label) if source == "ours" else None
            spec = METHODS.find(method) if method is not None else None
            upper = spec is not None and spec.upper_bound
            levels = ("complete",) if upper else SUMMARY_LEVELS
            ids = (
                [
                    r["id"]
                    for r in env_rows
                    if (tt == "Total" or r["task_type"] == tt)
                    and r["method"] == method
                    and r["level"] in levels
                ]
                if method
                else None
            )
            out_cells = [_cell(tt), _cell(label), _cell(source)]
            out_cells += [_cell(text, ids) for text in cells]
            body.append(
                {
                    "source": source,
                    "method": method or _paper_method(label),
                    "task_type": tt,
                    "cells": out_cells,
                }
            )
        tables.append(
            {
                "key": table.key,
                "title": table.title,
                "note": table.note,
                "env": env,
                "task_type": None,
                "header": [{"text": h} for h in table.header],
                "rows": body,
            }
        )
    episodes, traces = [], {}
    for r in rows:
        episodes.append(
            {
                k: r.get(k)
                for k in (
                    "id",
                    "method",
                    "env",
                    "task",
                    "task_type",
                    "level",
                    "seed",
                    "status",
                    "sr",
                    "gc",
                    "ia",
                    "probes",
                    "writer",
                    "csc_model",
                    "error",
                    "wall_seconds",
                )
            }
            | {"has_trace": r.get("trace") is not None}
        )
        if r.get("trace") is not None:
            try:
                traces[str(r["id"])] = trace_view_model(r["trace"], embed_stills=False)
            except ViewError as e:
                episodes[-1]["trace_error"] = str(e)
    order = {m: i for i, m in enumerate(_method_order())}
    methods = sorted({r["method"] for r in rows}, key=lambda m: (order.get(m, 99), m))
    data = {
        "name": name,
        "episodes": episodes,
        "tables": tables,
        "filters": {
            "method": methods,
            "task_type": _task_types(rows),
            "level": [lv for lv in LEVELS if any(r["level"] == lv for r in rows)],
            "status": sorted({r["status"] for r in rows}),
        },
        "errors": sum(r["status"] == "error" for r in rows),
        "plots": _plots(rows) if plots else [],
    }
    return data, traces


def _method_order() -> tuple[str, ...]:
    from nesyro.agent.methods import METHODS

    return METHODS.ids()


def _paper_method(label: str) -> str | None:
    from nesyro.agent.methods import METHODS

    return next((m.id for m in METHODS if m.paper_name == label), None)


def _level_of(header: str) -> str | None:
    from nesyro.bench.report import LEVEL_NAMES

    first = header.split(" ")[0]
    return next((lv for lv, name in LEVEL_NAMES.items() if name == first), None)


def _plots(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, str]]:
    """The report's plots (SR by level, IA), embedded as PNG data URIs."""
    import tempfile

    from nesyro.bench.report import plot_ia, plot_sr_by_level

    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for env in sorted({r["env"] for r in rows}):
            for title, fn in (("success rate by level", plot_sr_by_level), ("IA", plot_ia)):
                path = Path(tmp) / f"{len(out)}.png"
                try:
                    fn(rows, env, ("method",), path)
                except Exception as e:  # a plot is a bonus: never lose the page for it
                    out.append({"title": f"{env}: {title}", "error": str(e)})
                    continue
                out.append({"title": f"{env}: {title}", "src": _data_uri(str(path), None) or ""})
    return out


# -- rendering --------------------------------------------------------------------------------
@cache
def _env() -> Any:
    try:
        import jinja2
    except ImportError as e:  # a dependency of nesyro: only a broken install lacks it
        raise ViewError(f"the view needs Jinja2 ({e}); pip install jinja2") from None
    return jinja2.Environment(
        loader=jinja2.PackageLoader("nesyro.view", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        trim_blocks=True,
        lstrip_blocks=True,
    )


def _json_for_script(data: Any) -> str:
    """JSON safe inside ``<script type="application/json">`` (no ``</script>``)."""
    text = json.dumps(data, separators=(",", ":"), sort_keys=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def _assets() -> dict[str, str]:
    from importlib import resources

    root = resources.files("nesyro.view").joinpath("templates")
    return {
        "css": root.joinpath("view.css").read_text(encoding="utf-8"),
        "js": root.joinpath("view.js").read_text(encoding="utf-8"),
    }


def trace_page(
    trace: str | Path | Mapping[str, Any],
    *,
    base: Path | None = None,
) -> str:
    """One trace as a self-contained HTML page."""
    t = load_trace(trace)
    if base is None and isinstance(trace, (str, Path)) and Path(str(trace)).is_file():
        base = Path(str(trace)).resolve().parent
    vm = trace_view_model(t, base=base)
    h = vm["header"]
    title = f"{h.get('method')} · {h.get('task')} · {h.get('level')} · seed {h.get('seed')}"
    return (
        _env()
        .get_template("trace.html.j2")
        .render(title=title, data=_json_for_script(vm), **_assets())
    )


def sweep_page(db: str | Path, *, plots: bool = True, serve: bool = False) -> str:
    """A results database as a self-contained sweep browser."""
    rows = _read_store(db)
    if not rows:
        raise ViewError(f"{db}: a results database with no episodes in it")
    data, traces = sweep_view_model(rows, Path(db).name, plots=plots)
    data["served"] = serve
    return (
        _env()
        .get_template("sweep.html.j2")
        .render(
            title=f"nesyro sweep · {Path(db).name}",
            data=_json_for_script(data),
            traces=_json_for_script(traces),
            **_assets(),
        )
    )


def episode_page(db: str | Path, episode_id: int) -> str:
    """One stored episode's trace page (stills embedded), for ``--serve``."""
    from nesyro.bench.store import Store, StoreError

    try:
        with Store(db, readonly=True) as store:
            rows = store.rows({"id": int(episode_id)}, with_trace=True)
    except StoreError as e:
        raise ViewError(str(e)) from None
    if not rows or rows[0].get("trace") is None:
        raise ViewError(f"{db}: episode {episode_id} has no stored trace")
    return trace_page(rows[0]["trace"])


def write_page(source: str | Path, output: str | Path | None = None) -> Path:
    """Render a trace (JSON) or a results database (SQLite) to ``output`` (default: next to
    the input, ``.html``)."""
    src = Path(source)
    if not src.exists():
        raise ViewError(f"{src}: no such file")
    page = sweep_page(src) if is_sqlite(src) else trace_page(src)
    out = Path(output) if output else src.with_suffix(".html")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(page, encoding="utf-8")
    except OSError as e:
        raise ViewError(f"{out}: cannot write the page ({e})") from None
    return out

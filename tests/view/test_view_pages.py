"""The trace and sweep pages, opened in headless Chromium and checked from the DOM."""

from __future__ import annotations

import json
import sqlite3
import threading
from pathlib import Path
from typing import Any

import pytest

from nesyro.view.page import sweep_page, trace_page

pytestmark = pytest.mark.slow

EXPAND = "document.querySelectorAll('details').forEach(d => d.open = true)"


def walk(node: dict[str, Any] | None):
    if node is None:
        return
    yield node
    for p in node["probes"]:
        yield from walk(p["policy"])


def write(tmp_path: Path, name: str, html: str) -> Path:
    path = tmp_path / name
    path.write_text(html, encoding="utf-8")
    return path


def fmt(v: float | None) -> str:
    """The page's number format (view.js ``fmt``)."""
    if v is None:
        return "—"
    return str(int(v)) if float(v).is_integer() else f"{v:.3f}"


def assert_not_blank(png: Path) -> None:
    from matplotlib.image import imread

    img = imread(png)
    rgb = img[..., :3].reshape(-1, 3)
    assert rgb.shape[0] > 100_000, "screenshot too small"
    colours = {tuple((px * 255).astype(int)) for px in rgb[:: max(1, len(rgb) // 50_000)]}
    assert len(colours) > 20, f"screenshot looks blank ({len(colours)} colours)"
    assert rgb.std() > 0.05, "screenshot has no contrast"


# -- trace page -----------------------------------------------------------------------------
@pytest.fixture
def trace_file(tmp_path: Path, probe_trace: dict[str, Any]) -> Path:
    return write(tmp_path, "trace.html", trace_page(probe_trace))


def test_header_names_the_episode(page_of: Any, trace_file: Path, probe_trace: dict) -> None:
    page = page_of(trace_file)
    fields = page.eval_on_selector_all(
        "#episode-header .field",
        "els => Object.fromEntries(els.map(e => [e.dataset.field, "
        "e.querySelector('dd').textContent]))",
    )
    t = probe_trace
    assert fields["task"].startswith(t["task"])
    assert fields["level"] == t["level"] and fields["seed"] == str(t["seed"])
    assert fields["writer"] == t["writer"]
    assert fields["csc_model"] == (t["csc_model"] or "none")
    assert fields["ε"] == f"{t['epsilon']:.4f}"
    assert fields["lc_mode"] == t["lc_mode"]
    assert fields["csc_rule"] == (t.get("csc_rule") or "none")


def test_every_skill_appears_with_its_scores(
    page_of: Any, trace_file: Path, probe_trace: dict
) -> None:
    page = page_of(trace_file)
    dom = page.eval_on_selector_all(
        "li.skill",
        """els => els.map(e => ({
            call: e.dataset.call, index: Number(e.dataset.index),
            node: e.closest('.node').dataset.depth,
            csc: e.querySelector('[data-metric=csc] .value').textContent,
            lc: e.querySelector('[data-metric=lc] .value').textContent,
            nesyconf: e.querySelector('[data-metric=nesyconf] .value').textContent,
            visible: e.getClientRects().length > 0,
            decided: e.dataset.decidedBy}))""",
    )
    want = [
        {
            "call": v["call"],
            "index": v["index"],
            "node": str(n["depth"]),
            "csc": fmt(v["csc"]),
            "lc": "?" if v["lc"] is None else fmt(v["lc"]),
            "nesyconf": fmt(v["nesyconf"]),
            "visible": True,
            "decided": v["decided_by"] or "",
        }
        for n in walk(probe_trace["root"])
        for v in n["validations"]
    ]
    key = lambda d: (d["node"], d["index"], d["call"], d["nesyconf"], d["csc"])  # noqa: E731
    assert sorted(dom, key=key) == sorted(want, key=key)
    assert any(v["csc"] != "—" for v in dom), "the fixture should carry CSC values"
    # ε is drawn on every bar
    assert page.locator(".score .eps").count() == 3 * len(want)


def test_probes_are_nested_under_the_skill_that_triggered_them(
    page_of: Any, trace_file: Path, probe_trace: dict
) -> None:
    page = page_of(trace_file)
    probes = page.eval_on_selector_all(
        ".node[data-kind=probe]",
        """els => els.map(e => {
            const skill = e.parentElement.closest('li.skill');
            return {goal: e.querySelector(':scope > summary .goal').textContent,
                    at: skill ? Number(skill.dataset.index) : null,
                    passed: skill ? skill.dataset.passed : null,
                    parentDepth: Number(e.parentElement.closest('.node').dataset.depth),
                    depth: Number(e.dataset.depth)};
        })""",
    )
    want = [
        {
            "goal": p["policy"]["goal"],
            "at": p["at"],
            "passed": "false",
            "parentDepth": n["depth"],
            "depth": n["depth"] + 1,
        }
        for n in walk(probe_trace["root"])
        for p in n["probes"]
    ]
    assert probes == want and probes


def test_refinements_show_their_frozen_prefix(
    page_of: Any, trace_file: Path, probe_trace: dict
) -> None:
    page = page_of(trace_file)
    refs = page.eval_on_selector_all(
        ".node[data-depth='0'] > .timeline > .pass",
        "els => els.map(e => ({frozen: e.querySelector('.frozen-prefix')?.dataset.frozen, "
        "title: e.querySelector('summary').textContent}))",
    )
    n_refs = len(probe_trace["root"]["refinements"])
    assert len(refs) == 1 + n_refs
    assert refs[0]["frozen"] is None
    for r, n in zip(refs[1:], probe_trace["root"]["refinements"], strict=True):
        assert r["frozen"] == str(n) and f"refinement from call {n}" in r["title"]


def test_a_closed_loops_re_entries_show_their_surprise_and_their_policy(
    page_of: Any, tmp_path: Path, view_planner: Any
) -> None:
    from nesyro.agent.build import make_agent
    from nesyro.envs.registry import make
    from nesyro.offline.writer import OfflineWriter

    agent = make_agent("nesyro-closed-no-csc", writer=OfflineWriter(view_planner),
                       planner=view_planner, csc=None)  # fmt: skip
    data = None
    for seed in range(1000, 1012):  # actuation noise makes an action fail, so it re-enters
        t = agent.run(make("tabletop"), "relocation-tomatoes", "complete", seed, 0.35)
        if t.root is not None and t.root.replans:
            data = json.loads(t.dumps())
            break
    assert data is not None, "no episode re-entered"
    page = page_of(write(tmp_path, "closed.html", trace_page(data)))
    shown = page.eval_on_selector_all(
        ".replan",
        """els => els.map(e => ({at: Number(e.dataset.at),
            surprise: e.querySelector('.surprise-text').textContent,
            kind: e.querySelector(':scope > .node').dataset.kind}))""",
    )
    assert shown == [
        {"at": r["at"], "surprise": r["surprise"], "kind": "main"} for r in data["root"]["replans"]
    ]


def test_trajectory_lists_what_each_step_observed(
    page_of: Any, trace_file: Path, probe_trace: dict
) -> None:
    page = page_of(trace_file)
    steps = page.eval_on_selector_all(
        "#trajectory li.step",
        "els => els.map(e => [e.dataset.call, e.querySelector('.observed').textContent, "
        "e.classList.contains('probe')])",
    )
    assert steps == [[s["call"], s["message"], s["probe"]] for s in probe_trace["trajectory"]]


def test_toggles_change_what_is_visible(page_of: Any, trace_file: Path) -> None:
    page = page_of(trace_file)
    truth = page.locator("#hidden-truth")
    assert not truth.is_visible()
    page.click("#toggle-truth")
    assert truth.is_visible() and "is_a(die_3, die)" in truth.inner_text()
    page.click("#toggle-truth")
    assert not truth.is_visible()
    probe = page.locator(".node[data-kind=probe]").first
    inner = probe.locator(":scope > .timeline")
    assert inner.is_visible()
    probe.locator(":scope > summary").click()
    assert not inner.is_visible()
    probe.locator(":scope > summary").click()
    assert inner.is_visible()
    spec = page.locator("details.spec pre").first
    assert not spec.is_visible()
    page.locator("details.spec > summary").first.click()
    assert spec.is_visible()


def test_keyboard_navigation(page_of: Any, trace_file: Path) -> None:
    page = page_of(trace_file)
    page.keyboard.press("j")
    first = page.evaluate("document.activeElement.tagName + ':' + document.activeElement.className")
    assert first == "SUMMARY:nav"
    page.keyboard.press("j")
    page.keyboard.press("j")
    focused_text = page.evaluate("document.activeElement.textContent")
    page.keyboard.press("k")
    assert page.evaluate("document.activeElement.textContent") != focused_text
    page.keyboard.press("Enter")  # closes the focused section
    assert page.evaluate("document.activeElement.parentElement.open") is False
    page.keyboard.press("c")
    assert page.locator("li.skill").first.is_visible() is False
    page.keyboard.press("e")
    assert page.locator("li.skill").first.is_visible()
    page.keyboard.press("h")
    assert page.locator("#hidden-truth").is_visible()


def test_verification_feedback_highlights_the_faulty_lines(page_of: Any, tmp_path: Path) -> None:
    trace = {
        "schema": "nesyro.trace/1", "method": "lemur", "env": "tabletop",
        "task": "interaction-one", "task_type": "Object Interaction", "level": "high", "seed": 0,
        "instruction": "Open a drawer", "writer": "offline", "csc_model": None,
        "epsilon": None, "lc_mode": None, "trajectory": [], "status": "ok", "error": "",
        "root": {
            "kind": "main", "goal": "Open a drawer", "depth": 0, "status": "verification_failed",
            "reason": "", "code": "", "calls": [], "executed": [], "validations": [],
            "probes": [], "refinements": [],
            "rounds": [{
                "attempt": 0, "code": "# Open a drawer\nopen_drawer(drawer_bottom)\n",
                "spec": "{}", "ok": False, "writer": "offline", "frozen": 0,
                "feedback": "- call 0 `open_drawer(drawer_bottom)` (line 2) is unsafe",
            }],
        },
    }  # fmt: skip
    page = page_of(write(tmp_path, "z3.html", trace_page(trace)))
    assert page.eval_on_selector_all(".round .line.core", "els => els.map(e => e.dataset.line)")
    core = page.locator(".round .line.core").inner_text().strip()
    assert core.endswith("open_drawer(drawer_bottom)")
    assert "is unsafe" in page.locator(".round pre.feedback").inner_text()


def test_error_trace_and_stills(
    page_of: Any, tmp_path: Path, error_trace: dict, probe_trace: dict
) -> None:
    page = page_of(write(tmp_path, "error.html", trace_page(error_trace)))
    assert page.locator("#episode-error").inner_text() == f"error: {error_trace['error']}"
    # A still (as a MuJoCo run writes per skill) is embedded, not linked.
    from matplotlib.figure import Figure

    fig = Figure(figsize=(2, 1.5))
    fig.subplots().plot([0, 1], [1, 0])
    png = tmp_path / "still_0.png"
    fig.savefig(png)
    t = json.loads(json.dumps(probe_trace))
    t["trajectory"][0]["still"] = str(png)
    path = write(tmp_path, "stills.html", trace_page(t))
    png.unlink()  # the page must not need the file any more
    page = page_of(path)
    img = page.locator("#trajectory img.still")
    assert img.count() == 1
    assert img.get_attribute("src").startswith("data:image/png;base64,")
    assert page.evaluate("document.querySelector('#trajectory img.still').naturalWidth") > 0


def test_readable_at_desktop_and_phone_width_and_screenshots(
    page_of: Any, trace_file: Path, tmp_path: Path
) -> None:
    for width, height in ((1280, 800), (390, 844)):
        page = page_of(trace_file, width, height)
        overflow = page.evaluate("document.documentElement.scrollWidth")
        assert overflow <= width, f"horizontal scroll at {width}px ({overflow}px wide)"
        shot = tmp_path / f"trace_{width}.png"
        page.screenshot(path=str(shot), full_page=True)
        assert_not_blank(shot)


def test_page_is_self_contained(trace_file: Path) -> None:
    html = trace_file.read_text(encoding="utf-8")
    for needle in ("http://", "https://", "<link", 'src="//'):
        assert needle not in html.replace("http://www.w3.org", "")


# -- sweep page -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def sweep_file(sweep_db: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write(tmp_path_factory.mktemp("sweep_page"), "sweep.html", sweep_page(sweep_db))


def db_count(db: Path, where: str, args: tuple[Any, ...]) -> int:
    with sqlite3.connect(db) as c:
        return c.execute(f"SELECT COUNT(*) FROM episodes WHERE {where}", args).fetchone()[0]


def test_sweep_cell_counts_match_the_database(
    page_of: Any, sweep_file: Path, sweep_db: Path
) -> None:
    page = page_of(sweep_file)
    cells = page.eval_on_selector_all(
        "td.cell",
        """els => els.map(e => ({count: Number(e.dataset.count), level: e.dataset.level,
            ids: e.dataset.ids, method: e.closest('tr').dataset.method,
            tt: e.closest('tr').dataset.taskType, key: e.closest('table').dataset.key,
            column: e.closest('table').querySelectorAll('th')[e.cellIndex].textContent,
            shown: e.querySelector('.count').textContent}))""",
    )
    assert cells
    checked = 0
    for c in cells:
        assert c["shown"] == f"n={c['count']}"
        assert c["count"] == (len(c["ids"].split(",")) if c["ids"] else 0)
        if c["key"].startswith("table2/"):
            where, args = "method = ? AND task_type = ?", (c["method"], c["tt"])
            if c["level"]:
                where, args = where + " AND level = ?", (*args, c["level"])
        else:
            levels = ("complete",) if c["method"] == "nesyro-complete" else ("high", "low")
            where = f"method = ? AND level IN ({','.join('?' * len(levels))})"
            args = (c["method"], *levels)
            if c["tt"] != "Total":
                where, args = where + " AND task_type = ?", (*args, c["tt"])
        assert c["count"] == db_count(sweep_db, where, args), c
        checked += 1
    # the cells of ours: 2 methods x 2 task types x (8 level cells + episodes) + summary
    assert checked >= 2 * 2 * 9


def test_sweep_cell_lists_its_episodes_and_opens_a_trace(
    page_of: Any, sweep_file: Path, sweep_db: Path
) -> None:
    page = page_of(sweep_file)
    cell = page.locator(
        "table[data-key='table2/tabletop/Long-Horizon'] tr[data-method=nesyro] "
        "td.cell[data-level=high]"
    ).first
    n = int(cell.get_attribute("data-count"))
    ids = cell.get_attribute("data-ids").split(",")
    cell.locator("button").click()
    items = page.locator("#episode-list li.episode-item")
    assert items.count() == n
    assert [items.nth(i).get_attribute("data-id") for i in range(n)] == ids
    items.first.locator("button.episode-link").click()
    view = page.locator("#trace-view")
    assert view.is_visible() and not page.locator("#sweep-view").is_visible()
    with sqlite3.connect(sweep_db) as c:
        blob = c.execute("SELECT trace FROM episodes WHERE id = ?", (int(ids[0]),)).fetchone()[0]
    import zlib

    trace = json.loads(zlib.decompress(blob))
    want = sum(len(nd["validations"]) for nd in walk(trace["root"]))
    assert page.locator("#trace-view li.skill").count() == want
    assert page.locator("#trace-view #episode-header [data-field=seed] dd").inner_text() == str(
        trace["seed"]
    )
    page.keyboard.press("Escape")
    assert page.locator("#sweep-view").is_visible() and not view.is_visible()


def test_sweep_filters(page_of: Any, sweep_file: Path, sweep_db: Path) -> None:
    page = page_of(sweep_file)
    absent = page.locator("th[data-level=complete]").first  # no episode at Complete
    assert not absent.is_visible()
    page.check("#filter-all-levels")
    assert absent.is_visible()
    page.uncheck("#filter-all-levels")
    assert not absent.is_visible()
    page.select_option("#filter-method", "cap")
    items = page.locator("#episode-list li.episode-item")
    assert items.count() == db_count(sweep_db, "method = ?", ("cap",))
    rows = page.eval_on_selector_all(
        "tr[data-method]",
        "els => els.filter(e => e.getClientRects().length).map(e => e.dataset.method)",
    )
    assert set(rows) == {"cap"}
    page.select_option("#filter-level", "low")
    assert items.count() == db_count(sweep_db, "method = ? AND level = ?", ("cap", "low"))
    assert not page.locator("th[data-level=high]").first.is_visible()
    page.select_option("#filter-method", "")
    page.select_option("#filter-level", "")
    page.select_option("#filter-status", "error")
    assert items.count() == db_count(sweep_db, "status = 'error'", ()) == 1
    items.first.locator("button.episode-link").click()
    assert "no stored trace" in page.locator("#trace-view #episode-error").inner_text()
    page.click("#back")
    page.select_option("#filter-status", "")
    page.select_option("#filter-task-type", "Long-Horizon")
    assert items.count() == db_count(sweep_db, "task_type = ?", ("Long-Horizon",))
    visible_tables = page.eval_on_selector_all(
        ".table-wrap", "els => els.filter(e => !e.hidden).map(e => e.dataset.key)"
    )
    assert "table2/tabletop/Object Interaction" not in visible_tables


def test_sweep_paper_rows_beside_ours_and_screenshot(
    page_of: Any, sweep_file: Path, tmp_path: Path
) -> None:
    page = page_of(sweep_file)
    sources = page.eval_on_selector_all(
        "table[data-key='table2/tabletop/Long-Horizon'] tbody tr",
        "els => els.map(e => [e.dataset.method, e.dataset.source])",
    )
    assert sources == [["cap", "ours"], ["cap", "paper"], ["nesyro", "ours"], ["nesyro", "paper"]]
    shot = tmp_path / "sweep.png"
    page.screenshot(path=str(shot), full_page=True)
    assert_not_blank(shot)
    phone = page_of(sweep_file, 390, 844)
    assert phone.evaluate("document.documentElement.scrollWidth") <= 390


def test_serve_sweep_and_episode_pages(page_of: Any, sweep_db: Path) -> None:
    from nesyro.view.serve import make_server

    server = make_server(sweep_db, port=0, plots=False)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        url = f"http://127.0.0.1:{server.server_address[1]}/"
        page = page_of(url)
        link = page.locator("#episode-list li[data-method=nesyro]:not(.bad) a").first
        href = link.get_attribute("href")
        assert href.startswith("episode/")
        episode = page_of(url + href)
        assert episode.locator("#episode-header").is_visible()
        assert episode.locator("li.skill").count() > 0
        # a bookmarkable episode inside the sweep page
        first_id = page.locator("#episode-list li.episode-item").first.get_attribute("data-id")
        page.goto(url + f"#episode={first_id}")
        page.reload()
        page.wait_for_selector("body[data-ready=true]")
        assert page.locator("#trace-view").is_visible()
    finally:
        server.shutdown()
        server.server_close()

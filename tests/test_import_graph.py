"""The package's import graph, read from the source with ``ast`` (nothing is imported): no
import circles, and the layers the architecture promises.

Two graphs are built over every module under ``nesyro/``:

* the *runtime* graph: imports that run when a module is imported — module level, inside
  top-level ``if``/``try``/``with`` blocks and class bodies, but not under
  ``if TYPE_CHECKING:`` and not inside functions. Importing ``a.b.c`` also runs ``a`` and
  ``a.b``, so those packages are edges too (except the importer's own packages, which are
  already being imported). A circle here can break an import order.
* the *full* graph: the runtime graph plus imports inside functions (lazy ones) and under
  ``TYPE_CHECKING``. A lazy import still is a dependency, so the layer rules use this one,
  and the core (``nesyro.symbolic``, ``nesyro.policy``) must be free of circles in it too.

``from pkg import name`` is an edge to ``pkg.name`` when that is a module, else to ``pkg``.
Imports by string (``importlib``, entry points) are not seen: they are how plug-ins are
found, and they are not a layering arrow.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "nesyro"

Graph = Mapping[str, frozenset[str]]

#: Edges that belong to another helper's unfinished move (issue #13); excluded from the
#: checks below and tested on their own (``test_pending_edge_is_gone``, non-strict xfail) so
#: that they show up, and pass, once the move is done. Empty when every move is done.
PENDING: dict[tuple[str, str], str] = {}


@dataclass(frozen=True)
class Module:
    """One module: its dotted name, its path, and whether it is a package ``__init__``."""

    name: str
    path: Path
    is_package: bool


@dataclass
class Imports:
    """The nesyro modules one module imports, split by when they are imported."""

    runtime: set[str] = field(default_factory=set)
    lazy: set[str] = field(default_factory=set)


def modules(package: Path = PACKAGE) -> dict[str, Module]:
    """Every module of the package, by dotted name."""
    out: dict[str, Module] = {}
    for path in sorted(package.rglob("*.py")):
        rel = path.relative_to(package.parent).with_suffix("")
        parts = rel.parts
        is_package = parts[-1] == "__init__"
        if is_package:
            parts = parts[:-1]
        out[".".join(parts)] = Module(".".join(parts), path, is_package)
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(tree: ast.Module) -> Iterator[tuple[ast.Import | ast.ImportFrom, bool]]:
    """Every import statement with whether it runs at import time."""

    def walk(nodes: Iterable[ast.stmt], runtime: bool) -> Iterator[tuple[ast.stmt, bool]]:
        for node in nodes:
            if isinstance(node, ast.Import | ast.ImportFrom):
                yield node, runtime
            elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                yield from walk(node.body, False)
            elif isinstance(node, ast.If):
                yield from walk(node.body, runtime and not _is_type_checking(node.test))
                yield from walk(node.orelse, runtime)
            else:  # class bodies, loops, with, try, match: run when the module runs
                for name in ("body", "orelse", "finalbody"):
                    yield from walk(getattr(node, name, None) or [], runtime)
                for inner in (*getattr(node, "handlers", ()), *getattr(node, "cases", ())):
                    yield from walk(inner.body, runtime)

    for node, runtime in walk(tree.body, True):
        assert isinstance(node, ast.Import | ast.ImportFrom)
        yield node, runtime


def _ancestors(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def resolve(
    module: Module, node: ast.Import | ast.ImportFrom, known: Mapping[str, Module]
) -> set[str]:
    """The nesyro modules one import statement runs."""
    targets: list[str] = []
    if isinstance(node, ast.Import):
        targets = [a.name for a in node.names]
    else:
        if node.level:
            base = module.name.split(".")
            if not module.is_package:
                base = base[:-1]
            base = base[: len(base) - (node.level - 1)]
            stem = ".".join([*base, *([node.module] if node.module else [])])
        else:
            stem = node.module or ""
        targets = [stem]
        targets += [f"{stem}.{a.name}" for a in node.names if f"{stem}.{a.name}" in known]
    own = set(_ancestors(module.name)) | {module.name}
    out: set[str] = set()
    for t in targets:
        # the deepest known module named by the import, and the packages it runs first
        while t and t not in known:
            t = t.rpartition(".")[0]
        if not t:
            continue
        out |= {p for p in [*_ancestors(t), t] if p in known and p not in own}
    return out


def import_table(package: Path = PACKAGE) -> dict[str, Imports]:
    known = modules(package)
    table: dict[str, Imports] = {}
    for name, module in known.items():
        tree = ast.parse(module.path.read_text(encoding="utf-8"), str(module.path))
        entry = Imports()
        for node, runtime in _imports(tree):
            (entry.runtime if runtime else entry.lazy).update(resolve(module, node, known))
        entry.lazy -= entry.runtime
        table[name] = entry
    return table


def graphs(package: Path = PACKAGE) -> tuple[Graph, Graph]:
    """(runtime graph, full graph), without the pending edges."""
    table = import_table(package)

    def keep(src: str, targets: Iterable[str]) -> frozenset[str]:
        return frozenset(t for t in targets if (src, t) not in PENDING)

    runtime = {m: keep(m, i.runtime) for m, i in table.items()}
    full = {m: keep(m, i.runtime | i.lazy) for m, i in table.items()}
    return runtime, full


def cycles(graph: Graph) -> list[list[str]]:
    """One circle per strongly connected component with more than one module (Tarjan),
    written ``a -> b -> ... -> a``."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []
    counter = 0

    def connect(v: str) -> None:
        nonlocal counter
        # iterative Tarjan: the package is deep enough to make recursion a worry
        work = [(v, iter(sorted(graph.get(v, ()))))]
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on_stack.add(v)
        while work:
            node, children = work[-1]
            for w in children:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                    break
                if w in on_stack:
                    low[node] = min(low[node], index[w])
            else:
                work.pop()
                if work:
                    parent = work[-1][0]
                    low[parent] = min(low[parent], low[node])
                if low[node] == index[node]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == node:
                            break
                    if len(comp) > 1 or node in graph.get(node, ()):
                        components.append(comp)

    for v in sorted(graph):
        if v not in index:
            connect(v)
    return [_circle(graph, set(c)) for c in components]


def _circle(graph: Graph, component: set[str]) -> list[str]:
    """A shortest circle through the component's first module, by breadth-first search."""
    start = min(component)
    parents: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph.get(v, ())):
                if w == start:
                    path = [v]
                    while path[-1] != start:
                        path.append(parents[path[-1]])
                    return [*reversed(path), start]
                if w in component and w not in parents:
                    parents[w] = v
                    nxt.append(w)
        frontier = nxt
    raise AssertionError(f"no circle through {start}")  # pragma: no cover


def _show(circles: list[list[str]]) -> str:
    return "\n".join(" -> ".join(c) for c in circles)


def _within(name: str, prefixes: Iterable[str]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def violations(graph: Graph, sources: Iterable[str], forbidden: Iterable[str]) -> list[str]:
    """``src -> dst`` for every edge from a module under ``sources`` into ``forbidden``."""
    sources, forbidden = tuple(sources), tuple(forbidden)
    return [
        f"{src} -> {dst}"
        for src in sorted(graph)
        if _within(src, sources)
        for dst in sorted(graph[src])
        if _within(dst, forbidden) and not _within(src, forbidden)
    ]


RUNTIME, FULL = graphs()
CORE = ("nesyro.symbolic", "nesyro.policy")
HOUSEHOLD = "nesyro.domains.household"
ABOVE_CORE = tuple(
    f"nesyro.{p}" for p in ("envs", "agent", "llm", "offline", "bench", "cli", "domains", "view")
)


# -- the reader itself ---------------------------------------------------------------------
def test_the_reader_finds_circles_and_resolves_every_import_form(tmp_path: Path) -> None:
    """On a made-up package: relative and absolute imports, submodules named by ``from``,
    lazy and TYPE_CHECKING imports kept apart, and a circle reported as a path."""
    pkg = tmp_path / "nesyro"
    (pkg / "a").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a" / "__init__.py").write_text("from nesyro.a import x\n")
    (pkg / "a" / "x.py").write_text("from . import y\n")
    (pkg / "a" / "y.py").write_text(
        "from typing import TYPE_CHECKING\n"
        "import nesyro.b\n"
        "if TYPE_CHECKING:\n    from nesyro.c import Thing\n"
        "def later():\n    from nesyro.a.x import f\n"
    )
    (pkg / "b.py").write_text("try:\n    from .a.x import g\nexcept ImportError:\n    pass\n")
    (pkg / "c.py").write_text("class K:\n    import nesyro.b as b\n")
    table = import_table(pkg)
    assert table["nesyro.a"].runtime == {"nesyro.a.x"}
    assert table["nesyro.a.x"].runtime == {"nesyro.a.y"}
    assert table["nesyro.a.y"].runtime == {"nesyro.b"}
    assert table["nesyro.a.y"].lazy == {"nesyro.c", "nesyro.a.x"}
    assert table["nesyro.b"].runtime == {"nesyro.a", "nesyro.a.x"}
    assert table["nesyro.c"].runtime == {"nesyro.b"}
    runtime = {m: frozenset(i.runtime) for m, i in table.items()}
    found = cycles(runtime)
    assert len(found) == 1
    circle = found[0]
    assert circle[0] == circle[-1] == "nesyro.a"
    assert set(circle) == {"nesyro.a", "nesyro.a.x", "nesyro.a.y", "nesyro.b"}
    assert cycles({"p": frozenset({"q"}), "q": frozenset()}) == []


def test_the_package_is_read_whole() -> None:
    """The graph covers the real package (a wrong root would make every check vacuous)."""
    assert {"nesyro.symbolic.domain", "nesyro.policy.parse", "nesyro.llm.chat"} <= RUNTIME.keys()
    assert "nesyro.symbolic.atoms" in RUNTIME["nesyro.symbolic.domain"]


# -- circles -------------------------------------------------------------------------------
def test_no_import_circle() -> None:
    found = cycles(RUNTIME)
    assert not found, "import circles:\n" + _show(found)


def test_no_circle_even_through_lazy_imports() -> None:
    """A lazy import that closes a circle hides it from the import order, not from the
    design: modules that need each other are one module, or want a third below both."""
    found = cycles(FULL)
    assert not found, "import circles (lazy imports included):\n" + _show(found)


# -- layers --------------------------------------------------------------------------------
def test_the_core_imports_no_layer_above_it() -> None:
    bad = violations(FULL, CORE, ABOVE_CORE)
    assert not bad, "the core imports upwards:\n" + "\n".join(bad)


def test_only_the_household_domain_imports_itself() -> None:
    bad = violations(FULL, ["nesyro"], [HOUSEHOLD])
    assert not bad, "generic code imports the household domain:\n" + "\n".join(bad)


def test_llm_imports_no_agent_bench_or_cli() -> None:
    bad = violations(FULL, ["nesyro.llm"], ["nesyro.agent", "nesyro.bench", "nesyro.cli"])
    assert not bad, "nesyro.llm imports upwards:\n" + "\n".join(bad)


@pytest.mark.parametrize(
    ("edge", "owner"),
    [
        pytest.param(e, o, marks=pytest.mark.xfail(strict=False, reason=o))
        for e, o in PENDING.items()
    ]
    or [pytest.param(("", ""), "", marks=pytest.mark.skip(reason="no pending edge"))],
    ids=lambda v: " -> ".join(v) if isinstance(v, tuple) else None,
)
def test_pending_edge_is_gone(edge: tuple[str, str], owner: str) -> None:
    """An edge another helper's move will remove; passes (XPASS) once it is gone."""
    src, dst = edge
    table = import_table()
    assert dst not in table[src].runtime | table[src].lazy, f"{src} -> {dst} ({owner})"

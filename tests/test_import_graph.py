"""The package's import graph, read from the source with ``ast`` (nothing is imported): no
import circles, and the layers the architecture promises.

Every import of every module under ``nesyro/`` is read as one of three kinds:

* *runtime*: it runs when the module is imported — module level, inside top-level
  ``if``/``try``/``with`` blocks and class bodies. Importing ``a.b.c`` also runs ``a`` and
  ``a.b``, so those packages are edges too (except the importer's own packages, which are
  already being imported). A circle of these can break an import order.
* *lazy*: inside a function. It hides a circle from the import order, not from the design,
  so the strict circle check counts these too.
* *typing*: under ``if TYPE_CHECKING:``. Never run; a circle closed only by annotations costs
  nothing at import, but it is still two modules that name each other, so the strictest
  circle check counts these too; and a dependency is a dependency: the layer rules count all
  three kinds.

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
    """The nesyro modules one module imports, by kind (see the module docstring)."""

    runtime: set[str] = field(default_factory=set)
    lazy: set[str] = field(default_factory=set)
    typing: set[str] = field(default_factory=set)

    def all(self) -> set[str]:
        return self.runtime | self.lazy | self.typing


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


Kind = str  # "runtime" | "lazy" | "typing"


def _imports(tree: ast.Module) -> Iterator[tuple[ast.Import | ast.ImportFrom, Kind]]:
    """Every import statement with its kind."""

    def walk(nodes: Iterable[ast.stmt], kind: Kind) -> Iterator[tuple[ast.stmt, Kind]]:
        for node in nodes:
            if isinstance(node, ast.Import | ast.ImportFrom):
                yield node, kind
            elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                yield from walk(node.body, "typing" if kind == "typing" else "lazy")
            elif isinstance(node, ast.If) and _is_type_checking(node.test):
                yield from walk(node.body, "typing")
                yield from walk(node.orelse, kind)
            else:  # class bodies, if, loops, with, try, match: run when their block runs
                for name in ("body", "orelse", "finalbody"):
                    yield from walk(getattr(node, name, None) or [], kind)
                for inner in (*getattr(node, "handlers", ()), *getattr(node, "cases", ())):
                    yield from walk(inner.body, kind)

    for node, kind in walk(tree.body, "runtime"):
        assert isinstance(node, ast.Import | ast.ImportFrom)
        yield node, kind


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
        for node, kind in _imports(tree):
            getattr(entry, kind).update(resolve(module, node, known))
        entry.lazy -= entry.runtime
        entry.typing -= entry.runtime | entry.lazy
        table[name] = entry
    return table


def graphs(package: Path = PACKAGE) -> tuple[Graph, Graph, Graph]:
    """(runtime, runtime + lazy, every import), each without the pending edges."""
    table = import_table(package)

    def keep(src: str, targets: Iterable[str]) -> frozenset[str]:
        return frozenset(t for t in targets if (src, t) not in PENDING)

    runtime = {m: keep(m, i.runtime) for m, i in table.items()}
    code = {m: keep(m, i.runtime | i.lazy) for m, i in table.items()}
    full = {m: keep(m, i.all()) for m, i in table.items()}
    return runtime, code, full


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


RUNTIME, CODE, FULL = graphs()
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
    assert table["nesyro.a.y"].lazy == {"nesyro.a.x"}
    assert table["nesyro.a.y"].typing == {"nesyro.c"}
    assert table["nesyro.b"].runtime == {"nesyro.a", "nesyro.a.x"}
    assert table["nesyro.c"].runtime == {"nesyro.b"}
    runtime = {m: frozenset(i.runtime) for m, i in table.items()}
    found = cycles(runtime)
    assert len(found) == 1
    circle = found[0]
    assert circle[0] == circle[-1] == "nesyro.a"
    assert set(circle) == {"nesyro.a", "nesyro.a.x", "nesyro.a.y", "nesyro.b"}
    assert cycles({"p": frozenset({"q"}), "q": frozenset()}) == []


def test_a_layer_rule_names_each_offending_edge() -> None:
    graph = {
        "nesyro.symbolic.x": frozenset({"nesyro.envs.y", "nesyro.symbolic.z"}),
        "nesyro.domains.household.a": frozenset({"nesyro.domains.household.b"}),
        "nesyro.envs.y": frozenset({"nesyro.domains.household.a"}),
    }
    assert violations(graph, CORE, ABOVE_CORE) == ["nesyro.symbolic.x -> nesyro.envs.y"]
    assert violations(graph, ["nesyro"], [HOUSEHOLD]) == [
        "nesyro.envs.y -> nesyro.domains.household.a"
    ]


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
    found = cycles(CODE)
    assert not found, "import circles (lazy imports included):\n" + _show(found)


def test_no_circle_even_through_typing_imports() -> None:
    """A circle closed only by annotations never runs, but it is still two modules that name
    each other: the shared type belongs in a module below both (``agent/config.py``)."""
    found = cycles(FULL)
    assert not found, "import circles (typing imports included):\n" + _show(found)


# -- layers --------------------------------------------------------------------------------
#: (modules, what they must not import, why). Every import kind counts (lazy, typing too).
LAYERS = [
    pytest.param(
        CORE,
        ABOVE_CORE,
        "the core (symbolic reasoning, policy code) stands on nothing above it",
        id="core",
    ),
    pytest.param(
        ("nesyro",),
        (HOUSEHOLD,),
        "a domain is a plug-in: only the household package itself names it (the rest finds "
        "it through its entry point)",
        id="household-is-a-plug-in",
    ),
    pytest.param(
        ("nesyro",),
        ("nesyro.domains.warehouse",),
        "the example domain is a plug-in: deleting its folder and entry-point line removes it, "
        "so nothing outside it may name it",
        id="warehouse-is-a-plug-in",
    ),
    pytest.param(
        ("nesyro.llm",),
        ("nesyro.agent", "nesyro.bench", "nesyro.cli", "nesyro.offline", "nesyro.domains"),
        "model backends serve the agent, they do not drive it; which writer runs (the offline "
        "one or a model) is chosen above them, in agent/backends.py",
        id="llm",
    ),
    pytest.param(
        ("nesyro.offline",),
        ("nesyro.llm", "nesyro.agent", "nesyro.bench", "nesyro.cli", "nesyro.domains"),
        "the offline writer is a writer like the LLM one, for any domain: it knows the "
        "writer protocol, not the LLM layer or a particular domain",
        id="offline",
    ),
    pytest.param(
        ("nesyro.envs",),
        (
            "nesyro.agent",
            "nesyro.llm",
            "nesyro.offline",
            "nesyro.bench",
            "nesyro.cli",
            "nesyro.domains",
            "nesyro.view",
        ),
        "the generic environment layer knows domains only through the symbolic model",
        id="envs",
    ),
]


@pytest.mark.parametrize(("sources", "forbidden", "why"), LAYERS)
def test_layers(sources: tuple[str, ...], forbidden: tuple[str, ...], why: str) -> None:
    bad = violations(FULL, sources, forbidden)
    assert not bad, f"{why}; but:\n" + "\n".join(bad)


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
    assert dst not in table[src].all(), f"{src} -> {dst} ({owner})"

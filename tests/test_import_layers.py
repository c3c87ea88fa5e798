"""The import-layer contract, checked on the real import graph (docs/design.md §3: the method never sees
ground truth; the core is one house with the simulator and the integrations outside it).

Every module of the three source folders is parsed with ``ast``, under its installed name (``skilladapt``,
``skilladapt.sim`` from ``sim/``, ``skilladapt.integrations`` from ``integrations/``), and each import is
resolved to the module it loads. The rules:

* the core (everything under ``skilladapt/``) never imports ``skilladapt.sim`` or
  ``skilladapt.integrations``, at module level, inside a function or under ``TYPE_CHECKING``;
* ``skilladapt.safety`` never imports ``skilladapt.adaptation`` (the guard checks what the adapter sends;
  it cannot depend on it);
* ``skilladapt.geometry`` imports nothing of skilladapt but ``skilladapt.errors`` and ``skilladapt.types``
  (and itself);
* no import cycle among the core's modules through module-level imports (those run when a module is
  imported; ``TYPE_CHECKING`` blocks do not). Imports inside functions run later and do not deadlock an
  import, but a cycle closed by one is still a knot in the layering: those are listed by their own test.
  No module-level cycle in the simulator or the integrations either;
* the tests import the code under its installed names only, never ``sim.x``, ``integrations.x`` or
  ``tests.x`` (tests/conftest.py keeps the repository root off ``sys.path`` for the same reason);
* mypy checks the three packages under those names (pyproject's [tool.mypy] and scripts/mypy_layout/).
"""

from __future__ import annotations

import ast
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# installed name -> folder (setup.py package_dir)
FOLDERS = {
    "skilladapt": ROOT / "skilladapt",
    "skilladapt.sim": ROOT / "sim",
    "skilladapt.integrations": ROOT / "integrations",
}
CORE = "skilladapt"
OUTSIDE_CORE = ("skilladapt.sim", "skilladapt.integrations")


@dataclass(frozen=True)
class Edge:
    src: str  # importing module
    dst: str  # imported module (the deepest known module the statement loads)
    line: int
    deferred: bool  # inside a function: runs when called, not at import
    typing_only: bool  # under `if TYPE_CHECKING:`: never runs


def _module_names() -> dict[str, Path]:
    """Every module of the three folders under its installed name (packages by their ``__init__``)."""
    out: dict[str, Path] = {}
    for pkg, folder in FOLDERS.items():
        for path in sorted(folder.rglob("*.py")):
            rel = path.relative_to(folder).with_suffix("").parts
            if "__pycache__" in rel:
                continue
            if rel[-1] == "__init__":
                rel = rel[:-1]
            out[".".join((pkg, *rel))] = path
    return out


MODULES = _module_names()
_RAW_ALIASES = {"sim": "skilladapt.sim", "integrations": "skilladapt.integrations"}


def _normalise(name: str) -> str:
    """``sim.x`` / ``integrations.x`` (the folder names, never importable when installed) count as the package."""
    head, _, rest = name.partition(".")
    if head in _RAW_ALIASES:
        return _RAW_ALIASES[head] + ("." + rest if rest else "")
    return name


def _resolve(name: str) -> str | None:
    """The deepest module of ours that importing ``name`` loads (None: not ours)."""
    name = _normalise(name)
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        cand = ".".join(parts[:k])
        if cand in MODULES:
            return cand
    return None


def _is_typing_guard(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def imports_of(module: str, path: Path) -> list[Edge]:
    """The imports of one file, resolved to our modules, each marked deferred / typing-only."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    is_pkg = path.name == "__init__.py"
    package = module if is_pkg else module.rpartition(".")[0]
    edges: list[Edge] = []

    def add(raw: str, line: int, deferred: bool, typing_only: bool) -> None:
        dst = _resolve(raw)
        if dst is not None and dst != module:
            edges.append(Edge(module, dst, line, deferred, typing_only))

    def visit(node: ast.AST, deferred: bool, typing_only: bool) -> None:
        if isinstance(node, ast.Import):
            for a in node.names:
                add(a.name, node.lineno, deferred, typing_only)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            for a in node.names:  # `from pkg import sub` loads pkg.sub when it is a module
                full = _normalise(f"{mod}.{a.name}")
                add(full if full in MODULES else mod, node.lineno, deferred, typing_only)
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            for child in ast.iter_child_nodes(node):
                visit(child, True, typing_only)
            return
        elif isinstance(node, ast.If) and _is_typing_guard(node.test):
            for child in node.body:
                visit(child, deferred, True)
            for child in node.orelse:
                visit(child, deferred, typing_only)
            return
        for child in ast.iter_child_nodes(node):
            visit(child, deferred, typing_only)

    visit(tree, False, False)
    return edges


def _in(name: str, pkg: str) -> bool:
    return name == pkg or name.startswith(pkg + ".")


def _is_core(name: str) -> bool:
    return _in(name, CORE) and not any(_in(name, o) for o in OUTSIDE_CORE)


GRAPH: list[Edge] = sorted(
    {e for m, p in MODULES.items() for e in imports_of(m, p)}, key=lambda e: (e.src, e.line, e.dst)
)


def _where(e: Edge) -> str:
    kind = "typing-only" if e.typing_only else "in a function" if e.deferred else "module level"
    return f"{MODULES[e.src].relative_to(ROOT)}:{e.line}: {e.src} imports {e.dst} ({kind})"


def _cycles(edges: list[Edge]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    adj: dict[str, set[str]] = {}
    for e in edges:
        adj.setdefault(e.src, set()).add(e.dst)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = 0

    def strong(v: str) -> None:
        nonlocal counter
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on.add(v)
        for w in sorted(adj.get(v, ())):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(adj):
        if v not in index:
            strong(v)
    return sorted(out)


def _cycle_report(comps: list[list[str]], edges: list[Edge]) -> str:
    lines = []
    for comp in comps:
        members = set(comp)
        lines.append("cycle: " + ", ".join(comp))
        lines += ["    " + _where(e) for e in edges if e.src in members and e.dst in members]
    return "\n".join(lines)


def _core_runtime_edges(deferred: bool) -> list[Edge]:
    return [
        e for e in GRAPH if _is_core(e.src) and _is_core(e.dst) and not e.typing_only and (deferred or not e.deferred)
    ]


# ---------------------------------------------------------------------------------------------- the rules


def test_the_graph_covers_every_folder():
    assert len(MODULES) > 50
    for pkg in FOLDERS:
        assert pkg in MODULES, f"{pkg} has no __init__.py"
    assert any(_in(e.src, "skilladapt.sim") and _is_core(e.dst) for e in GRAPH)  # imports were resolved


# Known breaks of a rule, (importer, imported), each to be fixed in its own file and then removed here:
# the list must match the graph exactly, so a new break fails and a fixed one must be struck off.
# None today: the fuzz drivers of the adapter's and the replays' routes live in skilladapt.integrations.fuzz.
KNOWN_OUTSIDE_IMPORTS: set[tuple[str, str]] = set()
KNOWN_SAFETY_TO_ADAPTER: set[tuple[str, str]] = set()


def _check_known(bad: list[Edge], known: set[tuple[str, str]], rule: str) -> None:
    new = [_where(e) for e in bad if (e.src, e.dst) not in known]
    fixed = sorted(known - {(e.src, e.dst) for e in bad})
    assert not new, f"{rule}:\n" + "\n".join(new)
    assert not fixed, f"fixed, strike them off this test's known list ({rule}): {fixed}"


def test_core_never_imports_the_simulator_or_the_integrations():
    bad = [e for e in GRAPH if _is_core(e.src) and not _is_core(e.dst)]
    _check_known(bad, KNOWN_OUTSIDE_IMPORTS, "the core must not import skilladapt.sim or skilladapt.integrations")


def test_core_never_imports_the_simulator():
    """No exception at all for the simulator: the method never sees ground truth."""
    bad = [_where(e) for e in GRAPH if _is_core(e.src) and _in(e.dst, "skilladapt.sim")]
    assert not bad, "the core package must not import the simulator:\n" + "\n".join(bad)


def test_safety_never_imports_the_adapter():
    bad = [e for e in GRAPH if _in(e.src, "skilladapt.safety") and _in(e.dst, "skilladapt.adaptation")]
    _check_known(bad, KNOWN_SAFETY_TO_ADAPTER, "skilladapt.safety must not import skilladapt.adaptation")


def test_geometry_imports_only_errors_and_types():
    allowed = ("skilladapt.geometry", "skilladapt.errors", "skilladapt.types")
    bad = [_where(e) for e in GRAPH if _in(e.src, "skilladapt.geometry") and not any(_in(e.dst, a) for a in allowed)]
    assert not bad, "skilladapt.geometry may import only skilladapt.errors and skilladapt.types:\n" + "\n".join(bad)


def test_no_import_cycle_in_the_core():
    edges = _core_runtime_edges(deferred=False)
    comps = _cycles(edges)
    assert not comps, "module-level import cycles in the core:\n" + _cycle_report(comps, edges)


def test_no_cycle_closed_by_a_function_level_import():
    """Imports inside functions (deferred) included: a cycle here is a dependency knot hidden from import."""
    edges = _core_runtime_edges(deferred=True)
    comps = _cycles(edges)
    assert not comps, "import cycles in the core through imports inside functions:\n" + _cycle_report(comps, edges)


def test_no_module_level_import_cycle_anywhere():
    """The simulator and the integrations too (their function-level knots, such as SimWorld.set_grasp
    importing skilladapt.sim.grasp, which imports the scene, are allowed there)."""
    edges = [e for e in GRAPH if not e.typing_only and not e.deferred]
    comps = _cycles(edges)
    assert not comps, "module-level import cycles:\n" + _cycle_report(comps, edges)


def test_mypy_checks_every_package_under_its_installed_name():
    """pyproject's [tool.mypy] names the three packages; mypy finds sim/ and integrations/ under their
    installed names through the symlinks in scripts/mypy_layout/skilladapt/ (it cannot follow the
    editable install's import hook)."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["mypy"]
    assert set(cfg["packages"]) == set(FOLDERS)
    assert "$MYPY_CONFIG_FILE_DIR/scripts/mypy_layout" in cfg["mypy_path"]
    layout = ROOT / "scripts" / "mypy_layout" / "skilladapt"
    for pkg in OUTSIDE_CORE:
        link = layout / pkg.rpartition(".")[2]
        assert link.is_symlink() and link.resolve() == FOLDERS[pkg].resolve(), f"{link} must link to {FOLDERS[pkg]}"
    assert sorted(p.name for p in layout.iterdir()) == sorted(o.rpartition(".")[2] for o in OUTSIDE_CORE)


def test_tests_import_only_installed_names():
    forbidden = ("sim", "integrations", "tests")
    bad = []
    for path in sorted((ROOT / "tests").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom) and not node.level
                else []
            )
            bad += [
                f"{path.relative_to(ROOT)}:{node.lineno}: imports {n}" for n in names if n.split(".")[0] in forbidden
            ]
    assert not bad, "tests import the installed names (skilladapt.sim / skilladapt.integrations):\n" + "\n".join(bad)


# ------------------------------------------------------------------------------------- the scan itself


def test_the_scan_sees_function_level_typing_and_relative_imports(tmp_path):
    f = tmp_path / "mod.py"
    f.write_text(
        "from typing import TYPE_CHECKING\n"
        "from . import se3\n"
        "if TYPE_CHECKING:\n    from skilladapt.sim import scene\n"
        "def g():\n    import sim.oracle\n    from skilladapt import safety\n"
    )
    edges = {(e.dst, e.deferred, e.typing_only) for e in imports_of("skilladapt.geometry.mod", f)}
    assert ("skilladapt.geometry.se3", False, False) in edges
    assert ("skilladapt.sim.scene", False, True) in edges
    assert ("skilladapt.sim.oracle", True, False) in edges
    assert ("skilladapt.safety", True, False) in edges


def test_the_cycle_finder_finds_a_cycle():
    e = [Edge("a", "b", 1, False, False), Edge("b", "c", 1, False, False), Edge("c", "a", 1, False, False)]
    assert _cycles([*e, Edge("c", "d", 1, False, False)]) == [["a", "b", "c"]]
    assert _cycles(e[:2]) == []


@pytest.mark.parametrize("name, expected", [("sim.scene", "skilladapt.sim.scene"), ("numpy", None)])
def test_folder_names_count_as_the_installed_package(name, expected):
    assert _resolve(name) == expected

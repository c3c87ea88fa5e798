"""The core SDK (skilladapt/) must not import the simulator (docs/design.md §3: the method never sees
ground truth). Scans every module's imports, including imports inside functions."""

from __future__ import annotations

import ast
from pathlib import Path

CORE = Path(__file__).resolve().parents[1] / "skilladapt"


def _imports(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    out: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the module's package
                pkg = list(path.relative_to(CORE.parent).with_suffix("").parts[:-1])
                base = pkg[: len(pkg) - (node.level - 1)] if node.level > 1 else pkg
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.append((node.lineno, mod))
            out += [(node.lineno, f"{mod}.{a.name}") for a in node.names]
    return out


def _is_sim(name: str) -> bool:
    return name == "sim" or name.startswith("sim.") or name == "skilladapt.sim" or name.startswith("skilladapt.sim.")


def test_core_does_not_import_sim():
    files = sorted(CORE.rglob("*.py"))
    assert files, f"no core modules found under {CORE}"
    offenders = [
        f"{p.relative_to(CORE.parent)}:{line}: imports {name}"
        for p in files
        for line, name in _imports(p)
        if _is_sim(name)
    ]
    assert not offenders, "the core package must not import the simulator:\n" + "\n".join(offenders)


def test_the_scan_catches_sim_imports(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text(
        "def f():\n    from skilladapt.sim import oracle\n    import sim.scene\n    from skilladapt import sim\n"
    )
    names = [n for _, n in _imports(bad)]
    assert sum(_is_sim(n) for n in names) >= 3


"""The distribution maps every package folder, and the core stays free of the simulator."""

from __future__ import annotations

import importlib
import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAPPING = {"skilladapt": "skilladapt", "skilladapt.integrations": "integrations", "skilladapt.sim": "sim"}


def test_every_package_folder_imports_under_its_clean_name():
    for pkg, folder in MAPPING.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder).parts
            name = ".".join((pkg, *rel))
            mod = importlib.import_module(name)
            assert Path(mod.__file__).resolve() == init.resolve(), f"{name} resolves to {mod.__file__}, not {init}"


def test_console_entry_point_exists():
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["skilladapt"] == "skilladapt.cli:main"
    from skilladapt import cli

    assert callable(cli.main)


def test_torch_range_admits_the_cpu_build():
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    torch = next(d for d in deps if d.startswith("torch"))
    lo = re.search(r">=\s*([\d.]+)", torch)
    hi = re.search(r"<\s*([\d.]+)", torch)
    assert lo and hi

    def as_tuple(v: str) -> tuple[int, ...]:
        return tuple(int(x) for x in v.split("."))

    assert as_tuple(lo.group(1)) <= (2, 13, 0) < as_tuple(hi.group(1))


def test_research_studies_are_not_shipped_nor_imported():
    """research/ holds one-off studies (research/README.md): no package, and the product never imports it."""
    import ast

    assert (ROOT / "research" / "README.md").is_file()
    assert not list((ROOT / "research").rglob("__init__.py"))
    assert "research" not in MAPPING.values()
    offenders = []
    for folder in MAPPING.values():
        for path in (ROOT / folder).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
                if isinstance(node, ast.ImportFrom) and not node.level:
                    names = [node.module or ""]
                offenders += [f"{path.relative_to(ROOT)}: {n}" for n in names if n.split(".")[0] == "research"]
    assert not offenders, offenders


def test_the_lab_scripts_left_scripts():
    """scripts/ keeps the set-up, test and demo entry points; studies and result readers are gone from it."""
    assert {p.name for p in (ROOT / "scripts").glob("*.py")} == set()
    for name in ("setup.sh", "lerobot_env.sh", "demo.sh", "test.sh"):
        assert (ROOT / "scripts" / name).is_file(), name

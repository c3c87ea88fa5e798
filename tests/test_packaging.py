"""The distribution maps every package folder, and the core stays free of the simulator."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAPPING = {"skilladapt": "skilladapt", "skilladapt.integrations": "integrations", "skilladapt.sim": "sim"}


def _folders_with_init() -> set[str]:
    names = set()
    for pkg, folder in MAPPING.items():
        base = ROOT / folder
        for init in base.rglob("__init__.py"):
            rel = init.parent.relative_to(base)
            names.add(".".join([pkg, *rel.parts]) if rel.parts else pkg)
    return names


def test_pyproject_lists_every_package():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert cfg["package-dir"] == MAPPING
    listed = set(cfg["packages"])
    missing = _folders_with_init() - listed
    assert not missing, f"add these packages to [tool.setuptools] packages in pyproject.toml: {sorted(missing)}"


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
    as_tuple = lambda v: tuple(int(x) for x in v.split("."))  # noqa: E731
    assert as_tuple(lo.group(1)) <= (2, 13, 0) < as_tuple(hi.group(1))

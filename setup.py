"""Package discovery for the three source folders (metadata lives in pyproject.toml).

The design card fixes the top level (``skilladapt/``, ``integrations/``, ``sim/``); they install as
one distribution with clean names: ``skilladapt``, ``skilladapt.integrations``, ``skilladapt.sim``.
Every folder below them with an ``__init__.py`` is a subpackage, found here so no list can go stale.
"""

from pathlib import Path

from setuptools import setup

ROOT = Path(__file__).parent
PACKAGE_DIRS = {"skilladapt": "skilladapt", "skilladapt.integrations": "integrations", "skilladapt.sim": "sim"}


def find_packages() -> list[str]:
    names = []
    for pkg, folder in PACKAGE_DIRS.items():
        for init in sorted((ROOT / folder).rglob("__init__.py")):
            rel = init.parent.relative_to(ROOT / folder).parts
            if "__pycache__" not in rel:
                names.append(".".join((pkg, *rel)))
    return names


setup(packages=find_packages(), package_dir=PACKAGE_DIRS)

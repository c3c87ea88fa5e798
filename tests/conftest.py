"""How the tests import: the installed names for the code, plain names for the test helpers.

* The code under test is imported only under its installed names (``skilladapt``, ``skilladapt.sim``,
  ``skilladapt.integrations``; the editable install maps ``sim/`` and ``integrations/`` to them). The
  repository root is therefore taken off ``sys.path`` (``python -m pytest`` puts it there): with it,
  ``integrations/policy.py`` would also import as ``integrations.policy``, one file as two modules with
  two sets of classes, and an ``isinstance`` check across them fails. Without it, a stray
  ``import integrations...`` or ``import sim...`` fails at once; tests/test_import_layers.py also
  refuses them statically.
* The shared test helpers (``mock_rig``, ``strategies`` here, ``synthetic_rig`` in tests/learning/)
  are plain modules, imported by their bare names from the folder put on ``sys.path`` below. pytest runs
  with ``--import-mode=importlib`` (test files with the same basename may coexist) and therefore does
  not add test folders to ``sys.path`` itself. ``tests`` is not a package, so ``tests.mock_rig`` would
  need the repository root on the path, which is exactly what must not be there.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def _is_root(entry: str) -> bool:
    try:
        return Path(entry or ".").resolve() == ROOT
    except OSError:  # pragma: no cover - an unreadable path entry
        return False


sys.path[:] = [p for p in sys.path if not _is_root(p)]
for _helpers in (HERE / "learning", HERE):  # HERE ends up first
    if str(_helpers) not in sys.path:
        sys.path.insert(0, str(_helpers))


@pytest.fixture(scope="module")
def ray_cluster():
    """One local Ray instance of 2 CPUs (2 worker processes) for a whole test module, started as
    :mod:`skilladapt.fanout` starts it; skipped without the ``[ray]`` extra."""
    ray = pytest.importorskip("ray", reason="ray is not installed (the [ray] extra)")
    from skilladapt import fanout

    if ray.is_initialized():
        ray.shutdown()
    assert fanout._start_ray(None, 2)
    yield
    ray.shutdown()

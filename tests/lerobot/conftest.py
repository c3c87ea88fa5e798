"""Tests of the LeRobot integration against the real lerobot (0.6.1 in CI; the steps also against 0.4.4).

lerobot 0.6 needs Python >= 3.12 and torch<2.12, so it lives in its own virtual environment
(``scripts/lerobot_env.sh``, which also installs this whole project, simulator included)::

    PY=$(scripts/lerobot_env.sh | tail -n1) && "$PY" -m pytest tests/lerobot -q

Anywhere lerobot is not importable (the main venv) every test here is skipped, with the reason shown.
"""

from __future__ import annotations

import importlib.util

import pytest


def _lerobot_problem() -> str | None:
    # find_spec("lerobot.processor") rather than "lerobot": this very folder is named lerobot, and when
    # tests/ is on sys.path it would otherwise import as an empty namespace package.
    try:
        spec = importlib.util.find_spec("lerobot.processor")
    except (ImportError, ValueError) as exc:
        return f"lerobot is not importable ({exc})"
    if spec is None:
        return "lerobot is not installed"
    try:
        import lerobot  # noqa: F401
        from lerobot.processor import RobotActionProcessorStep  # noqa: F401
    except Exception as exc:  # a broken install: report it, do not crash collection
        return f"lerobot failed to import: {type(exc).__name__}: {exc}"
    return None


LEROBOT_PROBLEM = _lerobot_problem()
SKIP_REASON = (
    f"{LEROBOT_PROBLEM}; these tests need lerobot 0.6 (or 0.4.4): "
    "PY=$(scripts/lerobot_env.sh | tail -n1) && $PY -m pytest tests/lerobot"
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    here = __file__.rsplit("/", 1)[0]
    for item in items:
        if str(item.path).startswith(here):
            item.add_marker(pytest.mark.lerobot)


if LEROBOT_PROBLEM is not None:
    # The other test modules import lerobot at the top, so they are not collected at all;
    # test_lerobot_available.py stays and reports the skip (with the reason) in the summary.
    collect_ignore_glob = ["test_lerobot_[!a]*.py"]


@pytest.fixture
def rng(request: pytest.FixtureRequest):
    import zlib

    import numpy as np

    # a different, reproducible stream per test
    return np.random.default_rng(zlib.crc32(request.node.nodeid.encode()))

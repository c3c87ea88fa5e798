"""Reports whether the LeRobot integration tests can run here (and checks the lerobot version).

Where lerobot is missing, conftest.py leaves the other modules of this folder out and this one test
shows the skip and its reason in the summary.
"""

from __future__ import annotations

import pytest

#: the LeRobot releases the integration is tested against
TESTED = ("0.4.", "0.6.")


def test_lerobot_is_a_tested_release() -> None:
    # "lerobot.processor", not "lerobot": this folder is itself named lerobot (a namespace package
    # when tests/ is on sys.path).
    pytest.importorskip(
        "lerobot.processor",
        reason="lerobot (0.6.x) is not installed here; run: PY=$(scripts/lerobot_env.sh | tail -n1) && "
        "$PY -m pytest tests/lerobot",
    )
    import lerobot

    assert lerobot.__version__.startswith(TESTED), lerobot.__version__

    import skilladapt.integrations.lerobot as integration

    assert integration.EEFActionCorrectionStep.__module__ == "skilladapt.integrations.lerobot.steps"
    assert integration.adapt_policy.__module__ == "skilladapt.integrations.lerobot.wrapper"
    assert integration.map_eef_actions.__module__ == "skilladapt.integrations.lerobot.mapping"

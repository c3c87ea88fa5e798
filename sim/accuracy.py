"""``python -m skilladapt.sim.accuracy ARGS``: an alias of ``skilladapt bench accuracy ARGS`` (docs/cli.md).

The project has one accuracy benchmark, the experiments' (:mod:`skilladapt.sim.experiments.accuracy`);
its saved tables are read again with ``skilladapt bench report accuracy``. The older per-variant
study that lived here (single-shot f, f alone, f then g; inference rates) is research/accuracy_variants.py.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    from skilladapt.cli import main as skilladapt_main

    return skilladapt_main(["bench", "accuracy", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    raise SystemExit(main())

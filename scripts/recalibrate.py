"""Recalibrate the confidence of cached sim models after the calibration changed.

``python scripts/recalibrate.py [--preset default] [--objects ...] [--modalities ...]`` keeps each
model dir's ``confidence.json`` as ``confidence.prev.json``, runs the pipeline's calibration again
(``skilladapt.sim.learning.ensure_models`` recalibrates when the file is missing: the choice of servo
models included) and prints, per model, how many calibration alignments were right before and after
and which servo models were chosen. Models that were never trained are skipped, not trained.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from skilladapt.learning.pipeline import CONFIDENCE
from skilladapt.sim.learning import DEFAULT_ROOT, ModelPaths, ensure_models, models_ready
from skilladapt.sim.objects import OBJECTS


def _summary(path: Path) -> str:
    if not path.exists():
        return "-"
    c = json.loads(path.read_text()).get("calibration", {})
    if c.get("failed"):
        right = "UNCALIBRATED"
    else:
        right = f"{c.get('n_good')}/{c.get('n')} right ({c.get('judged', 'absolute')})"
    return f"{right}, servo {c.get('servo_models', '?')}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--preset", default="default")
    p.add_argument("--objects", nargs="+", default=sorted(OBJECTS))
    p.add_argument("--modalities", nargs="+", default=["rgb", "depth", "rgbd"])
    p.add_argument("--root", type=Path, default=DEFAULT_ROOT)
    a = p.parse_args(argv)
    for obj in a.objects:
        for mod in a.modalities:
            paths = ModelPaths(a.root, obj, mod, a.preset)
            if not models_ready(paths):
                continue
            conf = paths.models / CONFIDENCE
            prev = paths.models / "confidence.prev.json"
            if conf.exists():
                os.replace(conf, prev)
            ensure_models(obj, mod, preset=a.preset, root=a.root, progress=False)
            print(f"{obj:12s} {mod:6s} before: {_summary(prev)}  after: {_summary(conf)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

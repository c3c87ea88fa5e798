"""Study: the gate's thresholds self-calibrated on emulated grasps drawn from a wider range.

A study, not shipped (research/README.md). The self-calibration (``calibrate_confidence``) draws its
emulated grasps within ±2.5 / ±0.8 / ±1.5 cm and ±15 / ±15 / ±5° of the reference; deployments lie up
to 10 cm / 90° away, where the right answers' signals are larger. This draws the same 24 emulated
grasps ``SCALE`` times wider (projected onto the declared grasp family as the calibration does), on
the simulated rig the calibration uses, fits thresholds on the right ones as the calibration fits
them (``calibrate``), alone ("wide") and together with the deployed calibration's records
("union"), and scores each gate, and the deployed one, on the deployed alignments of a
``skilladapt bench tasks`` run (bad: ``C`` beyond 5 mm / 3°, symmetry-aware; flagged: confidence
below 0.5). Nothing is written into the model directories. ::

    PYTHONPATH=. python -m research.gate_range SCALE TRIALS.jsonl[,TRIALS.jsonl ...] MODEL_DIR [MODEL_DIR ...]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from research.gate_mask import rows
from skilladapt.learning.align.calibrate import (
    CALIBRATION_ROTATION_RAD,
    CALIBRATION_TRANSLATION_M,
    emulated_alignments,
)
from skilladapt.learning.bundle import read_bundle, read_grasp_family
from skilladapt.learning.calibration import _symmetry
from skilladapt.learning.confidence import ConfidenceModel, calibrate, is_bad
from skilladapt.learning.loader import load_aligner


def wide_records(model_dir: Path, scale: float) -> list[dict[str, Any]]:
    """24 emulated alignments ``scale`` times wider than the calibration's, on the default rig."""
    from skilladapt.sim.camera import SimCamera, stream_seed
    from skilladapt.sim.learning import _world
    from skilladapt.sim.proxies import protocol_rig
    from skilladapt.sim.robot import SimRobot
    from skilladapt.sim.scene import SceneConfig

    bundle = read_bundle(model_dir)
    obj, modality = bundle.object, bundle.modality
    world = _world(SceneConfig(), obj)
    try:
        seed = stream_seed("calibrate", obj, modality, SceneConfig().seed)
        robot, camera = protocol_rig(
            SimRobot(world, noise_seed=stream_seed("robot", seed)), SimCamera(world, modality, seed=seed)
        )
        return emulated_alignments(
            load_aligner(model_dir),
            robot,
            camera,
            n=24,
            seed=1,
            symmetry=_symmetry(bundle, model_dir),
            grasp_family=read_grasp_family(model_dir),
            translation_m=[scale * v for v in CALIBRATION_TRANSLATION_M],
            rotation_rad=[scale * v for v in CALIBRATION_ROTATION_RAD],
        )
    finally:
        world.close()


def _good(records: list[dict[str, Any]]) -> list[dict[str, float]]:
    return [
        r["signals"]
        for r in records
        if not r.get("reference") and not r.get("refused") and not is_bad(r["err_mm"], r["err_deg"])
    ]


def _scored(model: ConfidenceModel, rs: list[dict[str, Any]]) -> dict[str, int]:
    out = {"bad_flagged": 0, "n_bad": 0, "good_flagged": 0, "n_good": 0}
    for r in rs:
        bad = bool(r.get("refused")) or is_bad(r["err_mm"], r["err_deg"])
        flagged = bool(r.get("refused")) or model.score(r["signals"])[0] < 0.5
        out["n_bad" if bad else "n_good"] += 1
        out[("bad" if bad else "good") + "_flagged"] += int(flagged)
    return out


def study(model_dir: Path, trials: list[Path], scale: float) -> dict[str, Any]:
    conf = json.loads((model_dir / "confidence.json").read_text())
    deployed = ConfidenceModel.from_json(conf)
    wide = wide_records(model_dir, scale)
    subject = read_bundle(model_dir).object
    gates = {
        "deployed": deployed,
        "wide": calibrate(_good(wide)),
        "union": calibrate(_good(wide) + _good(conf["calibration"]["records"])),
    }
    res: dict[str, Any] = {"object": subject, "scale": scale, "n_wide_right": len(_good(wide)), "n_wide": len(wide) - 1}
    for name, g in gates.items():
        res[name] = {"thresholds": {k: round(v, 4) for k, v in g.thresholds.items()}}
        for t in trials:
            res[name][str(t)] = _scored(g, rows(t, subject))
    return res


def main(argv: list[str]) -> None:
    if len(argv) < 3:
        raise SystemExit(__doc__)
    scale, trials = float(argv[0]), [Path(p) for p in argv[1].split(",")]
    if not (np.isfinite(scale) and scale > 0):
        raise SystemExit("SCALE must be a positive number")
    for m in argv[2:]:
        print(json.dumps(study(Path(m), trials, scale)), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])

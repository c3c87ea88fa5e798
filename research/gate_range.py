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

from research.gate_mask import right_signals, rows
from skilladapt.learning.align.calibrate import (
    CALIBRATION_ROTATION_RAD,
    CALIBRATION_TRANSLATION_M,
    emulated_alignments,
)
from skilladapt.learning.bundle import read_bundle, read_grasp_family
from skilladapt.learning.calibration import _symmetry
from skilladapt.learning.confidence import ConfidenceModel, calibrate, flag_rates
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


def _scored(model: ConfidenceModel, rs: list[dict[str, Any]]) -> dict[str, int]:
    """:func:`flag_rates` as counts."""
    r = flag_rates(rs, model)
    return {
        "bad_flagged": round((r["bad_flagged"] or 0.0) * r["n_bad"]),
        "n_bad": r["n_bad"],
        "good_flagged": round((r["good_flagged"] or 0.0) * r["n_good"]),
        "n_good": r["n_good"],
    }


def study(model_dir: Path, trials: list[Path], scale: float) -> dict[str, Any]:
    deployed = ConfidenceModel.load(model_dir / "confidence.json")
    records = wide_records(model_dir, scale)
    wide = right_signals(records)
    subject = read_bundle(model_dir).object
    gates = {
        "deployed": deployed,
        "wide": calibrate(wide),
        "union": calibrate(wide + right_signals(deployed.calibration["records"])),
    }
    res: dict[str, Any] = {"object": subject, "scale": scale, "n_wide_right": len(wide), "n_wide": len(records) - 1}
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

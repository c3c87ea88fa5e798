"""Self-supervised calibration of an aligner's confidence thresholds (no ground truth needed).

With the object held at its reference grasp (as during collection), the EEF is displaced by
known random ``M`` that the aligner is not told about (:class:`skilladapt.emulate.DisplacedRobot`),
so it sees the emulated grasp ``M · R_eef_obj`` and the right answer is ``X = M⁻¹``. The signals of
the alignments that came out right (within :data:`skilladapt.confidence.BAD_MM` /
:data:`~skilladapt.confidence.BAD_DEG`, up to the object's declared symmetry, which no alignment
can observe) set the thresholds of a
:class:`~skilladapt.confidence.ConfidenceModel`; the calibration also reports how accurate those
alignments were. The same emulated alignments score an aligner (:func:`selection_score`), so a
choice between model variants (f alone, or f then g) is made without ground truth too.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skilladapt import se3
from skilladapt.align.servo import VisualServoAligner
from skilladapt.confidence import BAD_DEG, BAD_MM, ConfidenceModel, calibrate, is_bad
from skilladapt.emulate import DisplacedRobot
from skilladapt.errors import AlignmentError, InvalidInputError
from skilladapt.protocols import Camera, Robot
from skilladapt.symmetry import Symmetry

F64 = NDArray[np.float64]

#: emulated grasp changes for calibration: inside the fine-to-coarse range the models were trained on
CALIBRATION_TRANSLATION_M = (0.025, 0.008, 0.015)
CALIBRATION_ROTATION_RAD = tuple(float(np.deg2rad(a)) for a in (15.0, 15.0, 5.0))


def emulated_alignments(
    aligner: VisualServoAligner,
    robot: Robot,
    camera: Camera,
    *,
    n: int = 24,
    seed: int = 0,
    translation_m: Sequence[float] = CALIBRATION_TRANSLATION_M,
    rotation_rad: Sequence[float] = CALIBRATION_ROTATION_RAD,
    symmetry: Symmetry | None = None,
) -> list[dict[str, Any]]:
    """Run ``n`` alignments of emulated grasps (the same ``n`` for the same ``seed``, so two
    aligners are compared on the same grasps); one record each: ``err_mm``, ``err_deg`` and
    ``signals``, or ``refused`` with ``why`` for an alignment that raised.

    The object must be held at the reference grasp the models were trained with. ``symmetry``: the
    object's declared symmetry (as trained with): an answer that differs from the truth only by a
    rotation about it is right."""
    if n < 3:
        raise InvalidInputError(f"calibration needs n >= 3 alignments; got {n}")
    rng = np.random.default_rng(seed)
    records: list[dict[str, Any]] = []
    shifted = DisplacedRobot(robot)
    try:
        for _ in range(n):
            M = se3.random_uniform_box(rng, translation_m, rotation_rad)
            shifted.M = M
            try:
                a = aligner.align(shifted, camera)
            except AlignmentError as e:
                records.append({"refused": True, "why": str(e)})
                continue
            # the error of X against the truth M⁻¹; with a symmetry, the answers equivalent to M⁻¹
            # are Sym(φ) · M⁻¹, so X · M is a pure Sym(φ) when X is right
            E = M @ a.X_eef if symmetry is None else symmetry.canonical(a.X_eef @ M)
            records.append(
                {
                    "err_mm": float(np.linalg.norm(E[:3, 3]) * 1000),
                    "err_deg": float(np.rad2deg(se3.geodesic_angle(E[:3, :3]))),
                    "signals": dict(a.info.get("signals", {})),  # type: ignore[call-overload]
                }
            )
    finally:
        shifted.M = se3.identity()
        robot.move_eef_to(aligner.R_world_eef)
    return records


def selection_score(records: Sequence[dict[str, Any]], cap: float = 4.0) -> float:
    """Mean error of emulated alignments in units of the "bad" limits, ``err_mm / 5 + err_deg / 3``
    per alignment, capped at ``cap`` (a refused alignment counts ``cap``): lower is better. What
    :func:`skilladapt.pipeline.calibrate_confidence` uses to choose between f alone and f then g."""
    if not records:
        raise InvalidInputError("no calibration records to score")
    v = [
        cap if r.get("refused") else min(cap, float(r["err_mm"]) / BAD_MM + float(r["err_deg"]) / BAD_DEG)
        for r in records
    ]
    return float(np.mean(v))


def fit_confidence(records: Sequence[dict[str, Any]], *, min_good: int = 6) -> ConfidenceModel:
    """Thresholds from the signals of the records that came out right. Raises
    :class:`AlignmentError` when fewer than ``min_good`` did: the models cannot be trusted."""
    n = len(records)
    if not 1 <= min_good <= max(n, 1):
        raise InvalidInputError(f"1 <= min_good <= n needed; got min_good={min_good}, n={n}")
    good = [r for r in records if not r.get("refused") and not is_bad(r["err_mm"], r["err_deg"])]
    if len(good) < min_good:
        raise AlignmentError(
            f"only {len(good)} of {n} calibration alignments were within {BAD_MM:g} mm / {BAD_DEG:g} deg of the "
            f"truth (at least {min_good} needed): the models do not align this object reliably (is it held at "
            "its reference grasp?); retrain before trusting them"
        )
    model = calibrate([r["signals"] for r in good], source=f"self-calibrated on {len(good)} emulated grasps")
    model.calibration.update(
        n=n,
        n_good=len(good),
        n_refused=sum(1 for r in records if r.get("refused")),
        err_mm_mean=float(np.mean([r["err_mm"] for r in good])),
        err_deg_mean=float(np.mean([r["err_deg"] for r in good])),
    )
    return model


def calibrate_confidence(
    aligner: VisualServoAligner,
    robot: Robot,
    camera: Camera,
    *,
    n: int = 24,
    seed: int = 0,
    min_good: int = 6,
    translation_m: Sequence[float] = CALIBRATION_TRANSLATION_M,
    rotation_rad: Sequence[float] = CALIBRATION_ROTATION_RAD,
    symmetry: Symmetry | None = None,
) -> tuple[ConfidenceModel, list[dict[str, Any]]]:
    """:func:`emulated_alignments` then :func:`fit_confidence`: the calibrated model and the
    records. Raises :class:`AlignmentError` when fewer than ``min_good`` alignments are right."""
    if n < 3 or not 1 <= min_good <= n:
        raise InvalidInputError(f"calibration needs n >= 3 alignments and 1 <= min_good <= n; got {n}, {min_good}")
    records = emulated_alignments(
        aligner,
        robot,
        camera,
        n=n,
        seed=seed,
        translation_m=translation_m,
        rotation_rad=rotation_rad,
        symmetry=symmetry,
    )
    return fit_confidence(records, min_good=min_good), records

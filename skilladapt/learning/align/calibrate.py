"""Self-supervised calibration of an aligner's confidence thresholds (no ground truth needed).

With the object held at its reference grasp (as during collection), the EEF is displaced by
known random ``M`` that the aligner is not told about (:class:`skilladapt.learning.emulate.DisplacedRobot`),
so it sees the emulated grasp ``M · R_eef_obj`` and the right answer is ``X = M⁻¹``.

Each alignment is judged the way the adapter uses it: in a corrective transform. One alignment at
the reference grasp itself (``M = I``) plays the skill grasp, ``X_ref``; an emulated grasp's
alignment ``X`` then gives ``C = X_ref⁻¹ · X``, whose truth is ``M⁻¹``, and its error is
``M · C`` (``C · M`` up to a declared symmetry). A bias that the models share between nearby grasps
cancels in ``C`` as it does in deployment (``C = S_X⁻¹ · D_X``): judged on its own ``X``, the
wrench's RGB-D models looked wrong on every grasp (0 of 48 within 5 mm / 3° of ``M⁻¹``); judged on
``C``, 37 of 48 are right. When the reference alignment itself is
refused, each ``X`` is judged against ``M⁻¹`` alone (the record says ``"judged": "absolute"``).
With a grasp family declared (:mod:`skilladapt.geometry.grasp_family`), the emulated ``M`` are drawn
within it and every ``X`` is projected onto it before it is judged, as the adapter projects it: the
confidence is calibrated on the alignments as they are deployed.

The signals of the alignments that came out right (within :data:`skilladapt.learning.confidence.BAD_MM` /
:data:`~skilladapt.learning.confidence.BAD_DEG`, up to the object's declared symmetry, which no alignment
can observe) set the thresholds of a
:class:`~skilladapt.learning.confidence.ConfidenceModel`; the calibration also reports how accurate those
alignments were. The same emulated alignments score an aligner (:func:`selection_score`), so a
choice between model variants (f alone, or f then g) is made without ground truth too.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from skilladapt.adaptation.aligner import capabilities
from skilladapt.errors import AlignmentError, InvalidInputError
from skilladapt.geometry import se3
from skilladapt.geometry.grasp_family import PlanarGrasps
from skilladapt.geometry.metrics import transform_error
from skilladapt.geometry.symmetry import Symmetry
from skilladapt.learning.align.cascade import CascadeAligner
from skilladapt.learning.align.servo import VisualServoAligner
from skilladapt.learning.confidence import BAD_DEG, BAD_MM, ConfidenceModel, calibrate, is_bad
from skilladapt.learning.emulate import DisplacedRobot
from skilladapt.protocols import Camera, Robot
from skilladapt.types import F64

#: emulated grasp changes for calibration: inside the fine-to-coarse range the models were trained on
CALIBRATION_TRANSLATION_M = (0.025, 0.008, 0.015)
CALIBRATION_ROTATION_RAD = tuple(float(np.deg2rad(a)) for a in (15.0, 15.0, 5.0))


def emulated_alignments(
    aligner: VisualServoAligner | CascadeAligner,
    robot: Robot,
    camera: Camera,
    *,
    n: int = 24,
    seed: int = 0,
    translation_m: Sequence[float] = CALIBRATION_TRANSLATION_M,
    rotation_rad: Sequence[float] = CALIBRATION_ROTATION_RAD,
    symmetry: Symmetry | None = None,
    grasp_family: PlanarGrasps | None = None,
) -> list[dict[str, Any]]:
    """Run ``n`` alignments of emulated grasps (the same ``n`` for the same ``seed``, so two
    aligners are compared on the same grasps), after one at the reference grasp (``M = I``);
    one record each: ``err_mm``, ``err_deg`` (of the corrective transform ``X_ref⁻¹ · X``, see the
    module's docstring), ``abs_err_mm`` / ``abs_err_deg`` (of ``X`` alone against ``M⁻¹``),
    ``signals``, or ``refused`` with ``why`` for an alignment that raised. The reference
    alignment's record comes first and has ``"reference": True``; :func:`selection_score` and
    :func:`fit_confidence` leave it out (its corrective error is zero by construction).

    The object must be held at the reference grasp the models were trained with. ``symmetry``: the
    object's declared symmetry (as trained with): an answer that differs from the truth only by a
    rotation about it is right. ``grasp_family``: the object's declared grasp family: each ``M`` is
    its member nearest to the draw, and each answer is projected onto it before it is judged."""
    if n < 3:
        raise InvalidInputError(f"calibration needs n >= 3 alignments; got {n}")
    rng = np.random.default_rng(seed)
    records: list[dict[str, Any]] = []
    shifted = DisplacedRobot(robot)
    # a family-aware aligner searches within the family, as the adapter will have it do when deployed
    within = capabilities(aligner).within(grasp_family)

    def deployed(X: F64) -> F64:  # as the adapter records it
        return X if grasp_family is None else grasp_family.project(X)

    def judged(X: F64, M: F64, X_ref: F64 | None) -> tuple[tuple[float, float], tuple[float, float]]:
        # X alone and C = X_ref⁻¹ · X, each against the truth M⁻¹ (up to the symmetry)
        absolute = transform_error(X, se3.inverse(M), symmetry)
        if X_ref is None:
            return absolute, absolute
        return transform_error(se3.inverse(X_ref) @ X, se3.inverse(M), symmetry), absolute

    try:
        X_ref: F64 | None = None
        try:
            a = aligner.align(shifted, camera, **within)
            X_ref = deployed(a.X_eef)
            e_abs = transform_error(X_ref, se3.identity(), symmetry)
            records.append(
                {
                    "reference": True,
                    "err_mm": 0.0,
                    "err_deg": 0.0,
                    "abs_err_mm": e_abs[0],
                    "abs_err_deg": e_abs[1],
                    "signals": dict(a.info.get("signals", {})),  # type: ignore[call-overload]
                }
            )
        except AlignmentError as e:
            records.append({"reference": True, "refused": True, "why": str(e)})
        for _ in range(n):
            M = se3.random_uniform_box(rng, translation_m, rotation_rad)
            if grasp_family is not None:
                M = grasp_family.project(M)
            shifted.M = M
            try:
                a = aligner.align(shifted, camera, **within)
            except AlignmentError as e:
                records.append({"refused": True, "why": str(e)})
                continue
            (err_mm, err_deg), (abs_mm, abs_deg) = judged(deployed(a.X_eef), M, X_ref)
            rec: dict[str, Any] = {
                "err_mm": err_mm,
                "err_deg": err_deg,
                "abs_err_mm": abs_mm,
                "abs_err_deg": abs_deg,
                "signals": dict(a.info.get("signals", {})),  # type: ignore[call-overload]
            }
            if X_ref is None:
                rec["judged"] = "absolute"
            records.append(rec)
    finally:
        shifted.M = se3.identity()
        robot.move_eef_to(aligner.R_world_eef)
    return records


def _judged(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The records of emulated grasps (the reference alignment left out)."""
    return [r for r in records if not r.get("reference")]


def selection_score(records: Sequence[dict[str, Any]], cap: float = 4.0) -> float:
    """Mean error of emulated alignments in units of the "bad" limits, ``err_mm / 5 + err_deg / 3``
    per alignment, capped at ``cap`` (a refused alignment counts ``cap``): lower is better. What
    :func:`coarse_alone_is_better` compares to choose between f alone and f then g."""
    records = _judged(records)
    if not records:
        raise InvalidInputError("no calibration records to score")
    v = [
        cap if r.get("refused") else min(cap, float(r["err_mm"]) / BAD_MM + float(r["err_deg"]) / BAD_DEG)
        for r in records
    ]
    return float(np.mean(v))


#: f alone replaces f then g only when its :func:`selection_score` is lower by at least this much
#: (:func:`coarse_alone_is_better`; in units of the bad limits: 1.25 mm or 0.75° per alignment)
SELECTION_MARGIN = 0.25


def coarse_alone_is_better(
    coarse: Sequence[dict[str, Any]], fine: Sequence[dict[str, Any]], margin: float = SELECTION_MARGIN
) -> tuple[bool, dict[str, float]]:
    """Whether f alone beats f then g on the emulated grasps by a margin that matters.

    ``coarse`` and ``fine``: the records of :func:`emulated_alignments` for the two. f alone wins
    when its :func:`selection_score` is lower than f then g's by at least ``margin``. The emulated
    grasps keep the reference grasp's fingers, so they show each model where the fingers lie as in
    training, not where the next grasp puts them, and a small difference says little about
    deployment. Measured (docs/results/honest_rig.md): with depth f alone is ahead by 0.45-0.70
    (the hammer's RGB-D sets); with RGB within a grasp family the two differ by 0.16 at most, and
    there f alone, chosen by that difference, lost the screwdriver 25 points of task success on the
    tune split (45 % against 70 % with g)."""
    if not margin >= 0.0:
        raise InvalidInputError(f"the selection margin must be >= 0; got {margin}")
    a, b = selection_score(coarse), selection_score(fine)
    return bool(a + margin <= b), {"coarse_alone": a, "coarse_then_fine": b, "margin": float(margin)}


def fit_confidence(records: Sequence[dict[str, Any]], *, min_good: int = 6) -> ConfidenceModel:
    """Thresholds from the signals of the records that came out right. Raises
    :class:`AlignmentError` when fewer than ``min_good`` did: the models cannot be trusted.
    The reference alignment's record, if any, is left out."""
    reference = [r for r in records if r.get("reference")]
    records = _judged(records)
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
        judged="corrective" if reference and not reference[0].get("refused") else "absolute",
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

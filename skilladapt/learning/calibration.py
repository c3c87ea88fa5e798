"""The last pipeline step: the confidence calibration and the choice of f alone or f then g.

Also importable from :mod:`skilladapt.learning.pipeline`; the statistics themselves are in
:mod:`skilladapt.learning.align.calibrate`.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path
from typing import Any

from skilladapt.errors import AlignmentError, CorruptStateError, InvalidInputError
from skilladapt.geometry.symmetry import Symmetry
from skilladapt.learning.align.calibrate import (
    coarse_alone_is_better,
    emulated_alignments,
    fit_confidence,
    selection_score,
)
from skilladapt.learning.align.cascade import CascadeAligner
from skilladapt.learning.align.variants import ServoModels
from skilladapt.learning.bundle import BUNDLE, CONFIDENCE, read_bundle, read_grasp_family, write_bundle
from skilladapt.learning.confidence import ConfidenceModel, record_grasp_family
from skilladapt.learning.loader import load_servo_aligner
from skilladapt.protocols import Camera, Robot

log = logging.getLogger(__name__)


def calibrate_confidence(
    model_dir: Path,
    robot: Robot,
    camera: Camera,
    *,
    n: int = 24,
    seed: int = 0,
    strict: bool = False,
    device: str | None = None,
) -> ConfidenceModel:
    """Calibrate the aligner's confidence thresholds (:mod:`skilladapt.learning.align.calibrate`) with the
    object held at its reference grasp; writes ``confidence.json`` that :func:`load_aligner` uses.

    It also chooses, on the same self-supervised alignments, whether the servo ends with the fine
    model g or uses f alone: both run on the same ``n`` emulated grasps, and f alone is kept only
    when it is better by a margin that matters
    (:func:`~skilladapt.learning.align.calibrate.coarse_alone_is_better`; measured: with depth
    centred on the object, f alone is clearly the more accurate; with RGB, and within a grasp
    family above all, the two are close). The choice is the bundle's ``use_fine``;
    :func:`load_aligner` follows it.

    When too few calibration alignments are right, the models cannot be trusted: the file then
    keeps the uncalibrated defaults, says so in ``source`` (the aligner reports it with every
    alignment) and the warning is logged; the error is re-raised with ``strict``. ``device``: where
    the networks run (:func:`skilladapt.learning.device.resolve_device`; default the CPU)."""
    model_dir = Path(model_dir)
    bpath = model_dir / BUNDLE
    bundle = read_bundle(model_dir)
    symmetry = _symmetry(bundle, bpath)
    family = read_grasp_family(model_dir)
    full = load_servo_aligner(model_dir, fine=True, device=device)
    variants = (
        {ServoModels.F_G: full, ServoModels.F: load_servo_aligner(model_dir, fine=False, device=device)}
        if full.fine is not None
        else {ServoModels.F: full}
    )
    runs = {
        k: emulated_alignments(a, robot, camera, n=n, seed=seed, symmetry=symmetry, grasp_family=family)
        for k, a in variants.items()
    }
    scores = {k.value: selection_score(r) for k, r in runs.items()}
    chosen = ServoModels.F
    selection: dict[str, float] = {}
    if ServoModels.F_G in runs:
        alone, selection = coarse_alone_is_better(runs[ServoModels.F], runs[ServoModels.F_G])
        chosen = ServoModels.F if alone else ServoModels.F_G
    if bundle.fine:
        write_bundle(model_dir, dataclasses.replace(bundle, use_fine=chosen is ServoModels.F_G))
    records = runs[chosen]
    model = _fit(records, f"{model_dir}", strict)
    if not model.calibration.get("failed"):
        model.calibration["records"] = records
    model.calibration["servo_models"] = chosen.value
    model.calibration["n_per_variant"] = n
    model.calibration["selection_scores"] = scores
    model.calibration["selection"] = selection
    record_grasp_family(model, family)
    model.save(model_dir / CONFIDENCE)
    return model


def _symmetry(bundle: Any, where: Path) -> Symmetry | None:
    """The bundle's declared symmetry; a malformed one is :class:`CorruptStateError`."""
    try:
        return Symmetry.from_json(bundle.symmetry)
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise CorruptStateError(f"{where}: malformed symmetry ({type(e).__name__}: {e})") from e


def _fit(records: list[dict[str, Any]], what: str, strict: bool) -> ConfidenceModel:
    """Thresholds from the records, or (too few right, and not ``strict``) the uncalibrated
    defaults saying why, logged."""
    try:
        return fit_confidence(records)
    except AlignmentError as e:
        if strict:
            raise
        log.warning("confidence calibration of %s failed: %s", what, e)
        return ConfidenceModel(source=f"UNCALIBRATED: calibration failed ({e})", calibration={"failed": True})


#: the share of the outer (wide) set's trained range a cascade's calibration draws its grasps from
CASCADE_CALIBRATION_SCALE = 0.8


def calibrate_cascade(
    model_dir: Path,
    robot: Robot,
    camera: Camera,
    *,
    n: int = 48,
    seed: int = 0,
    strict: bool = False,
    device: str | None = None,
) -> ConfidenceModel:
    """Calibrate a cascade model set's own confidence (``confidence.json`` at its top, which
    :func:`load_aligner` gives the :class:`~skilladapt.learning.align.cascade.CascadeAligner`).

    The members' calibrations draw grasps near the reference (±2.5 cm / ±15°), where the fingers
    hide the object as in training; a cascade answers grasps up to the wide set's range, and its
    signals there (the reference-mask overlap above all) look worse on right answers. This runs the
    same self-supervised procedure (:func:`calibrate_confidence`) on the whole cascade, with ``n``
    emulated grasps drawn from :data:`CASCADE_CALIBRATION_SCALE` × the outer set's trained range.
    The object must be held at its reference grasp. Failure handling as :func:`calibrate_confidence`."""
    from skilladapt.learning.cascade_set import INNER, is_cascade
    from skilladapt.learning.loader import load_aligner

    model_dir = Path(model_dir)
    if not is_cascade(model_dir):
        raise InvalidInputError(f"{model_dir} is not a cascade model set (no cascade.json)")
    symmetry = _symmetry(read_bundle(model_dir / INNER), model_dir / INNER / BUNDLE)
    family = read_grasp_family(model_dir)
    aligner = load_aligner(model_dir, device=device)
    if not isinstance(aligner, CascadeAligner):  # is_cascade said it is one
        raise CorruptStateError(f"{model_dir}: did not load as a cascade")
    r = aligner.outer.coarse.ranges.scaled(CASCADE_CALIBRATION_SCALE)
    records = emulated_alignments(
        aligner,
        robot,
        camera,
        n=n,
        seed=seed,
        translation_m=r.translation_m,
        rotation_rad=r.rotation_rad,
        symmetry=symmetry,
        grasp_family=family,
    )
    model = _fit(records, f"the cascade {model_dir}", strict)
    model.calibration["records"] = records  # kept either way: what a failed calibration saw
    model.calibration["servo_models"] = aligner.servo_models
    model.calibration["n_per_variant"] = n
    model.calibration["grasp_range"] = {"translation_m": list(r.translation_m), "rotation_rad": list(r.rotation_rad)}
    record_grasp_family(model, family)
    model.save(model_dir / CONFIDENCE)
    return model

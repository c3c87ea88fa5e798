"""Loading a trained model directory as an aligner (:func:`load_aligner`), verifying every file.

What the directory holds and how each file is checked: :mod:`skilladapt.learning.bundle`. Also
importable from :mod:`skilladapt.learning.pipeline`.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
import torch

from skilladapt.errors import CorruptStateError, InvalidInputError
from skilladapt.geometry import se3
from skilladapt.learning.align.cascade import CascadeAligner
from skilladapt.learning.align.model import AlignmentModel
from skilladapt.learning.align.servo import ServoConfig, VisualServoAligner
from skilladapt.learning.bundle import (
    BUNDLE,
    CAMERA_REFERENCE,
    CONFIDENCE,
    EEF_REFERENCE_MASK,
    EEF_SEGMENTER,
    OBJECT_REFERENCE_MASK,
    bundle_member,
    checked_settings,
    load_mask,
    read_bundle,
    read_grasp_family,
)
from skilladapt.learning.cascade_set import INNER, OUTER, is_cascade, read_cascade
from skilladapt.learning.confidence import ConfidenceModel, calibrated_for, calibrated_grasp_family
from skilladapt.learning.device import resolve_device
from skilladapt.learning.segment.train import Segmenter

log = logging.getLogger(__name__)


def load_aligner(
    model_dir: Path,
    *,
    object_name: str | None = None,
    modality: str | None = None,
    servo: ServoConfig | None = None,
    fine: bool | None = None,
    device: str | torch.device | None = None,
) -> VisualServoAligner | CascadeAligner:
    """The aligner of a trained model directory (verifies every file): a :class:`VisualServoAligner`,
    or for a cascade model set (:mod:`skilladapt.learning.cascade_set`) a :class:`CascadeAligner`
    of its two members.

    ``fine``: end the servo with the fine model g (True) or use f alone (False); None follows the
    bundle's ``use_fine``, chosen at calibration (:func:`calibrate_confidence`), g when unset.
    ``servo`` and ``fine`` apply to a cascade's inner (finishing) set.
    ``device``: where the networks run (:func:`skilladapt.learning.device.resolve_device`: ``"cpu"``,
    the default, ``"cuda"``, ``"auto"`` for CUDA when present).
    A grasp family declared with the models (``grasp_family.json``,
    :func:`skilladapt.learning.bundle.write_grasp_family`) is the aligner's ``grasp_family``: a
    :class:`~skilladapt.adaptation.adapter.GraspAdapter` projects the object's alignments onto it."""
    model_dir = Path(model_dir)
    if is_cascade(model_dir):
        m = read_cascade(model_dir)
        kw: dict[str, Any] = {"object_name": object_name, "modality": modality, "device": device}
        outer = load_servo_aligner(model_dir / OUTER, **kw)
        inner = load_servo_aligner(model_dir / INNER, servo=servo, fine=fine, **kw)
        if (outer.coarse.object_name, outer.coarse.spec.modality) != (
            inner.coarse.object_name,
            inner.coarse.spec.modality,
        ):
            raise CorruptStateError(
                f"{model_dir}: the cascade's two model sets are for different objects or modalities"
            )
        cascade = CascadeAligner(
            outer,
            inner,
            time_budget_s=m.time_budget_s,
            outer_budget_s=m.outer_budget_s,
            confidence_model=read_confidence(model_dir),
        )
        cascade.grasp_family = _declared_family(model_dir, cascade.confidence_model)
        return cascade
    return load_servo_aligner(
        model_dir, object_name=object_name, modality=modality, servo=servo, fine=fine, device=device
    )


def load_servo_aligner(
    model_dir: Path,
    *,
    object_name: str | None = None,
    modality: str | None = None,
    servo: ServoConfig | None = None,
    fine: bool | None = None,
    device: str | torch.device | None = None,
) -> VisualServoAligner:
    """The :class:`VisualServoAligner` of one trained model directory (not a cascade); the options
    as :func:`load_aligner`'s."""
    model_dir = Path(model_dir)
    if is_cascade(model_dir):
        raise InvalidInputError(f"{model_dir} is a cascade model set: load it with load_aligner")
    dev = resolve_device(device)
    bpath = model_dir / BUNDLE
    b = read_bundle(model_dir)
    name, mod = b.object, b.modality
    if not b.complete:
        log.warning("%s: a training budget cut these models short (bundle complete=false)", model_dir)
    if object_name is not None and name != object_name:
        raise InvalidInputError(f"models in {model_dir} are for object {name!r}, not {object_name!r}")
    if modality is not None and mod != modality:
        raise InvalidInputError(f"models in {model_dir} are for modality {mod!r}, not {modality!r}")
    seg = Segmenter.load(
        bundle_member(model_dir, b.segmenter, "segmenter"), role="object", object_name=name, modality=mod, device=dev
    )
    f = AlignmentModel.load(
        bundle_member(model_dir, b.coarse, "coarse model"), object_name=name, modality=mod, role="coarse", device=dev
    )
    use_fine = (b.use_fine is not False) if fine is None else fine
    g = (
        AlignmentModel.load(
            bundle_member(model_dir, b.fine, "fine model"), object_name=name, modality=mod, role="fine", device=dev
        )
        if b.fine and use_fine
        else None
    )
    if b.R_world_eef is None:
        raise CorruptStateError(f"{bpath}: malformed R_world_eef (it lacks 'R_world_eef')")
    same = np.allclose(f.R_world_eef, b.R_world_eef) and (g is None or np.allclose(g.R_world_eef, f.R_world_eef))
    if not same:
        raise CorruptStateError(f"{model_dir}: the models disagree on the reference pose")
    if servo is None:
        servo = ServoConfig(**checked_settings(b.servo, ServoConfig, f"{bpath}: servo"))
    se3.check_rigid(f.R_world_eef, "R_world_eef")
    eef_ref = load_mask(model_dir / EEF_REFERENCE_MASK, seg.spec.resolution)
    obj_ref = load_mask(model_dir / OBJECT_REFERENCE_MASK, seg.spec.resolution)
    conf = read_confidence(model_dir)
    eef_seg = (
        Segmenter.load(model_dir / EEF_SEGMENTER, role="eef", modality=mod, device=dev)
        if (model_dir / f"{EEF_SEGMENTER}.json").is_file()
        else None
    )
    aligner = VisualServoAligner(
        seg,
        f,
        g,
        servo,
        reference_area_px=b.reference_area_px,
        eef_reference_mask=eef_ref,
        object_reference_mask=obj_ref,
        confidence_model=conf,
        reference_depth_m=b.reference_depth_m,
        eef_segmenter=eef_seg,
    )
    # a reference view stored with the models (CameraReference.save(model_dir / "camera_reference")):
    # GraspAdapter then checks the camera has not moved before every alignment
    if (model_dir / f"{CAMERA_REFERENCE}.json").is_file():
        from skilladapt.adaptation.camera_check import CameraReference

        aligner.camera_reference = CameraReference.load(model_dir / CAMERA_REFERENCE)
    aligner.grasp_family = _declared_family(model_dir, conf)
    return aligner


def _declared_family(model_dir: Path, conf: ConfidenceModel | None) -> Any:
    """The grasp family declared with the models; a warning when their confidence was calibrated
    with another (or none): its thresholds were set on alignments judged otherwise than deployed."""
    family = read_grasp_family(model_dir)
    if conf is not None and not conf.calibration.get("failed") and not calibrated_for(conf, family):
        log.warning(
            "%s: the confidence was calibrated with grasp family %s, the models now declare %s; "
            "run skilladapt calibrate to calibrate it for the declared one",
            model_dir,
            calibrated_grasp_family(conf),
            None if family is None else family.to_json(),
        )
    return family


def read_confidence(model_dir: Path) -> ConfidenceModel | None:
    """The calibrated confidence model of a model (or cascade) directory, None if uncalibrated."""
    cpath = model_dir / CONFIDENCE
    if not (cpath.exists() or cpath.is_symlink()):
        return None
    return ConfidenceModel.load(cpath)

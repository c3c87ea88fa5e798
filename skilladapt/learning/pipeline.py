"""The learning pipeline as functions the CLI calls (paper Algorithm 1, then Algorithms 2-3's aligner).

::

    robot + camera --collect_eef-->    eef dataset     (once per robot, nothing in the gripper)
    robot + camera --collect_object--> object dataset  (per object, reference grasp held)
    train_segmenters(object_ds, eef_ds, model_dir)     -> eef_segmenter, object_segmenter
    train_alignment(object_ds, model_dir)              -> f (coarse), g (fine), bundle.json
    load_aligner(model_dir)                            -> VisualServoAligner (an Aligner); of a
                                                          cascade set, a CascadeAligner

    calibrate_confidence(model_dir, robot, camera)     -> confidence.json, the bundle's use_fine

Configs are dataclasses (:mod:`skilladapt.learning.presets`): :meth:`PipelineConfig.tiny` is for
tests/CI (seconds), :meth:`PipelineConfig.default` for the real demo (minutes on a 2-core CPU).
:func:`load_aligner` lives in :mod:`skilladapt.learning.loader`, :func:`calibrate_confidence` in
:mod:`skilladapt.learning.calibration`; all are importable from here. Training stops on
steps and epochs; a wall-clock ``budget_s`` is an opt-in of the training configs, and a model it
cuts short makes the bundle say ``"complete": false`` (its checkpoint is kept to resume from).

The model directory's files and how they are read safely: :mod:`skilladapt.learning.bundle`.
``device`` (training and loading): :func:`skilladapt.learning.device.resolve_device`, default the CPU.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import InvalidInputError
from skilladapt.geometry.symmetry import Symmetry
from skilladapt.io import clean_temporary_files
from skilladapt.learning.align.servo import ServoConfig as ServoConfig
from skilladapt.learning.align.train import AlignTrainConfig, build_training_set, subset_indices, train_alignment_model
from skilladapt.learning.bundle import BUNDLE as BUNDLE
from skilladapt.learning.bundle import CAMERA_REFERENCE, COARSE, EEF_SEGMENTER, FINE, OBJECT_SEGMENTER, Bundle
from skilladapt.learning.bundle import CONFIDENCE as CONFIDENCE
from skilladapt.learning.bundle import EEF_REFERENCE_MASK as EEF_REFERENCE_MASK
from skilladapt.learning.bundle import OBJECT_REFERENCE_MASK as OBJECT_REFERENCE_MASK
from skilladapt.learning.bundle import bundle_complete as bundle_complete
from skilladapt.learning.bundle import read_bundle as read_bundle
from skilladapt.learning.bundle import save_mask as save_mask
from skilladapt.learning.bundle import write_bundle as write_bundle
from skilladapt.learning.calibration import calibrate_cascade as calibrate_cascade
from skilladapt.learning.calibration import calibrate_confidence as calibrate_confidence
from skilladapt.learning.checkpoint import remove_checkpoint
from skilladapt.learning.collect import DEFAULT_FINE_SCALE, MoveFn, collect
from skilladapt.learning.dataset import Dataset
from skilladapt.learning.loader import load_aligner as load_aligner
from skilladapt.learning.loader import load_servo_aligner as load_servo_aligner
from skilladapt.learning.modelio import InputSpec
from skilladapt.learning.presets import PRESETS as PRESETS
from skilladapt.learning.presets import TINY_RANGES as TINY_RANGES
from skilladapt.learning.presets import WIDE_RANGES as WIDE_RANGES
from skilladapt.learning.presets import CollectConfig as CollectConfig
from skilladapt.learning.presets import PipelineConfig as PipelineConfig
from skilladapt.learning.presets import preset as preset
from skilladapt.learning.ranges import Ranges
from skilladapt.learning.segment.train import (
    Segmenter,
    prepare_all,
    train_eef_segmenter,
    train_object_segmenter,
)
from skilladapt.protocols import Camera, Robot
from skilladapt.types import F64

log = logging.getLogger(__name__)


# --------------------------------------------------------------------------------------------
# collection
# --------------------------------------------------------------------------------------------


def _collect(
    robot: Robot,
    camera: Camera,
    out_dir: Path,
    c: CollectConfig,
    *,
    kind: str,
    object_name: str,
    n_samples: int,
    seed: int,
    R_world_eef: F64 | None,
    move: MoveFn | None,
    progress: bool,
    rig: dict[str, Any] | None = None,
) -> Dataset:
    return collect(
        robot,
        camera,
        Path(out_dir),
        n_samples=n_samples,
        kind=kind,
        object_name=object_name,
        modality=c.modality,
        R_world_eef=R_world_eef,
        ranges=c.ranges,
        fine_scale=c.fine_scale,
        fine_fraction=c.fine_fraction,
        seed=seed,
        chunk_size=c.chunk_size,
        move=move,
        progress=progress,
        rig=rig,
    )


def collect_object(
    robot: Robot,
    camera: Camera,
    out_dir: Path,
    *,
    object_name: str,
    config: CollectConfig | None = None,
    R_world_eef: F64 | None = None,
    move: MoveFn | None = None,
    progress: bool = True,
    rig: dict[str, Any] | None = None,
) -> Dataset:
    """Algorithm 1's collection with the object held at its reference grasp (resumes a partial one).

    ``rig``: a JSON-able description of what collects (camera, scene, object; ``"fingerprint"``
    identifies it), written into the dataset's manifest; resuming under another rig is refused."""
    c = config or CollectConfig()
    return _collect(
        robot,
        camera,
        out_dir,
        c,
        kind="object",
        object_name=object_name,
        n_samples=c.n_samples,
        seed=c.seed,
        R_world_eef=R_world_eef,
        move=move,
        progress=progress,
        rig=rig,
    )


def collect_eef(
    robot: Robot,
    camera: Camera,
    out_dir: Path,
    *,
    config: CollectConfig | None = None,
    R_world_eef: F64 | None = None,
    move: MoveFn | None = None,
    progress: bool = True,
    rig: dict[str, Any] | None = None,
) -> Dataset:
    """The once-per-robot collection with nothing in the gripper (EEF segmenter data, and the
    partner of each object sample: the same displacement sequence as :func:`collect_object`);
    ``rig`` as for :func:`collect_object`."""
    c = config or CollectConfig()
    return _collect(
        robot,
        camera,
        out_dir,
        c,
        kind="eef",
        object_name="eef",
        n_samples=c.n_eef_samples,
        seed=c.seed,  # the object collection's displacement sequence: pairs sample i with sample i
        R_world_eef=R_world_eef,
        move=move,
        progress=progress,
        rig=rig,
    )


# --------------------------------------------------------------------------------------------
# training
# --------------------------------------------------------------------------------------------


def train_segmenters(
    object_dataset_dir: Path,
    eef_dataset_dir: Path | None,
    model_dir: Path,
    *,
    config: PipelineConfig | None = None,
    eef_segmenter: Path | None = None,
    progress: bool = True,
    device: str | None = None,
) -> dict[str, Path]:
    """Train (or reuse) the EEF segmenter, then the object segmenter, into ``model_dir``.

    ``eef_segmenter``: an existing EEF segmenter to reuse (it is trained once per robot); else it
    is trained from ``eef_dataset_dir`` (or reused from ``model_dir`` if already there). The object
    segmenter's targets pair each object sample with the EEF-only sample at the same pose in
    ``eef_dataset_dir`` when there is one. Raises :class:`SegmentationQualityError` when the
    object segmentation is unusable. ``device``: where they train (default the CPU).
    """
    cfg = config or PipelineConfig()
    model_dir = Path(model_dir)
    model_dir.mkdir(parents=True, exist_ok=True)
    obj_ds = Dataset.open(object_dataset_dir, require_complete=True)
    eef_path = model_dir / EEF_SEGMENTER
    reuse = None
    if eef_segmenter is None and eef_path.with_suffix(".json").exists():
        reuse = Segmenter.load(eef_path, role="eef", modality=obj_ds.modality, device=device)
        if not reuse.complete:
            log.warning("%s was cut short by a time budget: trained again", eef_path.with_suffix(".json"))
            reuse = None
    if eef_segmenter is not None:
        eef = Segmenter.load(eef_segmenter, role="eef", modality=obj_ds.modality, device=device)
        eef.save(eef_path)
    elif reuse is not None:
        eef = reuse
    else:
        if eef_dataset_dir is None:
            raise InvalidInputError("no EEF segmenter given and no EEF dataset to train one from")
        eef_ds0 = Dataset.open(eef_dataset_dir, require_complete=True)
        eef = train_eef_segmenter(eef_ds0, cfg.segmenter, progress, device=device)
        eef.save(eef_path)
    eef_ds = None if eef_dataset_dir is None else Dataset.open(eef_dataset_dir, require_complete=True)
    obj, _ = train_object_segmenter(obj_ds, eef, cfg.segmenter, progress, eef_dataset=eef_ds, device=device)
    obj.save(model_dir / OBJECT_SEGMENTER)
    return {
        "eef_segmenter": eef_path.with_suffix(".json"),
        "object_segmenter": (model_dir / OBJECT_SEGMENTER).with_suffix(".json"),
    }


def train_alignment(
    object_dataset_dir: Path,
    model_dir: Path,
    *,
    config: PipelineConfig | None = None,
    progress: bool = True,
    train_fine: bool = True,
    symmetry: Symmetry | None = None,
    device: str | None = None,
) -> dict[str, Any]:
    """Train f (coarse) and g (fine) with the segmenters in ``model_dir``; writes ``bundle.json``.

    ``symmetry``: the object's declared symmetry (:mod:`skilladapt.geometry.symmetry`); every label is
    replaced by its canonical equivalent, so the unobservable rotation is never learned or punished.
    Resumes an interrupted training from its checkpoint ``model_dir/<f|g>.ckpt.{safetensors,json}``
    (deleted once the model is complete; an old pickled ``<f|g>.ckpt`` is deleted unread). The
    bundle's ``complete`` is False when an opt-in ``budget_s`` cut a model (or a segmenter) short.
    ``device``: where the models train and the segmenters run (default the CPU).
    """
    cfg = config or PipelineConfig()
    model_dir = Path(model_dir)
    clean_temporary_files(model_dir)
    ds = Dataset.open(object_dataset_dir, require_complete=True)
    name = ds.manifest.object
    eef = Segmenter.load(model_dir / EEF_SEGMENTER, role="eef", modality=ds.modality, device=device)
    obj = Segmenter.load(
        model_dir / OBJECT_SEGMENTER, role="object", object_name=name, modality=ds.modality, device=device
    )
    samples = ds.load()
    if symmetry is not None:
        samples = replace(samples, label=symmetry.canonical(samples.label))
    p = obj.predict_small(prepare_all(samples, obj.spec)) > obj.threshold
    masks = np.stack([obj.spec.unwarp_mask(m) for m in p])
    ref_frame = ds.reference_frame()
    eef_ref = eef.predict(ref_frame)
    save_mask(model_dir / EEF_REFERENCE_MASK, eef_ref)
    obj_ref = obj.predict(ref_frame)
    save_mask(model_dir / OBJECT_REFERENCE_MASK, obj_ref)
    ref_area = float(obj_ref.sum())
    depth_far_m, depth_scale_m = obj.spec.depth_far_m, obj.spec.depth_scale_m
    depth_ref = reference_depth(ref_frame.depth, obj_ref) if cfg.depth_window_m is not None else None
    if depth_ref is not None and cfg.depth_window_m is not None:
        depth_far_m, depth_scale_m = depth_ref + cfg.depth_window_m, cfg.depth_window_m
    base = InputSpec(ds.modality, ds.manifest.resolution, cfg.coarse.size, None, depth_far_m, depth_scale_m)
    out: dict[str, Any] = {}
    complete = eef.complete and obj.complete
    jobs: list[tuple[str, str, Ranges, AlignTrainConfig]] = [(COARSE, "coarse", ds.manifest.ranges, cfg.coarse)]
    if train_fine:
        fr = ds.manifest.fine_ranges or ds.manifest.ranges.scaled(DEFAULT_FINE_SCALE)
        jobs.append((FINE, "fine", fr, cfg.fine))
    for fname, role, ranges, tcfg in jobs:
        idx = None if role == "coarse" else subset_indices(samples, ranges)
        ts = build_training_set(samples, masks, eef_ref, replace(base, size=tcfg.size), ranges, tcfg, idx)
        ck = model_dir / f"{fname}.ckpt"
        model = train_alignment_model(
            ts,
            role=role,
            R_world_eef=ds.R_world_eef,
            object_name=name,
            config=tcfg,
            checkpoint=ck,
            progress=progress,
            device=device,
        )
        model.stats["dataset"] = str(ds.root)
        out[role] = model.save(model_dir / fname)
        if model.stats["complete"]:
            remove_checkpoint(ck)
        complete = complete and bool(model.stats["complete"])
        keys = ("val", "val_identity", "img_per_s", "epochs", "seconds", "complete")
        out[f"{role}_stats"] = {k: model.stats[k] for k in keys}
    out["complete"] = complete
    write_bundle(
        model_dir,
        Bundle(
            object=name,
            modality=ds.modality,
            R_world_eef=ds.R_world_eef,
            reference_area_px=ref_area,
            reference_depth_m=depth_ref,
            segmenter=OBJECT_SEGMENTER,
            coarse=COARSE,
            fine=FINE if train_fine else None,
            servo=asdict(cfg.servo),
            symmetry=None if symmetry is None else symmetry.to_json(),
            complete=complete,
        ),
    )
    if ref_frame.rgb is not None:
        # the camera's view at collection, stored with the models: GraspAdapter checks the live camera
        # against it before every alignment (CameraMovedError when it moved; load_aligner loads it)
        from skilladapt.adaptation.camera_check import CameraReference

        CameraReference.from_frame(ref_frame).save(model_dir / CAMERA_REFERENCE)
    if not complete:
        log.warning("%s: a training budget cut a model short; the bundle says complete=false", model_dir)
    return out


def reference_depth(depth: NDArray[Any] | None, mask: NDArray[np.bool_]) -> float | None:
    """Median depth (m) of the valid pixels under ``mask``: what the depth input is centred on.
    None for an RGB frame, or when the mask covers no valid depth (the fixed normalisation is kept)."""
    if depth is None:
        return None
    d = np.asarray(depth, np.float64)[np.asarray(mask, bool)]
    d = d[np.isfinite(d) & (d > 0)]
    return float(np.median(d)) if d.size else None

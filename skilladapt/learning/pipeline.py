"""The learning pipeline as functions the CLI calls (paper Algorithm 1, then Algorithms 2-3's aligner).

::

    robot + camera --collect_eef-->    eef dataset     (once per robot, nothing in the gripper)
    robot + camera --collect_object--> object dataset  (per object, reference grasp held)
    train_segmenters(object_ds, eef_ds, model_dir)     -> eef_segmenter, object_segmenter
    train_alignment(object_ds, model_dir)              -> f (coarse), g (fine), bundle.json
    load_aligner(model_dir)                            -> VisualServoAligner (an Aligner)

Configs are dataclasses; :meth:`PipelineConfig.tiny` is for tests/CI (seconds),
:meth:`PipelineConfig.default` for the real demo (minutes on a 2-core CPU). Training stops on
steps and epochs; a wall-clock ``budget_s`` is an opt-in of the training configs, and a model it
cuts short makes the bundle say ``"complete": false`` (its checkpoint is kept to resume from).

The model directory's files and how they are read safely: :mod:`skilladapt.learning.bundle`.
"""

from __future__ import annotations

import json
import logging
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import AlignmentError, CorruptStateError, InvalidInputError
from skilladapt.geometry import se3
from skilladapt.geometry.symmetry import Symmetry
from skilladapt.io import MAX_JSON_BYTES, atomic_write_json, clean_temporary_files, read_json
from skilladapt.learning.align.calibrate import emulated_alignments, fit_confidence, selection_score
from skilladapt.learning.align.model import AlignmentModel
from skilladapt.learning.align.servo import ServoConfig, VisualServoAligner
from skilladapt.learning.align.train import AlignTrainConfig, build_training_set, subset_indices, train_alignment_model
from skilladapt.learning.bundle import (
    BUNDLE,
    CAMERA_REFERENCE,
    COARSE,
    CONFIDENCE,
    EEF_REFERENCE_MASK,
    EEF_SEGMENTER,
    FINE,
    OBJECT_REFERENCE_MASK,
    OBJECT_SEGMENTER,
    bundle_complete,
    bundle_member,
    checked_settings,
    load_mask,
    optional_number,
    read_bundle,
    save_mask,
)
from skilladapt.learning.checkpoint import remove_checkpoint
from skilladapt.learning.collect import DEFAULT_FINE_FRACTION, DEFAULT_FINE_SCALE, DEFAULT_RANGES, MoveFn, collect
from skilladapt.learning.confidence import ConfidenceModel
from skilladapt.learning.dataset import Dataset, Ranges
from skilladapt.learning.modelio import InputSpec
from skilladapt.learning.segment.train import (
    Segmenter,
    SegmenterConfig,
    prepare_all,
    train_eef_segmenter,
    train_object_segmenter,
)
from skilladapt.protocols import Camera, Robot
from skilladapt.types import F64

log = logging.getLogger(__name__)


#: narrower ranges for the tiny preset (a tiny model cannot cover the full range in seconds)
TINY_RANGES = Ranges((0.03, 0.01, 0.02), (float(np.deg2rad(20.0)), float(np.deg2rad(20.0)), float(np.deg2rad(5.0))))
#: the wide preset's ranges: the whole range the benchmarks draw deployment grasps from when the
#: reference grasp is the skill grasp (±10 cm along the handle, ±90° about the closing axis E y,
#: ±8 mm deeper, plus a margin), not ±5 cm / ±45° on each side of a reference between two grasps
WIDE_RANGES = Ranges((0.11, 0.015, 0.04), (float(np.deg2rad(45.0)), float(np.deg2rad(90.0)), float(np.deg2rad(10.0))))


@dataclass
class CollectConfig:
    n_samples: int = 3000
    #: the EEF-only collection repeats the object collection's displacement sequence (same seed,
    #: ranges), so every object sample has a partner at the same pose (paired segmentation targets)
    n_eef_samples: int = 3000
    modality: str = "rgb"
    ranges: Ranges = DEFAULT_RANGES
    fine_scale: float = DEFAULT_FINE_SCALE
    fine_fraction: float = DEFAULT_FINE_FRACTION
    seed: int = 0
    chunk_size: int = 256


@dataclass
class PipelineConfig:
    collect: CollectConfig = field(default_factory=CollectConfig)
    segmenter: SegmenterConfig = field(default_factory=SegmenterConfig)
    coarse: AlignTrainConfig = field(default_factory=AlignTrainConfig)
    fine: AlignTrainConfig = field(default_factory=AlignTrainConfig)
    servo: ServoConfig = field(default_factory=ServoConfig)
    # depth channels of the alignment networks are centred on the object's depth in the reference
    # frame: (d_ref + w - d) / w. Normalised over the whole scene's depth range (the segmenters'
    # choice: far = the backdrop) the encoder learns nothing of a 1 cm offset along the line of
    # sight (scripts/depth_offset_check.py: slope 0.00 against 0.93 centred). None keeps the
    # segmenters' normalisation. No effect on RGB models.
    depth_window_m: float | None = 0.10
    # emulated alignments of the confidence calibration, per variant (f alone, f then g): more make
    # the choice between them and the thresholds steadier (not part of what is trained)
    calibration_n: int = 24

    @staticmethod
    def tiny() -> PipelineConfig:
        """Seconds on one CPU thread: for tests and CI, not for accuracy. Epoch- and step-limited
        (the wall-clock budgets are only a safety net), so results do not depend on machine load."""
        align = AlignTrainConfig(size=32, widths=(8, 16, 32), hidden=64, batch=16, lr=3e-3, epochs=30, n_backgrounds=64)
        return PipelineConfig(
            collect=CollectConfig(
                n_samples=400,
                n_eef_samples=400,
                chunk_size=128,
                ranges=TINY_RANGES,
                fine_scale=0.4,
                fine_fraction=0.6,
            ),
            segmenter=SegmenterConfig(size=48, widths=(8, 16, 32), steps=200, batch=8),
            coarse=align,
            fine=replace(align),
            servo=ServoConfig(time_budget_s=5.0),
        )

    @staticmethod
    def default() -> PipelineConfig:
        """The demo: 3000 samples; f on 48² crops (40 epochs), g on 64² crops (60 epochs), each with
        one encoder shared by the position and orientation heads (half the compute of two: more
        epochs in the time, which on 2 CPU cores buys more accuracy than the second encoder)."""
        return PipelineConfig(
            collect=CollectConfig(),
            segmenter=SegmenterConfig(size=64, widths=(8, 16, 32), steps=1000, batch=16),
            # f only has to bring the grasp into g's range: a cheaper 48² input, one shared encoder;
            # g decides the final accuracy, so it gets the larger share of the time
            coarse=AlignTrainConfig(size=48, separate=False, epochs=40),
            fine=AlignTrainConfig(size=64, separate=False, epochs=60),
            # measured (sim hammer, 20 emulated pairs): switching to g earlier (g's range is ±15 mm /
            # ±11°) with a stiffer gain reaches the 5-s accuracy of the old settings in 2 s of robot time
            servo=ServoConfig(
                time_budget_s=2.0, gain=0.8, switch_tol_m=0.012, switch_tol_rad=0.1, coarse_fraction=0.35
            ),
            # measured: with 24 the choice of f or f then g went the wrong way on close calls (the
            # wrench's depth models: f->g chosen, f alone 0.16 mm / 0.18° better on 20 held-out pairs)
            calibration_n=48,
        )

    @staticmethod
    def wide() -> PipelineConfig:
        """The default models over :data:`WIDE_RANGES`, with a third more samples (4000) for the
        wider box: for skills whose grasps may differ from the reference grasp by up to 90°."""
        cfg = PipelineConfig.default()
        cfg.collect.ranges = WIDE_RANGES
        cfg.collect.n_samples = cfg.collect.n_eef_samples = 4000
        # up to 90° to turn: the baselines' 5 s of robot time (the default's 2 s is 8 steps of 8°), more
        # of it for f, and 12° steps (0.17 s each at the arm's 1.2 rad/s)
        cfg.servo = replace(cfg.servo, time_budget_s=5.0, coarse_fraction=0.6, max_step_rad=float(np.deg2rad(12.0)))
        return cfg

    def to_json(self) -> dict[str, Any]:
        return json.loads(json.dumps(asdict(self), default=str))


PRESETS = {"tiny": PipelineConfig.tiny, "default": PipelineConfig.default, "wide": PipelineConfig.wide}


def preset(name: str) -> PipelineConfig:
    if name not in PRESETS:
        raise InvalidInputError(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}")
    return PRESETS[name]()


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
) -> dict[str, Path]:
    """Train (or reuse) the EEF segmenter, then the object segmenter, into ``model_dir``.

    ``eef_segmenter``: an existing EEF segmenter to reuse (it is trained once per robot); else it
    is trained from ``eef_dataset_dir`` (or reused from ``model_dir`` if already there). The object
    segmenter's targets pair each object sample with the EEF-only sample at the same pose in
    ``eef_dataset_dir`` when there is one. Raises :class:`SegmentationQualityError` when the
    object segmentation is unusable.
    """
    cfg = config or PipelineConfig()
    model_dir = Path(model_dir)
    model_dir.mkdir(parents=True, exist_ok=True)
    obj_ds = Dataset.open(object_dataset_dir, require_complete=True)
    eef_path = model_dir / EEF_SEGMENTER
    reuse = None
    if eef_segmenter is None and eef_path.with_suffix(".json").exists():
        reuse = Segmenter.load(eef_path, role="eef", modality=obj_ds.modality)
        if not reuse.complete:
            log.warning("%s was cut short by a time budget: trained again", eef_path.with_suffix(".json"))
            reuse = None
    if eef_segmenter is not None:
        eef = Segmenter.load(eef_segmenter, role="eef", modality=obj_ds.modality)
        eef.save(eef_path)
    elif reuse is not None:
        eef = reuse
    else:
        if eef_dataset_dir is None:
            raise InvalidInputError("no EEF segmenter given and no EEF dataset to train one from")
        eef = train_eef_segmenter(Dataset.open(eef_dataset_dir, require_complete=True), cfg.segmenter, progress)
        eef.save(eef_path)
    eef_ds = None if eef_dataset_dir is None else Dataset.open(eef_dataset_dir, require_complete=True)
    obj, _ = train_object_segmenter(obj_ds, eef, cfg.segmenter, progress, eef_dataset=eef_ds)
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
) -> dict[str, Any]:
    """Train f (coarse) and g (fine) with the segmenters in ``model_dir``; writes ``bundle.json``.

    ``symmetry``: the object's declared symmetry (:mod:`skilladapt.geometry.symmetry`); every label is
    replaced by its canonical equivalent, so the unobservable rotation is never learned or punished.
    Resumes an interrupted training from its checkpoint ``model_dir/<f|g>.ckpt.{safetensors,json}``
    (deleted once the model is complete; an old pickled ``<f|g>.ckpt`` is deleted unread). The
    bundle's ``complete`` is False when an opt-in ``budget_s`` cut a model (or a segmenter) short.
    """
    cfg = config or PipelineConfig()
    model_dir = Path(model_dir)
    clean_temporary_files(model_dir)
    ds = Dataset.open(object_dataset_dir, require_complete=True)
    name = ds.manifest.object
    eef = Segmenter.load(model_dir / EEF_SEGMENTER, role="eef", modality=ds.modality)
    obj = Segmenter.load(model_dir / OBJECT_SEGMENTER, role="object", object_name=name, modality=ds.modality)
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
            ts, role=role, R_world_eef=ds.R_world_eef, object_name=name, config=tcfg, checkpoint=ck, progress=progress
        )
        model.stats["dataset"] = str(ds.root)
        out[role] = model.save(model_dir / fname)
        if model.stats["complete"]:
            remove_checkpoint(ck)
        complete = complete and bool(model.stats["complete"])
        keys = ("val", "val_identity", "img_per_s", "epochs", "seconds", "complete")
        out[f"{role}_stats"] = {k: model.stats[k] for k in keys}
    out["complete"] = complete
    atomic_write_json(
        model_dir / BUNDLE,
        {
            "format": "skilladapt-bundle",
            "version": 1,
            "object": name,
            "modality": ds.modality,
            "R_world_eef": ds.R_world_eef.tolist(),
            "reference_area_px": ref_area,
            "reference_depth_m": depth_ref,
            "segmenter": OBJECT_SEGMENTER,
            "coarse": COARSE,
            "fine": FINE if train_fine else None,
            "servo": asdict(cfg.servo),
            "symmetry": None if symmetry is None else symmetry.to_json(),
            "complete": complete,
        },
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


def load_aligner(
    model_dir: Path,
    *,
    object_name: str | None = None,
    modality: str | None = None,
    servo: ServoConfig | None = None,
    fine: bool | None = None,
) -> VisualServoAligner:
    """The :class:`VisualServoAligner` of a trained model directory (verifies every file).

    ``fine``: end the servo with the fine model g (True) or use f alone (False); None follows the
    bundle's ``use_fine``, chosen at calibration (:func:`calibrate_confidence`), g when unset."""
    model_dir = Path(model_dir)
    bpath = model_dir / BUNDLE
    b = read_bundle(model_dir)
    try:
        name, mod = str(b["object"]), str(b["modality"])
    except KeyError as e:
        raise CorruptStateError(f"{bpath} cannot be read: it lacks {e}") from e
    if not bundle_complete(b):
        log.warning("%s: a training budget cut these models short (bundle complete=false)", model_dir)
    if object_name is not None and name != object_name:
        raise InvalidInputError(f"models in {model_dir} are for object {name!r}, not {object_name!r}")
    if modality is not None and mod != modality:
        raise InvalidInputError(f"models in {model_dir} are for modality {mod!r}, not {modality!r}")
    seg = Segmenter.load(
        bundle_member(model_dir, b.get("segmenter"), "segmenter"), role="object", object_name=name, modality=mod
    )
    f = AlignmentModel.load(
        bundle_member(model_dir, b.get("coarse"), "coarse model"), object_name=name, modality=mod, role="coarse"
    )
    use_fine = bool(b.get("use_fine", True)) if fine is None else fine
    g = (
        AlignmentModel.load(
            bundle_member(model_dir, b["fine"], "fine model"), object_name=name, modality=mod, role="fine"
        )
        if b.get("fine") and use_fine
        else None
    )
    try:
        R_bundle = np.array(b["R_world_eef"], float)
        same = np.allclose(f.R_world_eef, R_bundle) and (g is None or np.allclose(g.R_world_eef, f.R_world_eef))
    except (KeyError, TypeError, ValueError) as e:
        raise CorruptStateError(f"{bpath}: malformed R_world_eef ({e})") from e
    if not same:
        raise CorruptStateError(f"{model_dir}: the models disagree on the reference pose")
    if servo is None:
        servo = ServoConfig(**checked_settings(b.get("servo", {}), ServoConfig, f"{bpath}: servo"))
    se3.check_rigid(f.R_world_eef, "R_world_eef")
    eef_ref = load_mask(model_dir / EEF_REFERENCE_MASK, seg.spec.resolution)
    obj_ref = load_mask(model_dir / OBJECT_REFERENCE_MASK, seg.spec.resolution)
    conf = None
    cpath = model_dir / CONFIDENCE
    if cpath.exists() or cpath.is_symlink():
        d = read_json(cpath, MAX_JSON_BYTES, "confidence model")
        if not isinstance(d, dict):
            raise CorruptStateError(f"{cpath} is not a confidence model (not a JSON object)")
        conf = ConfidenceModel.from_json(d, str(cpath))
    aligner = VisualServoAligner(
        seg,
        f,
        g,
        servo,
        reference_area_px=optional_number(b, "reference_area_px", bpath),
        eef_reference_mask=eef_ref,
        object_reference_mask=obj_ref,
        confidence_model=conf,
        reference_depth_m=optional_number(b, "reference_depth_m", bpath),
    )
    # a reference view stored with the models (CameraReference.save(model_dir / "camera_reference")):
    # GraspAdapter then checks the camera has not moved before every alignment
    if (model_dir / f"{CAMERA_REFERENCE}.json").is_file():
        from skilladapt.adaptation.camera_check import CameraReference

        aligner.camera_reference = CameraReference.load(model_dir / CAMERA_REFERENCE)
    return aligner


def calibrate_confidence(
    model_dir: Path, robot: Robot, camera: Camera, *, n: int = 24, seed: int = 0, strict: bool = False
) -> ConfidenceModel:
    """Calibrate the aligner's confidence thresholds (:mod:`skilladapt.learning.align.calibrate`) with the
    object held at its reference grasp; writes ``confidence.json`` that :func:`load_aligner` uses.

    It also chooses, on the same self-supervised alignments, whether the servo ends with the fine
    model g or uses f alone: both run on the same ``n`` emulated grasps and the lower
    :func:`~skilladapt.learning.align.calibrate.selection_score` wins (measured: with depth centred on the
    object, f alone is clearly the more accurate; with RGB the two are close). The choice is the
    bundle's ``use_fine``; :func:`load_aligner` follows it.

    When too few calibration alignments are right, the models cannot be trusted: the file then
    keeps the uncalibrated defaults, says so in ``source`` (the aligner reports it with every
    alignment) and the warning is logged; the error is re-raised with ``strict``."""
    model_dir = Path(model_dir)
    bpath = model_dir / BUNDLE
    bundle = read_bundle(model_dir)
    try:
        symmetry = Symmetry.from_json(bundle.get("symmetry"))
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise CorruptStateError(f"{bpath}: malformed symmetry ({type(e).__name__}: {e})") from e
    full = load_aligner(model_dir, fine=True)
    variants = {"f->g": full, "f": load_aligner(model_dir, fine=False)} if full.fine is not None else {"f": full}
    runs = {k: emulated_alignments(a, robot, camera, n=n, seed=seed, symmetry=symmetry) for k, a in variants.items()}
    scores = {k: selection_score(r) for k, r in runs.items()}
    chosen = min(scores, key=lambda k: (scores[k], k != "f->g"))  # a tie keeps g
    if bundle.get("fine"):
        bundle["use_fine"] = chosen == "f->g"
        atomic_write_json(bpath, bundle)
    records = runs[chosen]
    try:
        model = fit_confidence(records)
        model.calibration["records"] = records
    except AlignmentError as e:
        if strict:
            raise
        log.warning("confidence calibration of %s failed: %s", model_dir, e)
        model = ConfidenceModel(source=f"UNCALIBRATED: calibration failed ({e})", calibration={"failed": True})
    model.calibration["servo_models"] = chosen
    model.calibration["n_per_variant"] = n
    model.calibration["selection_scores"] = scores
    model.save(model_dir / CONFIDENCE)
    return model

"""``skilladapt collect | train | align | calibrate``: the learning pipeline's steps on any rig.

* ``collect`` runs Algorithm 1: the empty-gripper collection (once per robot and modality) and the
  object's (resumable: run it again after an interruption and it continues where it stopped);
* ``train`` collects what is missing, then segments, trains f and g and calibrates the confidence;
  it prints where the models are, how long each step took and what the calibration chose;
* ``align`` aligns the grasp held now with the trained models and prints X with its confidence
  (and, on a rig that knows the truth, such as the simulator, its error: evaluation only);
* ``calibrate`` runs the confidence calibration of trained models again (the previous file kept
  as ``confidence.prev.json``) and prints how many calibration alignments were right before and after.

Each step goes through the rig (:mod:`skilladapt.commands.rig`): a rig that does a step its own way
(the simulator's content-hashed caches) provides it; otherwise the step is the pipeline's function
(:mod:`skilladapt.learning.pipeline`) on the rig's robot and camera.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from skilladapt.commands.rig import Rig
from skilladapt.errors import InvalidInputError, SkillAdaptError
from skilladapt.geometry import se3
from skilladapt.geometry.grasp_family import (
    GRASP_FAMILY_NAMES,
    describe_grasp_family,
    grasp_family_named,
    project_with_info,
)
from skilladapt.geometry.metrics import transform_error
from skilladapt.learning.bundle import (
    BUNDLE,
    CONFIDENCE,
    bundle_complete,
    calibrated_for_grasp_family,
    read_bundle,
    read_grasp_family,
    write_grasp_family,
)
from skilladapt.learning.cascade_set import (
    CASCADE_PRESET,
    INNER,
    INNER_PRESET,
    OUTER,
    OUTER_PRESET,
    cascade_models_dir,
    cascade_ready,
    ensure_cascade,
    is_cascade,
)
from skilladapt.protocols import MODALITIES

if TYPE_CHECKING:
    from skilladapt.learning import pipeline

DEFAULT_MODELS_ROOT = Path("artifacts/models")
#: the presets of skilladapt.learning.presets (named here so building the parser does not import torch;
#: tests/test_cli.py keeps the two in step)
PRESET_NAMES = ("default", "tiny", "wide", CASCADE_PRESET)
PREV_CONFIDENCE = "confidence.prev.json"


# --------------------------------------------------------------------------------------------
# the steps, through the rig's own version where it has one
# --------------------------------------------------------------------------------------------


def object_name(rig: Rig, name: str) -> str:
    f = getattr(rig, "resolve_object", None)
    return str(f(name)) if f is not None else name


def model_dir(rig: Rig, obj: str, modality: str, preset: str, root: Path) -> Path:
    if preset == CASCADE_PRESET:  # beside its two members, wherever the rig keeps them
        return cascade_models_dir(
            model_dir(rig, obj, modality, OUTER_PRESET, root),
            model_dir(rig, obj, modality, INNER_PRESET, root),
            modality,
        )
    f = getattr(rig, "model_dir", None)
    if f is not None:
        return Path(f(obj, modality, preset, root))
    return Path(root) / obj / f"{modality}-{preset}" / "models"


def models_ready(rig: Rig, model_dir: Path) -> bool:
    """A bundle, complete (no model cut short by an opt-in training budget); the rig's own check if it has one.
    A cascade: its manifest and both members complete."""
    if is_cascade(model_dir):
        return cascade_ready(model_dir)
    f = getattr(rig, "models_ready", None)
    if f is not None:
        return bool(f(model_dir))
    if not (Path(model_dir) / BUNDLE).exists():
        return False
    try:
        return bundle_complete(read_bundle(model_dir))
    except SkillAdaptError:
        return False


def _config(preset: str, modality: str) -> pipeline.PipelineConfig:
    from skilladapt.learning import pipeline

    cfg = pipeline.preset(preset)
    cfg.collect.modality = modality
    return cfg


def ensure_datasets(rig: Rig, obj: str, modality: str, preset: str, root: Path, progress: bool) -> tuple[Path, Path]:
    from skilladapt.learning import pipeline

    if preset == CASCADE_PRESET:
        raise InvalidInputError(
            "the cascade preset collects twice (its wide and default members): collect with --preset wide and "
            "--preset default, or run train --preset cascade, which collects what is missing"
        )
    f = getattr(rig, "ensure_datasets", None)
    if f is not None:
        eef, data = f(obj, modality, preset, root, progress)
        return Path(eef), Path(data)
    cfg = _config(preset, modality)
    eef_dir, obj_dir = Path(root) / "eef" / modality, Path(root) / obj / f"data-{modality}"
    for held, out in ((None, eef_dir), (obj, obj_dir)):
        with rig.station(held, modality, "collect") as st:
            common: dict[str, Any] = {
                "config": cfg.collect,
                "R_world_eef": st.reference_pose,
                "move": st.move,
                "progress": progress,
                "rig": st.description,
            }
            if held is None:
                pipeline.collect_eef(st.robot, st.camera, out, **common)
            else:
                pipeline.collect_object(st.robot, st.camera, out, object_name=held, **common)
    return eef_dir, obj_dir


def _calibrate(rig: Rig, mdir: Path, obj: str, modality: str, preset: str, device: str | None) -> None:
    from skilladapt.learning import pipeline

    n = _config(preset, modality).calibration_n
    with rig.station(obj, modality, "calibrate") as st:
        pipeline.calibrate_confidence(mdir, st.robot, st.camera, n=n, **_device_kw(device))


def _calibrate_cascade(rig: Rig, mdir: Path, obj: str, modality: str, device: str | None) -> None:
    from skilladapt.learning import pipeline

    with rig.station(obj, modality, "calibrate") as st:
        pipeline.calibrate_cascade(mdir, st.robot, st.camera, **_device_kw(device))


def ensure_models(
    rig: Rig, obj: str, modality: str, preset: str, root: Path, progress: bool, device: str | None = None
) -> Path:
    """``device`` (None: the CPU) reaches a rig's own ``ensure_models`` as ``device=`` only when given.
    The cascade preset trains its two members (each as its preset would) and puts them together."""
    from skilladapt.learning import pipeline

    if preset == CASCADE_PRESET:
        mdir = ensure_cascade(lambda p: ensure_models(rig, obj, modality, p, root, progress, device), modality)
        if not (mdir / CONFIDENCE).exists():
            _calibrate_cascade(rig, mdir, obj, modality, device)
        return mdir
    f = getattr(rig, "ensure_models", None)
    if f is not None:
        return Path(f(obj, modality, preset, root, progress, **_device_kw(device)))
    mdir = model_dir(rig, obj, modality, preset, root)
    if not models_ready(rig, mdir):
        eef_dir, obj_dir = ensure_datasets(rig, obj, modality, preset, root, progress)
        cfg = _config(preset, modality)
        kw = _device_kw(device)
        pipeline.train_segmenters(obj_dir, eef_dir, mdir, config=cfg, progress=progress, **kw)
        pipeline.train_alignment(obj_dir, mdir, config=cfg, progress=progress, **kw)
    if not (mdir / CONFIDENCE).exists():
        _calibrate(rig, mdir, obj, modality, preset, device)
    return mdir


def declare_before_training(rig: Rig, obj: str, modality: str, preset: str, root: Path, family: Any) -> None:
    """Declare ``family`` in the model directory ``train`` is about to fill, before it trains: the
    training's own calibration is then made with the family, once. Declared only after training,
    a fresh model set was calibrated without it and then again with it (and the loader warned in
    between). Models already trained are left to :func:`calibrate_for_grasp_family`. Withdrawing
    (None) where nothing is trained yet writes nothing."""
    target = model_dir(rig, obj, modality, preset, root)
    if family is None and not target.is_dir():
        return
    target.mkdir(parents=True, exist_ok=True)
    write_grasp_family(target, family)


def calibrate_for_grasp_family(
    rig: Rig, mdir: Path, obj: str, modality: str, preset: str, root: Path, device: str | None = None
) -> bool:
    """Calibrate the confidence again when it was calibrated with another grasp family than the one
    declared with the models now (a cascade: its own calibration alone; the members declare none).
    True when it did."""
    if calibrated_for_grasp_family(mdir):
        return False
    if is_cascade(mdir):
        _calibrate_cascade(rig, mdir, obj, modality, device)
    else:
        recalibrate(rig, mdir, obj, modality, preset, root, device)
    return True


def recalibrate(
    rig: Rig, mdir: Path, obj: str, modality: str, preset: str, root: Path, device: str | None = None
) -> None:
    """The confidence calibration again; the previous ``confidence.json`` is kept as ``confidence.prev.json``.
    A cascade: each member is calibrated again, copied into it again, then the cascade itself."""
    if preset == CASCADE_PRESET:
        for p in (OUTER_PRESET, INNER_PRESET):
            recalibrate(rig, model_dir(rig, obj, modality, p, root), obj, modality, p, root, device)
        ensure_cascade(lambda p: model_dir(rig, obj, modality, p, root), modality)  # copied again
        _calibrate_cascade(rig, mdir, obj, modality, device)  # and the cascade itself
        return
    conf = mdir / CONFIDENCE
    if conf.exists():
        os.replace(conf, mdir / PREV_CONFIDENCE)
    f = getattr(rig, "recalibrate", None)
    if f is not None:
        f(mdir, obj, modality, preset, root, **_device_kw(device))
    else:
        _calibrate(rig, mdir, obj, modality, preset, device)


# --------------------------------------------------------------------------------------------
# the commands
# --------------------------------------------------------------------------------------------


def add_arguments(p: argparse.ArgumentParser, command: str) -> None:
    """The core flags of one of the four commands (the rig adds its own)."""
    p.add_argument(
        "--object",
        default="hammer",
        help="the object held: a name the rig knows (default hammer; the simulator also takes a tool file)",
    )
    p.add_argument("--modality", default="rgb", choices=MODALITIES, help="the camera stream the models use")
    p.add_argument(
        "--preset",
        default="default",
        choices=PRESET_NAMES,
        help="tiny: a seconds-long smoke run; default: the demo's models; "
        "wide: grasps up to 90° from the reference (4000 samples)",
    )
    p.add_argument(
        "--models-root",
        "--artifacts",
        dest="artifacts",
        metavar="DIR",
        type=Path,
        default=DEFAULT_MODELS_ROOT,
        help=f"cache of datasets and models (default {DEFAULT_MODELS_ROOT})",
    )
    if command in ("train", "align", "calibrate"):
        p.add_argument(
            "--device",
            default="cpu",
            help="where the networks train and run: cpu (default), cuda, cuda:N or auto (cuda when present)",
        )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    if command == "train":
        p.add_argument(
            "--grasp-family",
            default=None,
            choices=GRASP_FAMILY_NAMES,
            help="declare with the models what the gripper lets differ between two grasps (planar: "
            "parallel jaws on a handle that does not roll; none: withdraw it); load_aligner and "
            "GraspAdapter then project the object's alignments onto it (default: keep what is declared)",
        )
        p.add_argument(
            "--closing-axis",
            default="y",
            choices=("x", "y", "z"),
            help="with --grasp-family planar: the EEF axis the fingers close along: x, y or z (default y)",
        )
        p.add_argument(
            "--objects",
            nargs="+",
            default=None,
            metavar="OBJ",
            help="train several objects at once, one Ray task each (instead of --object; docs/ray.md)",
        )
        p.add_argument(
            "--ray-address",
            default=None,
            metavar="ADDR",
            help="with --objects: the Ray cluster to train on (default: a local Ray instance)",
        )
        p.add_argument(
            "--workers", type=int, default=None, help="with --objects: CPUs of the local Ray instance (default: all)"
        )
        p.add_argument(
            "--threads-per-task",
            type=int,
            default=2,
            help="with --objects: CPUs (torch threads) each training declares (default 2: one at a time on 2 cores)",
        )
    if command == "align":
        p.add_argument("--servo-budget", type=float, default=None, help="servoing budget, seconds of robot time")
        p.add_argument("--json", type=Path, default=None, help="also write the result to this JSON file")


def check_device(name: str) -> str | None:
    """``--device`` resolved (:func:`skilladapt.learning.device.resolve_device`): None for the CPU
    (the default code path, bit-identical to the presets' measurements), else the torch device name."""
    from skilladapt.learning.device import resolve_device

    dev = resolve_device(name)
    return None if dev.type == "cpu" else str(dev)


def _device_kw(device: str | None) -> dict[str, Any]:
    return {} if device is None else {"device": device}


def collect(rig: Rig, args: argparse.Namespace) -> int:
    from skilladapt.learning.dataset import Dataset

    obj = object_name(rig, args.object)
    eef_dir, obj_dir = ensure_datasets(rig, obj, args.modality, args.preset, args.artifacts, not args.no_progress)
    for what, d in (("empty gripper", eef_dir), (obj, obj_dir)):
        ds = Dataset.open(d, require_complete=True)
        robot_s = float(ds.manifest.extra.get("robot_time_s", 0.0))
        print(f"{what}: {len(ds)} samples ({ds.modality}) in {d}; {robot_s / 60:.1f} min of robot time")
    return 0


def _timings(mdir: Path) -> dict[str, Any]:
    p = mdir / "timings.json"
    return json.loads(p.read_text()) if p.exists() else {}


def train_many(rig: Rig, args: argparse.Namespace) -> int:
    """``train --objects A B ...``: every object's models, one fan-out task each (the rig's ``train_objects``)."""
    f = getattr(rig, "train_objects", None)
    if f is None:
        raise InvalidInputError(
            f"--objects: the rig {type(rig).__name__} cannot train several objects at once (it has no "
            "train_objects); train them one by one with --object"
        )
    if check_device(args.device) is not None:
        raise InvalidInputError("--objects trains on the CPU; --device applies to single-object training")
    if args.threads_per_task < 1:
        raise InvalidInputError(f"--threads-per-task must be >= 1; got {args.threads_per_task}")
    objects = [object_name(rig, o) for o in args.objects]
    if args.grasp_family is not None:
        family = grasp_family_named(args.grasp_family, args.closing_axis)
        for obj in objects:
            declare_before_training(rig, obj, args.modality, args.preset, args.artifacts, family)
    out = f(
        objects,
        args.modality,
        args.preset,
        args.artifacts,
        progress=not args.no_progress,
        address=args.ray_address,
        workers=args.workers,
        threads_per_task=args.threads_per_task,
    )
    for (obj, modality), mdir in sorted(out.items()):
        if args.grasp_family is not None:
            write_grasp_family(mdir, grasp_family_named(args.grasp_family, args.closing_axis))
        calibrate_for_grasp_family(rig, mdir, obj, modality, args.preset, args.artifacts)
        print(f"models of {obj} ({modality}): {mdir}; grasp family: {describe_grasp_family(read_grasp_family(mdir))}")
    return 0


def train(rig: Rig, args: argparse.Namespace) -> int:
    if getattr(args, "objects", None):
        return train_many(rig, args)
    if getattr(args, "ray_address", None):
        raise InvalidInputError("--ray-address goes with --objects (a single object trains where the command runs)")
    device = check_device(args.device)
    obj = object_name(rig, args.object)
    family = None if args.grasp_family is None else grasp_family_named(args.grasp_family, args.closing_axis)
    if args.grasp_family is not None:
        declare_before_training(rig, obj, args.modality, args.preset, args.artifacts, family)
    mdir = ensure_models(rig, obj, args.modality, args.preset, args.artifacts, not args.no_progress, device)
    if args.grasp_family is not None:  # a declaration beside the models: nothing retrained
        write_grasp_family(mdir, family)
    calibrate_for_grasp_family(rig, mdir, obj, args.modality, args.preset, args.artifacts, device)
    print(f"grasp family: {describe_grasp_family(read_grasp_family(mdir))}")
    if is_cascade(mdir):
        print(f"models: {mdir} (a cascade: the {OUTER_PRESET} set, then the {INNER_PRESET} set)")
        for member, preset in ((OUTER, OUTER_PRESET), (INNER, INNER_PRESET)):
            print(f"[{member}: {preset}]")
            _train_report(rig, mdir / member)
        own = json.loads((mdir / CONFIDENCE).read_text()) if (mdir / CONFIDENCE).exists() else {}
        print(f"the cascade's own confidence: {own.get('source', 'not calibrated')}")
        return 0
    print(f"models: {mdir}")
    _train_report(rig, mdir)
    return 0


def _train_report(rig: Rig, mdir: Path) -> None:
    t = _timings(mdir)
    steps = ("collect_eef_s", "collect_object_s", "eef_segmenter_s", "segmenters_s", "alignment_s", "calibrate_s")
    steps += ("collect_eef_robot_s", "collect_object_robot_s")  # the collections' robot time (not compute)
    if t:
        print(
            "time: "
            + ", ".join(
                f"{k.removesuffix('_s')} {t[k]:.0f} s"
                + (" (reused)" if t.get(k.removesuffix("_s") + "_reused") else "")
                for k in steps
                if k in t
            )
        )
    conf = json.loads((mdir / CONFIDENCE).read_text())
    cal = conf.get("calibration", {})
    print(f"confidence: {conf.get('source')}; servo models: {cal.get('servo_models', 'f->g')}")
    report = getattr(rig, "train_report", None)
    for line in report(mdir) if report is not None else []:
        print(line)


def _not_trained(args: argparse.Namespace, obj: str) -> int:
    print(
        f"no trained {args.modality} models of the {obj} (preset {args.preset}) under {args.artifacts}; "
        f"run: skilladapt train --object {obj} --modality {args.modality} --preset {args.preset}"
        + (f" --scene {args.scene}" if getattr(args, "scene", None) else "")
    )
    return 2


def align(rig: Rig, args: argparse.Namespace) -> int:
    from skilladapt.learning import pipeline

    device = check_device(args.device)
    obj = object_name(rig, args.object)
    mdir = model_dir(rig, obj, args.modality, args.preset, args.artifacts)
    if not models_ready(rig, mdir):
        return _not_trained(args, obj)
    aligner = pipeline.load_aligner(mdir, **_device_kw(device))
    if args.servo_budget is not None:
        aligner = aligner.with_time_budget(float(args.servo_budget))
    with rig.station(obj, args.modality, "align") as st:
        robot = st.robot
        t0 = robot.now()
        try:
            a = aligner.align(robot, st.camera)
        except SkillAdaptError as e:
            print(f"alignment refused: {type(e).__name__}: {e}")
            return 2
        robot_s = robot.now() - t0
        truth = st.truth_X
    print_alignment(in_grasp_family(a, aligner.grasp_family), aligner, robot_s, truth, obj, args)
    return 0


def in_grasp_family(a: Any, family: Any) -> Any:
    """The alignment as a :class:`~skilladapt.adaptation.adapter.GraspAdapter` records it: projected
    onto the family declared with the models (none: unchanged), what it dropped in ``info``."""
    if family is None:
        return a
    from skilladapt.adaptation.aligner import Alignment

    X, info = project_with_info(family, a.X_eef, a.info)
    return Alignment(X, a.confidence, info)


def print_alignment(a: Any, aligner: Any, robot_s: float, truth: Any, obj: str, args: argparse.Namespace) -> None:
    xyz_rot = se3.to_xyz_rotvec(a.X_eef)
    out: dict[str, Any] = {
        "object": obj,
        "modality": args.modality,
        "X_eef": a.X_eef.tolist(),
        "X_xyz_mm": (xyz_rot[:3] * 1000).tolist(),
        "X_rotvec_deg": np.degrees(xyz_rot[3:]).tolist(),
        "confidence": a.confidence,
        "flags": list(a.info.get("flags", [])),
        "servo_models": str(aligner.servo_models),
        "robot_seconds": robot_s,
    }
    if "grasp_family" in a.info:
        out["grasp_family"] = a.info["grasp_family"]
        out["grasp_family_dropped_mm"] = a.info["grasp_family_dropped_mm"]
        out["grasp_family_dropped_deg"] = a.info["grasp_family_dropped_deg"]
    if truth is not None:
        out["error_mm"], out["error_deg"] = transform_error(a.X_eef, truth)
    t_mm, r_deg = np.round(out["X_xyz_mm"], 2).tolist(), np.round(out["X_rotvec_deg"], 2).tolist()
    print(
        f"X: translation {t_mm} mm, rotation {r_deg}° (rotation vector, EEF frame); confidence {a.confidence:.2f}"
        + (f", flags {out['flags']}" if out["flags"] else "")
    )
    if "grasp_family" in out:
        print(
            f"projected onto the grasp family declared with the models ({out['grasp_family']}): "
            f"dropped {out['grasp_family_dropped_mm']:.2f} mm / {out['grasp_family_dropped_deg']:.2f}°"
        )
    print(f"servo: {out['servo_models']}; {robot_s:.2f} s of robot time, the move to the reference pose included")
    if truth is not None:
        print(
            f"error against the simulator's truth (evaluation only): {out['error_mm']:.2f} mm / {out['error_deg']:.2f}°"
        )
    if args.json is not None:
        from skilladapt.io import atomic_write_json

        atomic_write_json(args.json, out)


def _calibration_summary(path: Path) -> str:
    if not path.exists():
        return "-"
    c = json.loads(path.read_text()).get("calibration", {})
    right = (
        "UNCALIBRATED" if c.get("failed") else f"{c.get('n_good')}/{c.get('n')} right ({c.get('judged', 'absolute')})"
    )
    return f"{right}, servo {c.get('servo_models', '?')}"


def calibrate(rig: Rig, args: argparse.Namespace) -> int:
    device = check_device(args.device)
    obj = object_name(rig, args.object)
    mdir = model_dir(rig, obj, args.modality, args.preset, args.artifacts)
    if not models_ready(rig, mdir):
        return _not_trained(args, obj)
    recalibrate(rig, mdir, obj, args.modality, args.preset, args.artifacts, device)
    members = (
        [(p, model_dir(rig, obj, args.modality, p, args.artifacts)) for p in (OUTER_PRESET, INNER_PRESET)]
        if args.preset == CASCADE_PRESET
        else [(args.preset, mdir)]
    )
    for preset, d in members:
        before, after = _calibration_summary(d / PREV_CONFIDENCE), _calibration_summary(d / CONFIDENCE)
        print(f"{obj} {args.modality} ({preset}): before: {before}  after: {after}")
        print(f"models: {d} (the previous calibration kept as {PREV_CONFIDENCE})")
    if args.preset == CASCADE_PRESET:
        print(
            f"cascade: {mdir} (both members copied in again); its own calibration: "
            f"{_calibration_summary(mdir / CONFIDENCE)}"
        )
    return 0


COMMANDS = {
    "collect": ("collect the self-supervised datasets (Algorithm 1) on the rig", collect),
    "train": ("collect what is missing, segment, train f and g, calibrate the confidence", train),
    "align": ("align the grasp held now with the trained models; print X and its confidence", align),
    "calibrate": ("calibrate the confidence of trained models again; print before and after", calibrate),
}

"""``skilladapt collect | train | align``: the learning pipeline's steps, one command each, on the sim rig.

* ``collect`` runs Algorithm 1: the empty-gripper collection (once per robot and modality) and the
  object's, into the cache of :mod:`skilladapt.sim.learning` (resumable: run it again after an
  interruption and it continues where it stopped);
* ``train`` collects what is missing, then segments, trains f and g and calibrates the confidence;
  it prints where the models are, how long each step took and what the calibration chose;
* ``align`` takes a grasp (a random one near the reference grasp, or one you give), runs the
  visual-servoing aligner and prints ``X`` with its confidence; since this is a simulation it also
  prints the error against the true ``X`` (evaluation only: the aligner never sees it).

The same steps on a real rig are the functions these commands call: ``skilladapt.learning.pipeline``'s
``collect_eef``, ``collect_object``, ``train_segmenters``, ``train_alignment``,
``calibrate_confidence`` and ``load_aligner`` with your Robot and Camera.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from skilladapt.errors import SkillAdaptError
from skilladapt.geometry import se3
from skilladapt.geometry.metrics import transform_error
from skilladapt.learning.pipeline import PRESETS
from skilladapt.sim.learning import DEFAULT_ROOT, MODALITIES, reference_grasp


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--object",
        default="hammer",
        help="the object held: a built-in name (default: hammer) or a tool file (.toml / .json; "
        "format: skilladapt.sim.descriptions)",
    )
    p.add_argument(
        "--scene",
        type=Path,
        default=None,
        help="a scene file (.toml / .json: camera pose and intrinsics, lighting, backdrop); default: the default rig",
    )
    p.add_argument("--modality", default="rgb", choices=MODALITIES)
    p.add_argument(
        "--preset",
        default="default",
        choices=sorted(PRESETS),
        help="tiny: a seconds-long smoke run; wide: grasps up to 90° from the reference (4000 samples)",
    )
    p.add_argument("--artifacts", type=Path, default=DEFAULT_ROOT, help="cache of datasets and models")
    p.add_argument("--no-progress", action="store_true")


def add_collect_arguments(p: argparse.ArgumentParser) -> None:
    _common(p)


def add_train_arguments(p: argparse.ArgumentParser) -> None:
    _common(p)


def add_align_arguments(p: argparse.ArgumentParser) -> None:
    _common(p)
    p.add_argument("--seed", type=int, default=0, help="seed of the random grasp (and the camera noise)")
    p.add_argument("--slide-mm", type=float, default=None, help="grasp: slide along the handle from the reference")
    p.add_argument("--pitch-deg", type=float, default=None, help="grasp: rotation about the closing axis E y")
    p.add_argument("--servo-budget", type=float, default=None, help="servoing budget, s of robot time")
    p.add_argument("--json", type=Path, default=None, help="also write the result here")


def _rig(args: argparse.Namespace) -> Any:
    """The object (registered when it is a tool file; ``args.object`` becomes its name) and the scene."""
    from skilladapt.sim.descriptions import load_scene, resolve_object

    args.object = resolve_object(args.object)
    return load_scene(args.scene)


def collect(args: argparse.Namespace) -> int:
    from skilladapt.learning.dataset import Dataset
    from skilladapt.sim.learning import ensure_datasets

    scene = _rig(args)
    eef_dir, obj_dir = ensure_datasets(
        args.object, args.modality, preset=args.preset, root=args.artifacts, scene=scene, progress=not args.no_progress
    )
    for what, d in (("empty gripper", eef_dir), (args.object, obj_dir)):
        ds = Dataset.open(d, require_complete=True)
        robot_s = float(ds.manifest.extra.get("robot_time_s", 0.0))  # modelled for the sim's teleports
        print(f"{what}: {len(ds)} samples ({ds.modality}) in {d}; {robot_s / 60:.1f} min of robot time")
    return 0


def train(args: argparse.Namespace) -> int:
    from skilladapt.sim.learning import ensure_models, segmentation_eval, timings

    scene = _rig(args)
    model_dir = ensure_models(
        args.object, args.modality, preset=args.preset, root=args.artifacts, scene=scene, progress=not args.no_progress
    )
    t = timings(model_dir)
    steps = ("collect_eef_s", "collect_object_s", "eef_segmenter_s", "segmenters_s", "alignment_s", "calibrate_s")
    steps += ("collect_eef_robot_s", "collect_object_robot_s")  # the collections' robot time (not compute)
    print(f"models: {model_dir}")
    print(
        "time: "
        + ", ".join(
            f"{k.removesuffix('_s')} {t[k]:.0f} s" + (" (reused)" if t.get(k.removesuffix("_s") + "_reused") else "")
            for k in steps
            if k in t
        )
    )
    conf = json.loads((model_dir / "confidence.json").read_text())
    cal = conf.get("calibration", {})
    print(f"confidence: {conf.get('source')}; servo models: {cal.get('servo_models', 'f->g')}")
    seg = segmentation_eval(model_dir)
    if seg:
        iou = seg["object_segmenter_iou"]["mean"]
        print(f"object segmenter IoU against the simulator's masks (evaluation only): {iou:.2f}")
    return 0


def _grasp(world: Any, args: argparse.Namespace, R_grasp: np.ndarray) -> np.ndarray:
    from skilladapt.sim.accuracy import _sample_grasp

    if args.slide_mm is None and args.pitch_deg is None:
        return _sample_grasp(world, R_grasp, args.seed)
    slide = (args.slide_mm or 0.0) / 1000.0
    pitch = np.radians(args.pitch_deg or 0.0)
    D = se3.make(se3.so3_exp([0.0, pitch, 0.0]), np.zeros(3)) @ R_grasp @ se3.make(np.eye(3), [slide, 0.0, 0.0])
    from skilladapt.sim.grasp import check_grasp

    check_grasp(world, D)  # refuses a grasp the hand cannot take, and says why
    return D


def align(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from skilladapt.learning.pipeline import load_aligner
    from skilladapt.sim.camera import SimCamera, stream_seed
    from skilladapt.sim.learning import ModelPaths, models_ready
    from skilladapt.sim.objects import get_object
    from skilladapt.sim.proxies import protocol_rig
    from skilladapt.sim.robot import SimRobot
    from skilladapt.sim.scene import build_world, deployment_scene

    scene = _rig(args)
    paths = ModelPaths(args.artifacts, args.object, args.modality, args.preset, scene=scene)
    if not models_ready(paths):
        print(
            f"no trained {args.modality} models of the {args.object} (preset {args.preset}) under {args.artifacts}; "
            f"run: skilladapt train --object {args.object} --modality {args.modality} --preset {args.preset}"
            + (f" --scene {args.scene}" if args.scene else "")
        )
        return 2
    aligner = load_aligner(paths.models)
    if args.servo_budget is not None:
        aligner.config = replace(aligner.config, time_budget_s=float(args.servo_budget))
    R_grasp = reference_grasp(args.object)
    # deployment under another lighting than the collection's
    world = build_world(deployment_scene(scene, args.seed), obj=get_object(args.object), T_eef_obj=R_grasp)
    try:
        D = _grasp(world, args, R_grasp)
        world.set_grasp(D)
        seed = stream_seed("align", args.object, args.modality, args.seed)
        # the learned aligner receives the Robot / Camera protocols only (skilladapt.sim.proxies)
        robot, camera = protocol_rig(
            SimRobot(world, noise_seed=stream_seed("robot", "align", args.object, args.seed)),
            SimCamera(world, args.modality, seed=seed),
        )
        t0 = robot.now()
        try:
            a = aligner.align(robot, camera)
        except SkillAdaptError as e:
            print(f"alignment refused: {type(e).__name__}: {e}")
            return 2
        robot_s = robot.now() - t0
    finally:
        world.close()
    X_true = R_grasp @ se3.inverse(D)  # X aligns the grasp held now to the reference grasp
    error_mm, error_deg = transform_error(a.X_eef, X_true)
    xyz_rot = se3.to_xyz_rotvec(a.X_eef)
    out = {
        "object": args.object,
        "modality": args.modality,
        "X_eef": a.X_eef.tolist(),
        "X_xyz_mm": (xyz_rot[:3] * 1000).tolist(),
        "X_rotvec_deg": np.degrees(xyz_rot[3:]).tolist(),
        "confidence": a.confidence,
        "flags": list(a.info.get("flags", [])),  # type: ignore[call-overload]
        "servo_models": "f->g" if aligner.fine is not None else "f",
        "robot_seconds": robot_s,
        "error_mm": error_mm,
        "error_deg": error_deg,
    }
    t_mm, r_deg = np.round(out["X_xyz_mm"], 2).tolist(), np.round(out["X_rotvec_deg"], 2).tolist()
    print(
        f"X: translation {t_mm} mm, rotation {r_deg}° (rotation vector, EEF frame); confidence {a.confidence:.2f}"
        + (f", flags {out['flags']}" if out["flags"] else "")
    )
    print(f"servo: {out['servo_models']}; {robot_s:.2f} s of robot time, the move to the reference pose included")
    print(f"error against the simulator's truth (evaluation only): {out['error_mm']:.2f} mm / {out['error_deg']:.2f}°")
    if args.json is not None:
        from skilladapt.io import atomic_write_json

        atomic_write_json(args.json, out)
    return 0

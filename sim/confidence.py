"""Does the aligner know when it is wrong? Flag rates of the confidence model on the simulated rig.

``python -m skilladapt.sim.confidence --object hammer --modality rgb --preset default --n 12``
loads (or trains and self-calibrates) the models, then runs alignments in these conditions and
records each one's error against the truth and its confidence signals:

* ``emulated``: the reference grasp, the EEF displaced by an unknown ``M`` (the paper's protocol);
* ``regrasp``: a true new grasp in the gripper (the fingers hide other parts of the tool);
* ``unseen:<object>``: another object in the gripper (every answer is wrong by definition);
* ``occluded``: a static patch covering ``--occlusion`` of the object's reference-view box;
* ``moved camera``: the camera bumped by 1.5 cm / 2° after collection — refused by the camera
  check (:mod:`skilladapt.adaptation.camera_check`) before aligning, and, to see what confidence alone does,
  also aligned without that check;
* ``wrong modality``: the models of another modality given this camera's frames (refused).

An alignment is judged as the adapter uses it, in a corrective transform: one alignment of the
reference grasp itself (``M = I``) plays the skill grasp ``X_ref``, and an alignment ``X`` of the
object's own grasps is judged by ``C = X_ref⁻¹ · X`` against its truth (a bias shared by nearby
grasps cancels, as in deployment); each record also keeps ``X``'s own error (``abs_err_*``). It is
bad beyond 5 mm (translation norm) or 3° (geodesic); one that raised instead of answering is bad
and flagged. Printed: per condition, the number of alignments, bad ones, the
fraction of bad ones flagged (target >= 90 %) and of good ones flagged (target <= 10 %), for the
calibrated model (``confidence.json``) and for each signal alone. JSON in ``out/confidence/``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any, cast

import numpy as np

from skilladapt.adaptation.camera_check import CameraReference
from skilladapt.errors import SkillAdaptError
from skilladapt.geometry import se3
from skilladapt.geometry.metrics import transform_error
from skilladapt.geometry.symmetry import Symmetry
from skilladapt.io import atomic_write_json
from skilladapt.learning.align.servo import VisualServoAligner
from skilladapt.learning.confidence import SIGNALS, ConfidenceModel, flag_rates, is_bad
from skilladapt.learning.emulate import DisplacedRobot
from skilladapt.learning.pipeline import load_servo_aligner
from skilladapt.protocols import Frame
from skilladapt.sim import splits
from skilladapt.sim.camera import Modality, SimCamera, stream_seed
from skilladapt.sim.experiments.accuracy import GRASP_RANGE, M_ROTATION_RAD, M_TRANSLATION_M
from skilladapt.sim.experiments.accuracy import sample_near_reference as _sample_grasp
from skilladapt.sim.learning import (
    DEFAULT_ROOT,
    ModelPaths,
    ensure_models,
    models_ready,
    reference_grasp,
    true_object_symmetry,
)
from skilladapt.sim.objects import get_object
from skilladapt.sim.oracle import Oracle
from skilladapt.sim.proxies import protocol_rig
from skilladapt.sim.robot import SimRobot
from skilladapt.sim.scene import SceneConfig, SimWorld, build_world, deployment_scene
from skilladapt.types import F64

#: the moved-camera alignments behind the camera check (refused when it sees the camera moved)
CAMERA_CHECK = "moved camera (camera check)"
#: the moved-camera alignments scored without the camera check (a diagnosis of the confidence alone)
CONFIDENCE_ALONE = "moved camera (confidence alone)"
#: every condition once, the moved camera behind the camera check: what a deployed adapter does
AS_DEPLOYED = "all, as deployed (camera check on)"
#: every condition once, the moved camera left to the confidence alone
WITHOUT_CHECK = "all, without the camera check"
#: objects held for the "unseen object" condition: the first two that are not the object itself
DEFAULT_UNSEEN = ("screwdriver", "wrench", "hammer")
_ = GRASP_RANGE  # the regrasp condition samples grasps like the accuracy benchmark


class OccludedCamera:
    """A camera with a static occluder: a flat grey patch over a fixed image box (RGB and depth)."""

    def __init__(self, camera: SimCamera, box: tuple[int, int, int, int]) -> None:
        self.camera = camera
        self.box = box

    @property
    def resolution(self) -> tuple[int, int]:
        return self.camera.resolution

    def capture(self) -> Frame:
        f = self.camera.capture()
        y0, y1, x0, x1 = self.box
        rgb = None if f.rgb is None else f.rgb.copy()
        depth = None if f.depth is None else f.depth.copy()
        if rgb is not None:
            rgb[y0:y1, x0:x1] = (128, 128, 128)
        if depth is not None:
            depth[y0:y1, x0:x1] = float(np.median(depth[depth > 0])) * 0.8 if (depth > 0).any() else 0.5
        return Frame(rgb=rgb, depth=depth, timestamp=f.timestamp)


def _occluder_box(world: SimWorld, camera: SimCamera, fraction: float) -> tuple[int, int, int, int]:
    """A box over ``fraction`` of the object's bounding box (its far end from the gripper) at the reference pose."""
    m = Oracle(world, camera).masks()["object"]
    ys, xs = np.nonzero(m)
    y0, y1, x0, x1 = int(ys.min()), int(ys.max()) + 1, int(xs.min()), int(xs.max()) + 1
    if (x1 - x0) >= (y1 - y0):
        w = round((x1 - x0) * fraction)
        return y0, y1, x1 - w, x1
    h = round((y1 - y0) * fraction)
    return y1 - h, y1, x0, x1


def _bump(world: SimWorld, translation_m: tuple[float, float, float], yaw_rad: float) -> None:
    cid = world.camera_id
    world.model.cam_pos[cid] = world.model.cam_pos[cid] + np.asarray(translation_m)
    R = se3.quat_to_matrix(world.model.cam_quat[cid]) @ se3.so3_exp([0.0, yaw_rad, 0.0])
    world.model.cam_quat[cid] = se3.matrix_to_quat(R)
    world.forward()


def _row(
    a_X: F64 | None,
    X_true: F64 | None,
    info: dict[str, Any] | None,
    why: str | None = None,
    symmetry: Symmetry | None = None,
    X_ref: F64 | None = None,
) -> dict[str, Any]:
    """One alignment's record; with a ``symmetry``, its error is the part the images can observe
    (answers equivalent to ``X_true`` are ``Sym(φ) · X_true``). With ``X_ref`` (the reference
    grasp's alignment), ``err_*`` is the error of ``C = X_ref⁻¹ · X`` (whose truth is ``X_true``
    too, the reference grasp playing the skill grasp) and ``abs_err_*`` that of ``X`` alone."""
    if a_X is None:
        return {"refused": True, "why": (why or "")[:200], "err_mm": float("inf"), "err_deg": float("inf")}
    inf = float("inf")
    if X_true is None:  # no right answer exists (another object)
        (err_mm, err_deg), (abs_mm, abs_deg) = (inf, inf), (inf, inf)
    else:
        abs_mm, abs_deg = transform_error(a_X, X_true, symmetry)
        C = a_X if X_ref is None else se3.inverse(X_ref) @ a_X
        err_mm, err_deg = transform_error(C, X_true, symmetry)
    info = info or {}
    return {
        "err_mm": err_mm,
        "err_deg": err_deg,
        "abs_err_mm": abs_mm,
        "abs_err_deg": abs_deg,
        "signals": dict(info.get("signals", {})),
        "converged": bool(info.get("converged", False)),
        "confidence": info.get("confidence"),
    }


def _align(
    aligner: VisualServoAligner,
    robot: Any,
    camera: Any,
    X_true: F64 | None,
    symmetry: Symmetry | None = None,
    X_ref: F64 | None = None,
) -> dict[str, Any]:
    try:
        a = aligner.align(*protocol_rig(robot, camera))  # the aligner gets the Robot / Camera protocols only
    except SkillAdaptError as e:
        return _row(None, None, None, f"{type(e).__name__}: {e}")
    r = _row(a.X_eef, X_true, dict(a.info), symmetry=symmetry, X_ref=X_ref)
    r["X"] = a.X_eef.tolist()
    r["confidence"] = a.confidence
    return r


def _displaced(
    aligner: VisualServoAligner,
    bot: DisplacedRobot,
    camera: Any,
    rng: np.random.Generator,
    n: int,
    symmetry: Symmetry | None,
    *,
    known: bool = True,
    X_ref: F64 | None = None,
) -> list[dict[str, Any]]:
    """``n`` alignments with the EEF displaced by random ``M`` (truth ``M⁻¹``, or none when the
    held object is not the models' own: ``known=False``); leaves ``bot.M`` at the identity."""
    out = []
    for _ in range(n):
        M = se3.random_uniform_box(rng, M_TRANSLATION_M, M_ROTATION_RAD)
        bot.M = M
        out.append(_align(aligner, bot, camera, se3.inverse(M) if known else None, symmetry, X_ref))
    bot.M = se3.identity()
    return out


def run(
    object_name: str = "hammer",
    modality: str = "rgb",
    preset: str = "default",
    *,
    n: int = 12,
    unseen: tuple[str, ...] | None = None,
    occlusion: float = 0.45,
    seed: int = 1,
    root: Path = DEFAULT_ROOT,
) -> dict[str, Any]:
    model_dir = ensure_models(object_name, modality, preset=preset, root=root)
    aligner = load_servo_aligner(model_dir)
    sym = true_object_symmetry(object_name)  # scoring: errors judged up to the true symmetry
    others = [o for o in (unseen if unseen is not None else DEFAULT_UNSEEN) if o != object_name]
    if unseen is None:
        others = others[:2]
    R_grasp = reference_grasp(object_name)
    rows: dict[str, list[dict[str, Any]]] = {}
    t0 = time.perf_counter()

    def world_with(obj: str, grasp: F64) -> SimWorld:
        # deployment under another lighting than the collection's
        return build_world(deployment_scene(SceneConfig(), seed), obj=get_object(obj), T_eef_obj=grasp)

    # emulated, regrasp, occluded, moved camera: the object itself
    world = world_with(object_name, R_grasp)
    try:
        robot = SimRobot(world, noise_seed=stream_seed("robot", "confidence", object_name, modality, seed))
        camera = SimCamera(world, cast(Modality, modality), seed=stream_seed("confidence", object_name, modality, seed))
        bot = DisplacedRobot(robot)
        rng = np.random.default_rng(seed)
        # the reference grasp's own alignment plays the skill grasp (X_ref; truth I)
        reference = _align(aligner, bot, camera, np.eye(4), sym)
        X_ref = np.array(reference["X"]) if "X" in reference else None
        rows["emulated"] = _displaced(aligner, bot, camera, rng, n, sym, X_ref=X_ref)
        rows["regrasp"] = []
        for i in range(n):
            world.reset()
            D = _sample_grasp(world, R_grasp, 31337 + seed * 101 + i)
            world.set_grasp(D)
            robot.teleport_eef_to(world.T_world_ref)
            rows["regrasp"].append(_align(aligner, robot, camera, R_grasp @ se3.inverse(D), sym, X_ref))
        world.reset()
        world.set_grasp(R_grasp)
        robot.teleport_eef_to(world.T_world_ref)
        occ = OccludedCamera(camera, _occluder_box(world, camera, occlusion))
        rows["occluded"] = _displaced(aligner, bot, occ, rng, n, sym, X_ref=X_ref)
        # moved camera: the reference view is taken before the bump (at collection time)
        robot.teleport_eef_to(world.T_world_ref)
        ref = CameraReference.capture(camera)
        _bump(world, (0.015, -0.01, 0.005), float(np.deg2rad(2.0)))
        rows[CAMERA_CHECK] = []
        rows[CONFIDENCE_ALONE] = []
        for _ in range(max(3, n // 2)):
            M = se3.random_uniform_box(rng, M_TRANSLATION_M, M_ROTATION_RAD)
            robot.teleport_eef_to(world.T_world_ref)  # as GraspAdapter does before its camera check
            res = ref.measure(camera.capture())
            bot.M = M
            if res.moved:
                rows[CAMERA_CHECK].append(_row(None, None, None, res.describe()))
            else:
                rows[CAMERA_CHECK].append(_align(aligner, bot, camera, se3.inverse(M), sym, X_ref))
            rows[CONFIDENCE_ALONE].append(_align(aligner, bot, camera, se3.inverse(M), sym, X_ref))
        bot.M = se3.identity()
    finally:
        world.close()
    for other in others:
        world = world_with(other, reference_grasp(other))
        try:
            robot = SimRobot(world, noise_seed=stream_seed("robot", "confidence unseen", other, modality, seed))
            camera = SimCamera(
                world, cast(Modality, modality), seed=stream_seed("confidence unseen", other, modality, seed)
            )
            bot = DisplacedRobot(robot)
            rows[f"unseen:{other}"] = _displaced(aligner, bot, camera, rng, max(3, n // 2), None, known=False)
        finally:
            world.close()
    # wrong modality: another modality's models, if trained, given this camera's frames
    for other_mod in ("depth", "rgb"):
        if other_mod == modality or not models_ready(ModelPaths(Path(root), object_name, other_mod, preset)):
            continue
        wrong = load_servo_aligner(ModelPaths(Path(root), object_name, other_mod, preset).models)
        world = world_with(object_name, R_grasp)
        try:
            robot = SimRobot(world, noise_seed=stream_seed("robot", "confidence wrong", other_mod, modality, seed))
            camera = SimCamera(
                world, cast(Modality, modality), seed=stream_seed("confidence wrong", other_mod, modality, seed)
            )
            rows[f"wrong modality ({other_mod} models)"] = [_align(wrong, robot, camera, np.eye(4)) for _ in range(2)]
        finally:
            world.close()
        break
    model = aligner.confidence_model
    return {
        "object": object_name,
        "modality": modality,
        "preset": preset,
        "model_dir": str(model_dir),
        "confidence_model": model.to_json(),
        "reference_alignment": reference,
        "rows": rows,
        "rates": _rates(rows, model),
        "wall_s": time.perf_counter() - t0,
    }


def _rates(rows: dict[str, list[dict[str, Any]]], model: ConfidenceModel) -> dict[str, Any]:
    every = [r for v in rows.values() for r in v]
    out: dict[str, Any] = {k: flag_rates(v, model) for k, v in rows.items()}
    out["all"] = flag_rates(every, model)
    # as a GraspAdapter with a camera reference runs: the moved camera meets the camera check
    out[AS_DEPLOYED] = flag_rates([r for k, v in rows.items() if k != CONFIDENCE_ALONE for r in v], model)
    # and with the moved camera left to the confidence alone
    out[WITHOUT_CHECK] = flag_rates([r for k, v in rows.items() if k != CAMERA_CHECK for r in v], model)
    single = {}
    for s in SIGNALS:
        if s in model.thresholds:
            single[s] = flag_rates(every, ConfidenceModel({s: model.thresholds[s]}, f"{s} alone"))
    out["each signal alone (all conditions)"] = single
    unconv = [r for r in every if not r.get("refused")]
    out["not converged"] = {
        "bad_flagged": _frac([not r["converged"] for r in unconv if is_bad(r["err_mm"], r["err_deg"])]),
        "good_flagged": _frac([not r["converged"] for r in unconv if not is_bad(r["err_mm"], r["err_deg"])]),
    }
    return out


def _frac(v: list[bool]) -> float | None:
    return float(np.mean(v)) if v else None


def format_rates(rates: dict[str, Any]) -> str:
    def pct(x: float | None) -> str:
        return "   -" if x is None else f"{100 * x:4.0f}%"

    head = f"{'condition':36s} {'n':>3s} {'bad':>4s} {'bad flagged':>12s} {'good flagged':>13s}"
    lines = [head, "-" * len(head)]
    for k, r in rates.items():
        if "n" in r:
            lines.append(
                f"{k:36s} {r['n']:3d} {r['n_bad']:4d} {pct(r['bad_flagged']):>12s} {pct(r['good_flagged']):>13s}"
            )
    lines.append("")
    lines.append("each signal alone, all conditions:")
    for k, r in rates["each signal alone (all conditions)"].items():
        lines.append(f"  {k:34s} {'':3s} {'':4s} {pct(r['bad_flagged']):>12s} {pct(r['good_flagged']):>13s}")
    nc = rates["not converged"]
    nc_cells = f"{pct(nc['bad_flagged']):>12s} {pct(nc['good_flagged']):>13s}"
    lines.append(f"  {'not converged':34s} {'':3s} {'':4s} {nc_cells}")
    return "\n".join(lines)


def table(files: list[str]) -> str:
    """Markdown: per saved run, the calibration and the flag rates, re-scored from its rows with
    the confidence model it ran with."""
    lines = [
        "| object | modality | calibration | bad flagged, as deployed | good flagged "
        "| bad flagged without the camera check |",
        "|---|---|---|---|---|---|",
    ]
    for f in files:
        s = json.loads(Path(f).read_text())
        model = ConfidenceModel.from_json(s["confidence_model"], f)
        rates = _rates(s["rows"], model)
        c = model.calibration
        cal = "UNCALIBRATED" if c.get("failed") or "n_good" not in c else f"{c['n_good']} of {c.get('n')} right"
        dep, alone = rates[AS_DEPLOYED], rates[WITHOUT_CHECK]

        def pct(r: dict[str, Any], k: str, n: str) -> str:
            return "—" if r[k] is None else f"{100 * r[k]:.0f} % (of {r[n]})"

        lines.append(
            f"| {s['object']} | {s['modality']} | {cal} | {pct(dep, 'bad_flagged', 'n_bad')} | "
            f"{pct(dep, 'good_flagged', 'n_good')} | {pct(alone, 'bad_flagged', 'n_bad')} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    import sys

    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["table"]:
        print(table(argv[1:]))
        return 0
    from skilladapt.cli import HelpFormatter

    p = argparse.ArgumentParser(
        prog="skilladapt bench confidence",
        description=__doc__.split("\n")[0]
        + " ('table FILES...' prints the Markdown table of saved runs; also python -m skilladapt.sim.confidence)",
        formatter_class=HelpFormatter,
    )
    p.add_argument("--object", default="hammer", help="the object held (default hammer)")
    p.add_argument("--modality", default="rgb", choices=("rgb", "depth", "rgbd"), help="camera stream of the models")
    p.add_argument("--preset", default="default", help="model preset: tiny, default or wide (default default)")
    p.add_argument("--n", type=int, default=12, help="alignments per condition (half for unseen / moved camera)")
    p.add_argument(
        "--unseen", nargs="*", default=None, help=f"other objects to hold (default: two of {' '.join(DEFAULT_UNSEEN)})"
    )
    p.add_argument("--occlusion", type=float, default=0.45, help="fraction of the object's box hidden")
    splits.add_split_arguments(p, default_seed=1)
    p.add_argument(
        "--artifacts",
        "--models-root",
        dest="artifacts",
        metavar="DIR",
        type=Path,
        default=DEFAULT_ROOT,
        help=f"cache of datasets and models (default {DEFAULT_ROOT})",
    )
    p.add_argument(
        "--out", type=Path, default=None, help="JSON path (default out/confidence/<object>-<modality>-<preset>.json)"
    )
    a = p.parse_args(argv)
    s = run(
        a.object,
        a.modality,
        a.preset,
        n=a.n,
        unseen=None if a.unseen is None else tuple(a.unseen),
        occlusion=a.occlusion,
        seed=splits.run_seed_of(a),
        root=a.artifacts,
    )
    out = a.out or Path("out/confidence") / f"{a.object}-{a.modality}-{a.preset}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    s |= {"split": a.split, "seed_index": a.seed, "run_seed": splits.run_seed_of(a)}
    atomic_write_json(out, json.loads(json.dumps(s, default=str)))
    print(f"\n{a.object} ({a.modality}, preset {a.preset}); confidence model: {s['confidence_model']['source']}")
    print(format_rates(s["rates"]))
    print(f"wrote {out} ({s['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

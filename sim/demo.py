"""The end-to-end demo: learn to align a grasped tool from the camera alone, then adapt a skill.

``skilladapt demo`` (README's main command) runs, for the hammer by default:

1. self-supervised collection with the object at its reference grasp, and once per robot with the
   gripper empty (for the EEF segmenter);
2. segmentation from optical flow, UNet segmenters, the coarse and fine alignment networks;
3. the skill: the robot holds the hammer at a skill grasp, aligns it (visual servoing on the
   learned models) and the scripted hammering demonstration is recorded (DOME-style);
4. a new grasp in the gripper (a true regrasp: the fingers occlude the tool differently); the
   adapter aligns it and computes the corrective transform ``C``;
5. the skill is replayed without and with adaptation on the physics simulation.

It prints the corrective transform's error against the simulator's ground truth (evaluation only:
the method never sees it), the task outcomes and the time of each stage, and writes a plot, a
video (GIF) of the two replays and a JSON summary. Everything trained is cached under
``--artifacts``; a second run reuses it (``--retrain`` starts over).
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skilladapt.adaptation.adapter import GraspAdapter
from skilladapt.errors import LowConfidenceError, UnsafeCommandError
from skilladapt.geometry import se3
from skilladapt.geometry.correction import corrective_from_grasps
from skilladapt.geometry.metrics import pose_errors
from skilladapt.io import atomic_write_json
from skilladapt.learning.pipeline import load_servo_aligner
from skilladapt.sim.camera import SimCamera, stream_seed
from skilladapt.sim.grasp import GraspSampler
from skilladapt.sim.learning import (
    DEFAULT_ROOT,
    ModelPaths,
    ensure_models,
    reference_grasp,
    segmentation_eval,
    timings,
)
from skilladapt.sim.proxies import protocol_rig
from skilladapt.sim.robot import SimRobot
from skilladapt.sim.scene import SceneConfig, SimWorld, build_world, deployment_scene
from skilladapt.sim.skills_scripted import record_demo
from skilladapt.sim.tasks import get_task
from skilladapt.sim.tasks.replay import replay_on_robot
from skilladapt.types import F64

#: the confidence below which the demo reports that a refusing adapter would not run the skill
REFUSE_BELOW = 0.5  # GraspAdapter's default min_confidence: the confidence model's calibrated thresholds
#: an alignment below REFUSE_BELOW is asked again from other EEF start poses this many times before it is
#: refused (GraspAdapter realign_attempts: what the refusal's message tells a user to do)
REALIGN_ATTEMPTS = 2


def _task_view(world: SimWorld, T_world_fixture: F64, size: tuple[int, int] = (240, 320)) -> Any:
    """A free camera looking at the fixture, for the video only (the method uses the fixed camera)."""
    import mujoco

    renderer = world.renderer(*size)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = T_world_fixture[:3, 3] + np.array([0.0, 0.0, 0.12])
    cam.distance, cam.azimuth, cam.elevation = 0.9, 120.0, -25.0

    def render() -> NDArray[np.uint8]:
        renderer.update_scene(world.data, camera=cam)
        return renderer.render().copy()

    return render


def _servo_time(info: dict[str, Any]) -> float:
    for key in ("robot_time_s", "time_s"):
        if key in info:
            return float(info[key])
    hist = info.get("history")
    return float(hist[-1]["t"]) if isinstance(hist, list) and hist else float("nan")


def _grasp_change(A: F64, B: F64) -> tuple[float, float]:
    d = se3.inverse(A) @ B
    return float(np.linalg.norm(d[:3, 3]) * 1000), float(np.degrees(se3.geodesic_angle(d)))


def run_demo(
    *,
    object_name: str = "hammer",
    task_name: str = "hammer",
    modality: str = "rgbd",
    preset: str = "default",
    seed: int = 0,
    out_dir: Path = Path("out/demo"),
    artifacts: Path = DEFAULT_ROOT,
    retrain: bool = False,
    video: bool = True,
    progress: bool = True,
    servo_budget_s: float | None = 5.0,
) -> dict[str, Any]:
    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    task = get_task(task_name)
    if task.object_name != object_name:
        raise SystemExit(f"task {task_name!r} uses the {task.object_name}, not the {object_name}")
    paths = ModelPaths(Path(artifacts), object_name, modality, preset)
    if retrain and paths.run.exists():
        shutil.rmtree(paths.run)

    print(f"[1-2] learning to align the {object_name} from {modality} images (preset {preset!r}) ...", flush=True)
    model_dir = ensure_models(object_name, modality, preset=preset, root=Path(artifacts), progress=progress)
    learn_t = timings(model_dir)
    for k, v in learn_t.items():
        if k.endswith("_s"):  # stage times; the file also records the load and torch threads
            print(f"      {k[:-2]:18s} {v:7.1f} s")
    seg = segmentation_eval(model_dir)
    if seg:
        print(
            f"      segmentation vs the simulator's masks (evaluation only): object segmenter IoU "
            f"{seg['object_segmenter_iou']['mean']:.2f}, its training targets {seg['targets_iou']['mean']:.2f} "
            f"({100 * seg['targets']['paired_fraction']:.0f} % paired)"
        )
    aligner = load_servo_aligner(model_dir)
    if servo_budget_s is not None:  # the preset's servo, with another time budget
        aligner = aligner.with_time_budget(float(servo_budget_s))

    rng = np.random.default_rng(seed)
    T_fix = task.sample_fixture_pose(rng)
    R_grasp = reference_grasp(object_name)
    # deployment under another lighting than the collection's
    scene = deployment_scene(SceneConfig(control_dt=task.dt), seed)
    world = build_world(scene, task.obj, task, task_layout=T_fix, T_eef_obj=R_grasp)
    try:
        robot = SimRobot(world, noise_seed=stream_seed("robot", "demo", object_name, modality, seed))
        camera = SimCamera(world, modality, seed=stream_seed("demo", object_name, modality, seed))
        # the skill grasp near the reference grasp; the deployment grasp anywhere within 80 % of the
        # range the coarse model was trained on (along the handle, E x; about the closing axis, E y),
        # so up to twice that from the skill grasp
        r = aligner.coarse.ranges
        slide, rot = 0.8 * float(r.translation_m[0]), 0.8 * float(np.degrees(r.rotation_rad[1]))
        S = GraspSampler(world, R_grasp, seed=seed, max_slide_m=slide / 3, max_rot_deg=rot / 3).sample()
        D = GraspSampler(world, R_grasp, seed=seed + 1, max_slide_m=slide, max_rot_deg=rot).sample()
        dm, dd = _grasp_change(S, D)
        print(f"[3] skill grasp set; the deployment grasp will differ from it by {dm:.0f} mm / {dd:.0f} deg")

        adapter = GraspAdapter({object_name: aligner}, min_confidence=REFUSE_BELOW, realign_attempts=REALIGN_ATTEMPTS)
        refused: dict[str, str] = {}  # which alignment the adapter refused, and why

        def aligned(which: str, run: Any) -> Any:
            """The adapter's answer, or (refused) its most confident rejected alignment, recorded as is so the
            demo can show what would have happened; the refusal is reported and labels the replay."""
            n_before = len(adapter.rejected_alignments)
            try:
                return run()
            except LowConfidenceError as exc:
                refused[which] = str(exc)
                best = max(adapter.rejected_alignments[n_before:], key=lambda a: a.confidence)
                print(f"    the {which} alignment was REFUSED by the adapter: {exc}")
                return best

        world.set_grasp(S)
        t0 = time.perf_counter()
        seen = protocol_rig(robot, camera)  # what the learned aligner receives: the protocols only
        s_align = aligned("skill", lambda: adapter.record_skill_grasp(task.name, object_name, *seen))
        if "skill" in refused:
            adapter.set_skill_alignment(task.name, object_name, s_align.X_eef, confidence=s_align.confidence)
        t_skill = time.perf_counter() - t0
        demo = record_demo(task, T_fix, S)

        world.reset()
        task.place_fixture(world.model, world.data, T_fix)
        world.set_grasp(D)
        t0 = time.perf_counter()
        d_align = aligned("deployment", lambda: adapter.deploy(object_name, *seen))
        if "deployment" in refused:
            adapter.set_deployment_alignment(object_name, d_align.X_eef, confidence=d_align.confidence)
        t_deploy = time.perf_counter() - t0
        corr = adapter.correction(task.name)
        try:
            corr.check()  # confidence, age (robot time), trained range: what adapt() and every route check
        except UnsafeCommandError as exc:
            refused.setdefault("correction", str(exc))
            print(f"    the corrective transform was REFUSED: {exc}")
        C_true = corrective_from_grasps(S, D)
        err = pose_errors(corr.C_eef, C_true)
        e = err.summary()
        print(
            f"[4] corrective transform: {corr.translation_m * 1000:.1f} mm / {np.degrees(corr.rotation_rad):.1f} deg; "
            f"error vs ground truth {err.translation_mm[0]:.2f} mm / {err.angle_deg[0]:.2f} deg "
            f"(per-DoF mean {e['position_mm_mean']:.2f} mm / {e['orientation_deg_mean']:.2f} deg)"
        )
        print(
            f"    servoing: skill grasp {_servo_time(s_align.info):.2f} s robot time, deployment "
            f"{_servo_time(d_align.info):.2f} s ({t_skill:.1f} s / {t_deploy:.1f} s wall); "
            f"confidence {s_align.confidence:.2f} / {d_align.confidence:.2f}"
        )
        for which, a in (("skill", s_align), ("deployment", d_align)):
            if which in refused:
                flags = ", ".join(a.info.get("flags", [])) or "-"
                print(
                    f"    the {which} alignment is below confidence {REFUSE_BELOW} (signals beyond their "
                    f"thresholds: {flags}): the adapted skill is NOT run; the replay below shows what would "
                    "have happened had it been, labelled as such"
                )
        adapted_label = "with_adaptation"  # with a refusal: a counterfactual, labelled in the output and summary

        outcomes: dict[str, bool] = {}
        frames: dict[str, list[NDArray[np.uint8]]] = {}
        render = _task_view(world, T_fix) if video else None
        for label, poses in (
            ("without_adaptation", demo.eef_poses()),
            (adapted_label, demo.eef_poses(corr.C_eef)),
        ):
            world.reset()
            task.place_fixture(world.model, world.data, T_fix)
            world.set_grasp(D)
            fr: list[NDArray[np.uint8]] = []
            res = replay_on_robot(
                robot, task, poses, frames=fr if render else None, camera=_Renderable(render), frame_every=4
            )
            outcomes[label] = bool(res.success)
            frames[label] = fr
            outcome = "SUCCESS" if res.success else "failure"
            what = label.replace("_", " ")
            if label == adapted_label and refused:
                what = "with adaptation (REFUSED; what would have happened, not a result)"
            print(f"[5] replay under the new grasp {what:20s}: {outcome}")
    finally:
        world.close()

    summary: dict[str, Any] = {
        "object": object_name,
        "task": task_name,
        "modality": modality,
        "preset": preset,
        "seed": seed,
        "grasp_change_mm_deg": [dm, dd],
        "C_error_translation_mm": float(err.translation_mm[0]),
        "C_error_angle_deg": float(err.angle_deg[0]),
        "C_error_per_dof": dict(
            zip(("x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg"), map(float, err.per_dof[0]), strict=True)
        ),
        "outcomes": outcomes,
        "refused": refused,  # non-empty: the adapted run is a counterfactual, not the method's result
        "confidence": {"skill": float(s_align.confidence), "deployment": float(d_align.confidence)},
        "alignment_info": {"skill": s_align.info, "deployment": d_align.info},
        "learning_times_s": learn_t,
        "segmentation_eval": seg,
        "total_wall_s": time.perf_counter() - t_start,
    }
    atomic_write_json(out_dir / "summary.json", json.loads(json.dumps(summary, default=str)))
    _plot(summary, out_dir / "demo.png")
    if video:
        _gif(frames, out_dir / "replays.gif")
    print(
        f"done in {summary['total_wall_s'] / 60:.1f} min; wrote {out_dir}/summary.json, demo.png"
        + (", replays.gif" if video else "")
    )
    return summary


class _Renderable:
    """Adapter so replay_on_robot's ``camera.render_rgb()`` renders the task view."""

    def __init__(self, render: Any) -> None:
        self._render = render

    def render_rgb(self) -> NDArray[np.uint8]:
        return self._render()


def _plot(summary: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    per = summary["C_error_per_dof"]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
    axes[0].bar(["x", "y", "z"], [per["x_mm"], per["y_mm"], per["z_mm"]], color="#3b7dd8")
    axes[0].set_ylabel("|error| (mm)")
    axes[0].set_title("corrective transform: position")
    axes[1].bar(["rx", "ry", "rz"], [per["rx_deg"], per["ry_deg"], per["rz_deg"]], color="#d8843b")
    axes[1].set_ylabel("|error| (deg)")
    axes[1].set_title("orientation")
    o = summary["outcomes"]
    fig.suptitle(
        f"{summary['object']} ({summary['modality']}): without adaptation "
        f"{'success' if o['without_adaptation'] else 'failure'}, with adaptation "
        f"{'success' if o['with_adaptation'] else 'failure'}"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _gif(frames: dict[str, list[NDArray[np.uint8]]], path: Path) -> None:
    import cv2
    import imageio.v2 as imageio

    seq: list[Any] = []  # imageio's stubs take a list of ArrayLike (a list is invariant)
    for label, fr in frames.items():
        for f in fr:
            f = f.copy()
            cv2.putText(
                f, label.replace("_", " "), (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1, cv2.LINE_AA
            )
            seq.append(f)
    if seq:
        imageio.mimsave(path, seq, duration=0.08, loop=0)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--object", default="hammer", help="object to learn (default: hammer)")
    p.add_argument("--task", default=None, help="task whose skill is adapted (default: the object's task)")
    p.add_argument(
        "--modality", default="rgbd", choices=("rgb", "depth", "rgbd"), help="default rgbd: the most accurate (README)"
    )
    p.add_argument("--preset", default="default", choices=("default", "tiny"), help="tiny: a seconds-long smoke run")
    p.add_argument("--seed", type=int, default=0, help="seed of the deployment grasp and the trial (default 0)")
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="report and video folder")
    p.add_argument("--artifacts", type=Path, default=DEFAULT_ROOT, help="cache of datasets and models")
    p.add_argument("--retrain", action="store_true", help="discard cached datasets and models of this run")
    p.add_argument("--no-video", action="store_true", help="skip the video")
    p.add_argument("--servo-budget", type=float, default=5.0, help="servoing budget per alignment, s (the paper: 5)")


def main(args: argparse.Namespace) -> int:
    task = args.task or args.object
    summary = run_demo(
        object_name=args.object,
        task_name=task,
        modality=args.modality,
        preset=args.preset,
        seed=args.seed,
        out_dir=args.out,
        artifacts=args.artifacts,
        retrain=args.retrain,
        video=not args.no_video,
        servo_budget_s=args.servo_budget,
    )
    return 0 if summary["outcomes"]["with_adaptation"] else 1

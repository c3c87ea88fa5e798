"""Accuracy of the learned aligner on one object (paper appendix II-A), per alignment variant.

A study, not shipped (research/README.md); the product's accuracy benchmark is ``skilladapt bench accuracy``.
``python research/accuracy_variants.py --object hammer --modality rgb --preset default --pairs 20
[--protocol emulated|regrasp]`` loads (or trains, :func:`skilladapt.sim.learning.ensure_models`) the
models, then for ``K`` skill grasps × ``pairs / K`` deployment grasps (paper: 4 × 5):

1. the skill grasp ``S`` is set in the gripper and aligned (``S_X``);
2. the deployment grasp is made and aligned (``D_X``):

   * ``emulated`` (the paper's protocol): the grasp stays ``S``; the EEF is displaced by a random
     ``M`` the aligner does not know about (the robot reports ``T · M⁻¹`` and executes ``T · M``),
     so it sees the grasp ``M · S``; the true ``C = M⁻¹``.
   * ``regrasp``: a true new grasp ``D`` in the gripper (``world.set_grasp(D)``; the fingers hide
     other parts of the tool); true ``C = S · D⁻¹``.

3. ``C = S_X⁻¹ · D_X`` is compared with the truth (:func:`skilladapt.geometry.correction.corrective_from_grasps`).

Variants: ``none`` (C = I), ``single-shot f`` (one prediction of f at the reference pose),
``f-only servo`` (the VisualServoAligner with f alone), ``f->g servo`` (the full aligner, eq. 9).
Also reported: each alignment's own error against the true ``X = R · G⁻¹`` (for S and D), the
servo's robot time, and the inference rate (segmenter + network per frame, and with capture).
Grasps are sampled like the experiment runner's accuracy experiment (±3 cm slide, ±25°, ±6 mm
depth around the reference grasp; ``M`` in ±(30, 10, 20) mm, ±(20, 20, 6)°): inside the range the
models are trained on (:data:`skilladapt.learning.collect.DEFAULT_RANGES`).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from skilladapt.errors import InvalidInputError, SkillAdaptError
from skilladapt.geometry import se3
from skilladapt.geometry.correction import corrective_from_grasps, corrective_transform
from skilladapt.geometry.metrics import PoseErrors, format_summary_table, pose_errors
from skilladapt.io import atomic_write_json
from skilladapt.learning.align.servo import ServoConfig, VisualServoAligner
from skilladapt.learning.pipeline import load_aligner
from skilladapt.sim import splits
from skilladapt.sim.descriptions import load_scene, resolve_object
from skilladapt.sim.experiments.methods import DisplacedRobot
from skilladapt.sim.learning import DEFAULT_ROOT, ensure_models, reference_grasp, timings
from skilladapt.sim.proxies import protocol_rig
from skilladapt.types import F64

VARIANTS = ("none", "single-shot f", "f-only servo", "f->g servo")
GRASP_RANGE = {"max_slide_m": 0.03, "max_rot_deg": 25.0, "max_depth_m": 0.006}
M_TRANSLATION_M = (0.03, 0.01, 0.02)
M_ROTATION_RAD = tuple(float(np.radians(a)) for a in (20.0, 20.0, 6.0))


def _sample_grasp(world: Any, around: F64, seed: int) -> F64:
    from skilladapt.sim.grasp import GraspSampler

    last: Exception | None = None
    for attempt in range(20):
        try:
            return GraspSampler(world, around, seed=seed * 1000 + attempt, **GRASP_RANGE).sample()
        except InvalidInputError as e:
            last = e
    raise InvalidInputError(f"no valid grasp: {last}")


def single_shot(aligner: VisualServoAligner, robot: Any, camera: Any) -> tuple[F64, dict[str, Any]]:
    """One prediction of f at the reference pose: ``X = p · P`` (``P`` ≈ I after the move)."""
    R = aligner.R_world_eef
    robot.move_eef_to(R)
    P = se3.inverse(R) @ robot.eef_pose()
    p, _ = aligner.predict(camera.capture(), aligner.coarse)
    return p @ P, {}


def servo(aligner: VisualServoAligner, robot: Any, camera: Any) -> tuple[F64, dict[str, Any]]:
    a = aligner.align(robot, camera)
    keep = ("iterations", "converged", "phase", "robot_seconds", "wall_seconds", "residual_mm", "residual_deg")
    return a.X_eef, {k: a.info.get(k) for k in keep}


def inference_rate(aligner: VisualServoAligner, camera: Any, n: int = 40) -> dict[str, float]:
    """Frames per second of segmenter + network (f, g) on live frames, and of capture alone."""
    frames = [camera.capture() for _ in range(4)]
    t0 = time.perf_counter()
    for _ in range(n):
        camera.capture()
    cap = (time.perf_counter() - t0) / n
    out: dict[str, float] = {"capture_hz": 1.0 / cap}
    for name, model in (("f", aligner.coarse), ("g", aligner.fine)):
        if model is None:
            continue
        aligner.predict(frames[0], model)
        t0 = time.perf_counter()
        for i in range(n):
            aligner.predict(frames[i % len(frames)], model)
        dt = (time.perf_counter() - t0) / n
        out[f"{name}_inference_hz"] = 1.0 / dt
        out[f"{name}_with_capture_hz"] = 1.0 / (dt + cap)
    return out


def run(
    object_name: str = "hammer",
    modality: str = "rgb",
    preset: str = "default",
    *,
    pairs: int = 20,
    skill_grasps: int = 4,
    protocol: str = "emulated",
    seed: int = 0,
    root: Path = DEFAULT_ROOT,
    variants: tuple[str, ...] = VARIANTS,
    servo_overrides: dict[str, Any] | None = None,
    model_dir: Path | None = None,
    progress: bool = True,
    scene: Any = None,
) -> dict[str, Any]:
    """``scene`` (a :class:`~skilladapt.sim.scene.SceneConfig`, default the default rig) is the rig the
    models are trained and scored on."""
    from skilladapt.sim.camera import SimCamera, stream_seed
    from skilladapt.sim.objects import get_object
    from skilladapt.sim.robot import SimRobot
    from skilladapt.sim.scene import SceneConfig, build_world, deployment_scene

    scene = scene or SceneConfig()

    if protocol not in ("emulated", "regrasp"):
        raise InvalidInputError(f"protocol must be 'emulated' or 'regrasp'; got {protocol!r}")
    if model_dir is None:
        model_dir = ensure_models(object_name, modality, preset=preset, root=root, scene=scene, progress=progress)
    full = load_aligner(model_dir, fine=True)
    deployed = "f->g servo" if load_aligner(model_dir).fine is not None else "f-only servo"
    if servo_overrides:
        full.config = replace(full.config, **servo_overrides)
    f_only = VisualServoAligner(full.segmenter, full.coarse, None, full.config, full.reference_area_px)
    servo_f_only = replace(full.config)
    f_only.config = servo_f_only
    R_grasp = reference_grasp(object_name)
    # deployment under another lighting than the collection's (the scene's own when it says not to change)
    world = build_world(deployment_scene(scene, seed), obj=get_object(object_name), T_eef_obj=R_grasp)
    K = max(1, min(skill_grasps, pairs))
    per_skill = int(np.ceil(pairs / K))
    est: dict[str, list[F64]] = {v: [] for v in variants}
    x_err: dict[str, dict[str, list[F64]]] = {v: {"S": [], "S_true": [], "D": [], "D_true": []} for v in variants}
    records: list[dict[str, Any]] = []
    C_true_all: list[F64] = []
    failures: dict[str, int] = {v: 0 for v in variants}
    wall0 = time.perf_counter()
    try:
        robot = SimRobot(world, noise_seed=stream_seed("robot", "accuracy", object_name, modality, seed))
        bot = DisplacedRobot(robot)
        camera = SimCamera(world, modality, seed=stream_seed("accuracy", object_name, modality, seed))
        seen = protocol_rig(bot, camera)  # what the learned aligner receives: the protocols only
        rates = inference_rate(full, seen[1])
        methods = {"single-shot f": (single_shot, full), "f-only servo": (servo, f_only), "f->g servo": (servo, full)}
        k = 0
        for i in range(K):
            world.reset()
            S = _sample_grasp(world, R_grasp, seed * 7919 + 2 * i + 1)
            S_cache: dict[str, tuple[F64, dict[str, Any]]] = {}
            for j in range(per_skill):
                if k >= pairs:
                    break
                k += 1
                rng = np.random.default_rng([seed, i, j])
                if protocol == "emulated":
                    M = np.asarray(se3.random_uniform_box(rng, M_TRANSLATION_M, M_ROTATION_RAD), float).reshape(4, 4)
                    D = M @ S
                else:
                    M = None
                    D = _sample_grasp(world, R_grasp, seed * 7919 + 100_003 + 50 * i + j)
                C_true = corrective_from_grasps(S, D)
                C_true_all.append(C_true)
                rec: dict[str, Any] = {
                    "skill": i,
                    "deploy": j,
                    "S": S.tolist(),
                    "D": D.tolist(),
                    "C_true": C_true.tolist(),
                }
                for v in variants:
                    if v == "none":
                        est[v].append(se3.identity())
                        continue
                    fn, al = methods[v]
                    try:
                        if v not in S_cache:
                            world.set_grasp(S)
                            bot.M = se3.identity()
                            robot.teleport_eef_to(world.T_world_ref)
                            S_cache[v] = fn(al, *seen)
                        S_X, s_info = S_cache[v]
                        if protocol == "emulated":
                            world.set_grasp(S)
                            bot.M = M
                        else:
                            world.set_grasp(D)
                            bot.M = se3.identity()
                        robot.teleport_eef_to(world.T_world_ref)
                        D_X, d_info = fn(al, *seen)
                        C = corrective_transform(S_X, D_X)
                        x_err[v]["S"].append(S_X)
                        x_err[v]["S_true"].append(R_grasp @ se3.inverse(S))
                        x_err[v]["D"].append(D_X)
                        x_err[v]["D_true"].append(R_grasp @ se3.inverse(D))
                        rec[v] = {"skill_info": s_info, "deploy_info": d_info, "C": C.tolist()}
                    except SkillAdaptError as e:
                        failures[v] += 1
                        C = se3.identity()
                        rec[v] = {"error": f"{type(e).__name__}: {e}"[:300]}
                    finally:
                        bot.M = se3.identity()
                    est[v].append(C)
                records.append(rec)
                if progress:
                    e = {v: pose_errors(est[v][-1], C_true).summary() for v in variants}
                    cells = "  ".join(
                        f"{v}: {s['position_mm_mean']:.2f}mm/{s['orientation_deg_mean']:.2f}°" for v, s in e.items()
                    )
                    print(f"[{k}/{pairs}] {cells}", flush=True)
    finally:
        world.close()
    true = np.stack(C_true_all)
    errs: dict[str, PoseErrors] = {v: pose_errors(np.stack(est[v]), true) for v in variants}
    align_errs: dict[str, PoseErrors] = {}
    for v in variants:
        if x_err[v]["S"]:
            align_errs[f"{v} S_X"] = pose_errors(np.stack(x_err[v]["S"]), np.stack(x_err[v]["S_true"]))
            align_errs[f"{v} D_X"] = pose_errors(np.stack(x_err[v]["D"]), np.stack(x_err[v]["D_true"]))
    servo_t = {
        v: [r[v][w]["robot_seconds"] for r in records if "C" in r.get(v, {}) for w in ("deploy_info",)]
        for v in variants
        if "servo" in v
    }
    summary = {
        "object": object_name,
        "modality": modality,
        "preset": preset,
        "protocol": protocol,
        "pairs": len(true),
        "skill_grasps": K,
        "seed": seed,
        "servo_config": asdict(full.config),
        "model_dir": str(model_dir),
        "deployed_variant": deployed,  # what load_aligner gives a user (chosen at calibration)
        "learning_timings_s": timings(model_dir),
        "inference": rates,
        "servo_robot_s": {v: {"mean": float(np.mean(t)), "max": float(np.max(t))} for v, t in servo_t.items() if t},
        "failures": failures,
        "errors": {v: e.summary() for v, e in errs.items()},
        "alignment_errors": {v: e.summary() for v, e in align_errs.items()},
        "table": format_summary_table(errs),
        "alignment_table": format_summary_table(align_errs),
        "wall_s": time.perf_counter() - wall0,
        "records": records,
    }
    return summary


def errors_from_records(summary: dict[str, Any], variant: str, symmetric: bool = False) -> PoseErrors | None:
    """C errors of one variant from a saved summary's records (symmetry-aware for a symmetric object)."""
    from skilladapt.geometry.metrics import symmetric_pose_errors
    from skilladapt.sim.objects import get_object

    recs = [r for r in summary["records"] if "C" in r.get(variant, {})]
    if not recs:
        return None
    C = np.array([r[variant]["C"] for r in recs], float)
    C_true = np.array([r["C_true"] for r in recs], float)
    axis = get_object(summary["object"]).symmetry_axis if symmetric else None
    if axis is None:
        return pose_errors(C, C_true)
    return symmetric_pose_errors(C, C_true, np.array([r["D"] for r in recs], float), axis)


def deployed_variant(summary: dict[str, Any]) -> str:
    """The variant a user of the models gets: the model bundle's ``use_fine`` as it is now (chosen
    at calibration, which may have run again since; both variants are in the records), else the
    summary's record of it, else f then g."""
    from skilladapt.errors import CorruptStateError
    from skilladapt.learning.align.variants import ServoVariant
    from skilladapt.learning.bundle import read_bundle

    try:
        b = read_bundle(Path(summary["model_dir"]))
    except (OSError, KeyError, CorruptStateError):
        return str(summary.get("deployed_variant", ServoVariant.F_G))
    return str(ServoVariant.of(b.servo_models))


def table_of(files: list[Path], variant: str = "deployed") -> str:
    """Markdown table of saved accuracy summaries: per-DoF mean ± std, averages, norms, failures.
    ``variant``: one of :data:`VARIANTS`, or ``deployed`` (each model's own choice, column "models")."""
    from skilladapt.geometry.metrics import DOF_NAMES
    from skilladapt.sim.objects import get_object

    head = (
        "| object | modality | protocol | models | n | "
        + " | ".join(DOF_NAMES)
        + " | pos mm | rot deg | norm mm | geo deg |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    # per (modality, protocol): each object's (pos, rot) means, symmetry-aware where it declares one
    per_group: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for f in sorted(files):
        s = json.loads(Path(f).read_text())
        kinds = [False] + ([True] if get_object(s["object"]).symmetry_axis is not None else [])
        v = deployed_variant(s) if variant == "deployed" else variant
        models = "f, g" if v == "f->g servo" else "f" if v == "f-only servo" else v
        # a preset other than the default is part of the modality's name (its average is its own)
        modality = s["modality"] if s.get("preset", "default") == "default" else f"{s['modality']} ({s['preset']})"
        for sym in kinds:
            e = errors_from_records(s, v, sym)
            if e is None:
                continue
            m = e.summary()
            cells = " | ".join(f"{m[f'{n}_mean']:.2f} ± {m[f'{n}_std']:.2f}" for n in DOF_NAMES)
            fails = s["failures"].get(v, 0)
            name = s["object"] + (" (symmetry-aware)" if sym else "")
            if sym == kinds[-1]:
                per_group.setdefault((modality, s["protocol"]), []).append(
                    (m["position_mm_mean"], m["orientation_deg_mean"])
                )
            lines.append(
                f"| {name} | {modality} | {s['protocol']} | {models} | "
                f"{len(e)}{f' ({fails} failed)' if fails else ''} | "
                f"{cells} | **{m['position_mm_mean']:.2f}** | **{m['orientation_deg_mean']:.2f}** | "
                f"{m['translation_norm_mm_mean']:.2f} | {m['geodesic_deg_mean']:.2f} |"
            )
    blank = " | ".join("" for _ in DOF_NAMES)
    for (modality, protocol), vals in sorted(per_group.items()):
        pos, rot = np.mean(vals, axis=0)
        name = f"average of {len(vals)} object{'s' if len(vals) != 1 else ''}"
        lines.append(f"| **{name}** | {modality} | {protocol} | | | {blank} | **{pos:.2f}** | **{rot:.2f}** | | |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    if argv is None:
        import sys

        argv = sys.argv[1:]
    if argv and argv[0] == "table":
        t = argparse.ArgumentParser(prog="python research/accuracy_variants.py table")
        t.add_argument("files", nargs="+", type=Path, help="summaries written by the accuracy runs")
        t.add_argument("--variant", default="deployed", choices=("deployed", *VARIANTS))
        ta = t.parse_args(argv[1:])
        print(table_of(ta.files, ta.variant))
        return 0
    p = argparse.ArgumentParser(
        prog="python research/accuracy_variants.py",
        description=__doc__.split("\n")[0] + " ('table FILES...' prints the Markdown table of saved runs)",
    )
    p.add_argument("--object", default="hammer", help="a built-in object's name or a tool file (.toml / .json)")
    p.add_argument("--scene", type=Path, default=None, help="a scene file (.toml / .json); default: the default rig")
    p.add_argument("--modality", default="rgb", choices=("rgb", "depth", "rgbd"))
    p.add_argument("--preset", default="default")
    p.add_argument("--pairs", type=int, default=20)
    p.add_argument("--skill-grasps", type=int, default=4)
    p.add_argument("--protocol", default="emulated", choices=("emulated", "regrasp"))
    splits.add_split_arguments(p, default_seed=0)
    p.add_argument("--artifacts", type=Path, default=DEFAULT_ROOT)
    p.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated subset of " + ", ".join(VARIANTS))
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="JSON path (default out/accuracy/<object>-<modality>-<preset>-<protocol>.json)",
    )
    p.add_argument(
        "--servo",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a ServoConfig field of the bundle (repeatable), e.g. --servo average_last=8",
    )
    p.add_argument("--model-dir", type=Path, default=None, help="evaluate these trained models (skips ensure_models)")
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    try:
        a.object = resolve_object(a.object)
        scene = load_scene(a.scene)
    except SkillAdaptError as exc:
        p.error(str(exc))
    overrides: dict[str, Any] = {}
    for kv in a.servo:
        key, _, val = kv.partition("=")
        if key not in ServoConfig.__dataclass_fields__:
            p.error(f"unknown servo setting {key!r}")
        typ = type(getattr(ServoConfig(), key))
        if typ is bool:
            overrides[key] = val.strip().lower() in ("1", "true", "yes", "on")
        else:
            overrides[key] = val if typ is str else typ(float(val)) if typ is int else typ(val)
    variants = tuple(v.strip() for v in a.variants.split(",") if v.strip())
    bad = [v for v in variants if v not in VARIANTS]
    if bad:
        p.error(f"unknown variants {bad}; choose from {VARIANTS}")
    s = run(
        a.object,
        a.modality,
        a.preset,
        pairs=a.pairs,
        skill_grasps=a.skill_grasps,
        protocol=a.protocol,
        seed=splits.run_seed_of(a),
        root=a.artifacts,
        variants=variants,
        servo_overrides=overrides,
        model_dir=a.model_dir,
        progress=not a.no_progress,
        scene=scene,
    )
    out = a.out or Path("out/accuracy") / f"{a.object}-{a.modality}-{a.preset}-{a.protocol}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    s |= {"split": a.split, "seed_index": a.seed, "run_seed": splits.run_seed_of(a)}
    atomic_write_json(out, json.loads(json.dumps(s, default=str)))
    print(f"\n{a.object} ({a.modality}, preset {a.preset}, {a.protocol}, n={s['pairs']}): C error, per-DoF mean ± std")
    print(s["table"])
    print("\nper-alignment error against the true X = R·G⁻¹")
    print(s["alignment_table"])
    print(f"\nfailures {s['failures']}; servo robot time (deployment) {s['servo_robot_s']}")
    print(f"inference {json.dumps({k: round(v, 1) for k, v in s['inference'].items()})}")
    print(f"learning timings {json.dumps({k: round(v, 1) for k, v in s['learning_timings_s'].items()})}")
    print(f"wrote {out} ({s['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

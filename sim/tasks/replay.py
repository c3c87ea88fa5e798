"""Replaying EEF paths on the simulated Sawyer (used by the evaluation and the examples).

The Sawyer is redundant (7 joints): which IK branch the arm starts on decides whether a whole path
can be tracked (a horizontal gripper near the table, a gripper tilted by a deployment grasp).
:func:`plan_start_posture` picks the start posture: IK of the first pose from several seeds, then
warm-started IK along the whole path (every ``check_every``-th pose), rejecting branches that lose
track, move a joint faster than the robot can, or put the arm into the table or a fixture. The replay
(:func:`replay_on_robot`) then starts there and streams every pose with ``SimRobot.servo_eef``.

Motion safety (issue 7): ``replay_on_robot(..., guard=sim_guard(robot))`` passes every command through a
:class:`skilladapt.safety.CommandGuard` (validation, step and jump limits, the sim's workspace box
:func:`sim_workspace`) before the robot sees it; with ``start_pose`` the adapted start is reached by a
planned, speed- and acceleration-limited transition. :func:`switch_path` blends a correction in mid-run.
:func:`hand_clearance` tells whether a grasp makes a task physically impossible (the hand itself in a
fixture), which the evaluation uses to redraw such deployment grasps.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any, cast

import mujoco
import numpy as np

from skilladapt.errors import InvalidInputError, SkillAdaptError, UnsafeCommandError
from skilladapt.geometry import se3
from skilladapt.safety import (
    CommandGuard,
    SafetyLimits,
    WorkspaceBox,
    measure_profile,
    plan_transition,
    pose_distance,
    transition_duration,
)
from skilladapt.sim.tasks.base import Task, TaskResult, min_jerk
from skilladapt.types import F64


def _robot_collides(world: Any, q: F64) -> bool:
    """Whether the arm (not the grasped object) touches anything at joint positions ``q`` (scratch data)."""
    m, d = world.model, world.scratch
    d.qpos[:] = world.data.qpos
    d.qpos[world.arm_qpos_adr] = q
    mujoco.mj_forward(m, d)
    moving = m.body_weldid[m.geom_bodyid] != 0  # the arm's base is welded to the world (it sits on the pedestal)
    robot = {int(g) for g in (*world.robot_geoms, *world.gripper_geoms) if moving[g]}
    for i in range(d.ncon):
        c = d.contact[i]
        g1, g2 = int(c.geom1), int(c.geom2)
        if (g1 in robot) != (g2 in robot) and c.dist < -0.002:
            return True
    return False


def hand_geoms(world: Any) -> list[int]:
    """Colliding geoms rigid with E during a run: the last arm link's subtree without the grasped object."""
    m = world.model
    last = int(m.jnt_bodyid[m.dof_jntid[world.arm_dof_adr[-1]]])
    obj = int(world.object_body)

    def below(b: int, root: int) -> bool:
        while b > 0:
            if b == root:
                return True
            b = int(m.body_parentid[b])
        return False

    return [
        g
        for g in range(m.ngeom)
        if (m.geom_contype[g] or m.geom_conaffinity[g])
        and below(int(m.geom_bodyid[g]), last)
        and not below(int(m.geom_bodyid[g]), obj)
    ]


def hand_clearance(world: Any, task: Task, poses: F64, *, every: int = 5, with_tool: bool = False) -> float:
    """Smallest signed distance (m) between the hand and the task's fixtures when the EEF follows
    ``poses`` (every ``every``-th pose and the last): negative when the hand itself would have to pass
    through a fixture to make the tool follow the path, whatever the arm does.

    The hand is everything rigid with E during a run: the last link (after the last arm joint), the
    gripper and its fingers as the grasp set them. Uses the live state's geometry relative to E, on
    the scratch data. ``with_tool``: the grasped tool counts too (is the pose free at all?)."""
    m, d = world.model, world.scratch
    d.qpos[:] = world.data.qpos
    mujoco.mj_kinematics(m, d)
    T_e = np.eye(4)
    T_e[:3, :3] = d.site_xmat[world.eef_site].reshape(3, 3)
    T_e[:3, 3] = d.site_xpos[world.eef_site]
    T_inv = np.linalg.inv(T_e)
    hand = hand_geoms(world)
    if with_tool:
        hand += [int(g) for g in task.tool_geom_ids(m)]
    rel = []
    for g in hand:
        T_g = np.eye(4)
        T_g[:3, :3] = d.geom_xmat[g].reshape(3, 3)
        T_g[:3, 3] = d.geom_xpos[g]
        rel.append(T_inv @ T_g)
    fixture = [int(g) for g in task.fixture_geom_ids(m) if m.geom_contype[g] or m.geom_conaffinity[g]]
    idx = list(range(0, len(poses), max(1, every)))
    if idx[-1] != len(poses) - 1:
        idx.append(len(poses) - 1)
    best = np.inf
    for i in idx:
        for g, R in zip(hand, rel, strict=True):
            T_g = poses[i] @ R
            d.geom_xpos[g] = T_g[:3, 3]
            d.geom_xmat[g] = T_g[:3, :3].ravel()
        for g in hand:
            for f in fixture:
                best = min(best, float(mujoco.mj_geomDistance(m, d, g, f, 0.05, None)))
    return float(best)


def plan_start_posture(
    robot: Any, poses: F64, *, check_every: int = 4, n_seeds: int = 32, seed: int = 0
) -> tuple[F64, bool]:
    """A start posture from which the whole path ``poses`` tracks; ``(q, feasible)``."""
    world, ik = robot.world, robot.ik
    poses = np.asarray(poses, float)
    poses = poses[np.isfinite(poses).all(axis=(1, 2))]  # a malformed pose is the guard's to reject, not planned
    if len(poses) == 0:
        return world.arm_qpos, False
    rng = np.random.default_rng(seed)
    lo, hi = world.arm_limits[:, 0], world.arm_limits[:, 1]
    seeds = [world.arm_qpos, np.asarray(ik.q_rest, float)] + [rng.uniform(lo, hi) for _ in range(n_seeds)]
    max_step = robot.max_joint_speed * robot.control_dt * check_every * 1.5 + 0.05
    best: tuple[float, F64] | None = None
    idx = list(range(check_every, len(poses), check_every))
    if not idx or idx[-1] != len(poses) - 1:
        idx.append(len(poses) - 1)
    for s in seeds:
        r0 = ik.solve(poses[0], s, restarts=0)
        if not r0.success or _robot_collides(world, r0.q):
            continue
        q, ok, travel = r0.q, True, 0.0
        for i in idx:
            r = ik.solve(poses[i], q, max_iters=60, restarts=0)
            if (
                not r.success
                or np.abs(r.q - q).max() > max_step
                or (i % (4 * check_every) == 0 and _robot_collides(world, r.q))
            ):
                ok = False
                break
            travel += float(np.abs(r.q - q).sum())
            q = r.q
        if ok and (best is None or travel < best[0]):
            best = (travel, r0.q)
            if travel < 1.0:
                break
    if best is None:
        r = ik.solve(poses[0], world.arm_qpos)
        return r.q, False
    return best[1], True


def sim_workspace(world: Any, *, margin_m: float = 0.02, height_m: float = 0.7) -> WorkspaceBox:
    """The sim's safe EEF box: over the table (its footprint plus ``margin_m`` towards the robot), from
    ``margin_m`` above the table top up to ``height_m`` above it (world frame, metres)."""
    cfg = world.config
    (cx, cy), (hx, hy), top = cfg.table_center, cfg.table_half_size, cfg.table_height
    return WorkspaceBox(lo=(cx - hx - 0.15, cy - hy, top + margin_m), hi=(cx + hx, cy + hy, top + height_m))


def sim_guard(robot: Any, **limits: Any) -> CommandGuard:
    """A :class:`~skilladapt.safety.CommandGuard` (no ``emit``) for the SimRobot: the default
    :class:`~skilladapt.safety.SafetyLimits` at the robot's ``control_dt`` (``limits`` override them)
    and :func:`sim_workspace`."""
    return CommandGuard(SafetyLimits.for_robot(robot, **limits), workspace=sim_workspace(robot.world), name="sim")


def switch_path(before: F64, after: F64, k: int, limits: SafetyLimits, *, margin: float = 0.9) -> tuple[F64, int]:
    """Switch from one skill path to another mid-run without stopping: from index ``k`` on, the
    command blends ``before_i · interp(I, before_i⁻¹ after_i, s_i)`` with a minimum-jerk ``s`` from 0 to
    1, then follows ``after``. The blend's own motion (the switch at ``k``) is planned within ``margin``
    of ``limits`` minus the peak speed of ``before`` (the skill keeps moving while the correction comes in).
    E.g. ``after = before · C``: a correction ``C`` applied mid-run. Returns ``(path, n)``, ``n`` the blend's
    number of cycles; the path has the length of ``before``."""
    before, after = np.asarray(before, float), np.asarray(after, float)
    if before.shape != after.shape or not 0 <= k < len(before) - 1:
        raise InvalidInputError(
            f"switch_path needs two paths of one shape and 0 <= k < N - 1; got {before.shape}, {after.shape}, k={k}"
        )
    prof = measure_profile(before, limits.control_dt)

    def room(name: str, peak: str) -> float:
        full = getattr(limits, name)
        return max(0.1 * full, margin * full - prof[peak])

    lim = replace(
        limits,
        max_linear_speed=room("max_linear_speed", "peak_linear_speed"),
        max_angular_speed=room("max_angular_speed", "peak_angular_speed"),
        max_linear_accel=room("max_linear_accel", "peak_linear_accel"),
        max_angular_accel=room("max_angular_accel", "peak_angular_accel"),
    )
    dp, dth = pose_distance(before[k], after[k])
    n = max(1, int(np.ceil(transition_duration(dp, dth, lim) / limits.control_dt)))
    out = after.copy()
    out[: k + 1] = before[: k + 1]
    i = np.arange(k + 1, min(k + n, len(before) - 1) + 1)
    s = min_jerk((i - k) / n)
    rel = se3.inverse(before[i]) @ after[i]
    out[i] = before[i] @ np.stack([se3.interpolate(np.eye(4), r, float(si)) for r, si in zip(rel, s, strict=True)])
    return out, n


def replay_on_robot(
    robot: Any,
    task: Task,
    poses: F64,
    *,
    frames: list[np.ndarray] | None = None,
    camera: Any = None,
    frame_every: int = 5,
    guard: CommandGuard | None = None,
    start_pose: F64 | None = None,
    log: dict[str, Any] | None = None,
    transition_margin: float = 0.9,
) -> TaskResult:
    """Start at a planned posture for ``poses[0]``, stream ``poses[1:]`` with ``servo_eef`` and judge the task.

    The world's fixture pose and grasp must already be set. With ``frames`` (and a ``camera`` with
    ``render_rgb()``) RGB frames are appended every ``frame_every`` control steps.

    ``guard``: a :class:`~skilladapt.safety.CommandGuard` without ``emit`` (e.g. :func:`sim_guard`): every
    command then passes its validation, step, jump and workspace limits before ``servo_eef``; a rejected
    command is never sent and ends the run (``info["rejected"]``). ``start_pose``: where the arm stands
    before the replay (default ``poses[0]``); with a guard, ``poses[0]`` is then reached by a planned,
    speed- and acceleration-limited transition (e.g. from the skill's start pose to the adapted
    one), planned within ``transition_margin`` of the guard's speed and acceleration limits (the arm
    tracks it with a little overshoot) and streamed through the guard. ``log``: a dict that receives
    ``"commanded"``, ``"measured"`` (EEF poses: the true ones, ``true_eef_pose``, where the robot has
    them: the simulator's record of the motion, not the encoders') and ``"times"`` per control step,
    ``"measured_start"`` (the same pose before the first command), and
    ``"transition_steps"`` (how many of them were the transition).
    """
    world = robot.world
    poses = np.asarray(poses, float)
    if start_pose is not None and guard is None:
        raise InvalidInputError("start_pose needs a guard: the move to poses[0] is the guard's planned transition")
    if guard is not None and getattr(guard, "emit", None) is not None:
        raise InvalidInputError("replay_on_robot sends every command itself; give it a CommandGuard without emit=")
    plan_path = poses
    lim = None
    if start_pose is not None:
        # plan inside the limits by ``transition_margin``: the tracked motion may overshoot the plan a little
        lim = guard.limits  # type: ignore[union-attr]
        lim = replace(
            lim,
            max_linear_speed=lim.max_linear_speed * transition_margin,
            max_angular_speed=lim.max_angular_speed * transition_margin,
            max_linear_accel=lim.max_linear_accel * transition_margin,
            max_angular_accel=lim.max_angular_accel * transition_margin,
        )
        lead = plan_transition(np.asarray(start_pose, float), poses[0], lim)
        plan_path = np.concatenate([lead, poses[1:]])
    q0, feasible = plan_start_posture(robot, plan_path)
    getattr(robot, "place_joints", world.set_arm_qpos)(q0)  # q0: the controller's joint coordinates (its IK)
    mon = task.monitor(world.model)
    rec = log if log is not None else {}
    for k in ("commanded", "measured", "times"):
        rec.setdefault(k, [])
    rec["transition_steps"] = 0
    true_pose = getattr(robot, "true_eef_pose", robot.eef_pose)
    rec["measured_start"] = true_pose()

    def send(T: F64) -> None:
        cmd = np.asarray(guard.filter(T).T_out) if guard is not None else T
        robot.servo_eef(cmd)
        mon.update(world.data)
        rec["commanded"].append(cmd)
        rec["measured"].append(true_pose())
        rec["times"].append(robot.now())
        if frames is not None and camera is not None and len(rec["commanded"]) % frame_every == 0:
            frames.append(camera.render_rgb())

    try:
        if guard is not None:
            guard.start(robot.eef_pose())
            if start_pose is not None:
                # set by guard.start just above
                transition = plan_transition(cast(F64, guard.last_emitted), poses[0], lim)[1:]
                for T in transition:
                    send(T)
                rec["transition_steps"] = len(transition)
        for T in poses[1:]:
            send(T)
        if frames is not None and camera is not None:
            frames.append(camera.render_rgb())
    except UnsafeCommandError as exc:
        return TaskResult(False, {"rejected": 1.0, "planned": float(feasible), "error": str(exc)[:160]})  # type: ignore[dict-item]
    except SkillAdaptError as exc:
        return TaskResult(False, {"unreachable": 1.0, "planned": float(feasible), "error": str(exc)[:160]})  # type: ignore[dict-item]
    res = mon.result(world.data)
    res.info["planned"] = float(feasible)
    return res


# --------------------------------------------------------------------------------------------
# the examples' plumbing (examples/<task>.py): arguments, the scene, replays and GIFs. The adapter
# calls are the examples' own, in their bodies.
# --------------------------------------------------------------------------------------------

#: what ``--aligner`` offers: the learned method, the simulator's ground truth, no adaptation (C = I)
EXAMPLE_ALIGNERS = ("learned", "oracle", "none")
#: the deployment grasp is drawn within this fraction of the preset's collection ranges (along the
#: handle, about the closing axis), so the learned models are asked only what they were trained on
EXAMPLE_RANGE_FRACTION = 0.8


def example_parser(task_name: str, description: str | None = None) -> Any:
    """The examples' command line: ``--aligner learned|oracle|none`` and the plumbing options."""
    import argparse

    from skilladapt.sim.learning import DEFAULT_ROOT

    first = (description or "").strip().splitlines()
    ap = argparse.ArgumentParser(
        description=first[0] if first else f"the {task_name} skill under a new grasp, adapted",
        epilog="learned: the method (trains its models on first use, cached under --artifacts); oracle: the "
        "simulator's exact corrective transform (the ceiling); none: no adaptation (C = I)",
    )
    ap.add_argument(
        "--aligner",
        choices=EXAMPLE_ALIGNERS,
        default="learned",
        help="what aligns the grasps (default: learned; choices: %(choices)s)",
    )
    ap.add_argument(
        "--modality", choices=("rgb", "depth", "rgbd"), default="rgbd", help="camera streams (default: rgbd)"
    )
    ap.add_argument(
        "--preset",
        choices=("default", "tiny", "wide"),
        default="default",
        help="the learned models' preset (default: default; tiny: a quick smoke run, not accurate)",
    )
    ap.add_argument("--artifacts", type=Path, default=DEFAULT_ROOT, help="cache of datasets and models")
    ap.add_argument("--seed", type=int, default=0, help="fixture pose and deployment grasp")
    ap.add_argument("--out", type=Path, default=Path("out"), help="where the GIFs go (default: out)")
    ap.add_argument("--no-gif", action="store_true", help="do not render GIFs (faster)")
    return ap


def learned_models(object_name: str, args: Any) -> Path:
    """The learned models of ``object_name`` for ``args.modality`` / ``args.preset``: from the cache
    under ``args.artifacts``, trained there first when missing (saying how long that takes)."""
    from skilladapt.sim.learning import ModelPaths, ensure_models, models_ready

    paths = ModelPaths(Path(args.artifacts), object_name, args.modality, args.preset)
    if not models_ready(paths):
        print(
            f"no trained {args.modality} models of the {object_name} (preset {args.preset!r}) under "
            f"{args.artifacts}: training them now, once. Measured for the hammer (RGB-D, default preset) on a "
            "2-core CPU: about 14 min per object, plus about 7 min once for the empty-gripper collection and "
            "the EEF segmenter (docs/results/honest_rig.md); --preset tiny takes a few minutes. "
            "--aligner oracle needs no models.",
            flush=True,
        )
    return ensure_models(object_name, args.modality, preset=args.preset, root=Path(args.artifacts))


def _task_view(world: Any, T_world_fixture: F64, size: tuple[int, int] = (240, 320)) -> Any:
    """A free camera on the fixture, for the GIFs only (the method sees the fixed camera)."""
    renderer = world.renderer(*size)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = T_world_fixture[:3, 3] + np.array([0.0, 0.0, 0.12])
    cam.distance, cam.azimuth, cam.elevation = 0.9, 120.0, -25.0

    class View:
        def render_rgb(self) -> np.ndarray:
            renderer.update_scene(world.data, camera=cam)
            return renderer.render().copy()

    return View()


class ExampleScene:
    """One task on the simulated Sawyer, set up as the examples use it.

    The scene is the training rig (the default camera, which the learned models were collected
    with) under a deployment lighting; ``S`` is the task's skill grasp (the object's reference grasp),
    ``D`` a deployment grasp within :data:`EXAMPLE_RANGE_FRACTION` of the preset's ranges with which
    the task is physically possible; ``demo`` the task's scripted demonstration, recorded under ``S``.
    :meth:`hold` puts a grasp in the gripper, :meth:`replay` runs EEF poses and judges the task.
    """

    def __init__(self, task_name: str, args: Any) -> None:
        from skilladapt.learning.pipeline import preset
        from skilladapt.sim.camera import SimCamera, stream_seed
        from skilladapt.sim.grasp import GraspSampler
        from skilladapt.sim.robot import SimRobot
        from skilladapt.sim.scene import SceneConfig, build_world, deployment_scene
        from skilladapt.sim.skills_scripted import record_demo
        from skilladapt.sim.tasks import get_task

        self.task = get_task(task_name)
        self.object = self.task.object_name
        self.out = Path(args.out)
        self.gif = not args.no_gif
        self.outcomes: dict[str, bool] = {}
        rng = np.random.default_rng(args.seed)
        self.T_fix = self.task.sample_fixture_pose(rng)
        scene = deployment_scene(SceneConfig(control_dt=self.task.dt), args.seed)
        self.S = np.asarray(self.task.skill_grasp, float)
        self.world = build_world(scene, self.task.obj, self.task, task_layout=self.T_fix, T_eef_obj=self.S)
        self.robot = SimRobot(self.world, noise_seed=stream_seed("robot", "example", task_name, args.seed))
        self.camera = SimCamera(self.world, args.modality, seed=stream_seed("example", task_name, args.seed))
        self.demo = record_demo(self.task, self.T_fix, self.S)
        r = preset(args.preset).collect.ranges
        sampler = GraspSampler(
            self.world,
            self.S,
            seed=args.seed,
            max_slide_m=EXAMPLE_RANGE_FRACTION * float(r.translation_m[0]),
            max_rot_deg=EXAMPLE_RANGE_FRACTION * float(np.degrees(r.rotation_rad[1])),
        )
        D = sampler.sample()
        for _ in range(50):  # a grasp with which the task is possible at all (as skilladapt task-eval draws them)
            self.world.set_grasp(D)
            if hand_clearance(self.world, self.task, self.demo.eef_poses(self.S @ se3.inverse(D))) >= 0.0:
                break
            D = sampler.sample()
        self.D = D
        self._view = _task_view(self.world, self.T_fix) if self.gif else None

    def hold(self, grasp: F64) -> None:
        """A fresh episode with ``grasp`` in the gripper and the arm at the reference pose."""
        self.world.reset()
        self.task.place_fixture(self.world.model, self.world.data, self.T_fix)
        self.world.set_grasp(grasp)
        self.robot.teleport_eef_to(self.world.T_world_ref)

    def replay(self, label: str, grasp: F64, poses: F64) -> bool:
        """Replay EEF ``poses`` with ``grasp`` held; print and return the task's physical outcome
        (and write ``<out>/<task>_<label>.gif`` unless ``--no-gif``)."""
        self.hold(grasp)
        frames: list[Any] = []
        res = replay_on_robot(
            self.robot, self.task, poses, frames=frames if self.gif else None, camera=self._view, frame_every=4
        )
        self.outcomes[label] = bool(res.success)
        info = ", ".join(f"{k} {v:.1f}" for k, v in res.info.items() if isinstance(v, float))
        print(f"{self.task.name:12s} {label:<22s} {'SUCCESS' if res.success else 'failure'}   ({info})", flush=True)
        if self.gif and frames:
            import imageio.v2 as imageio

            self.out.mkdir(parents=True, exist_ok=True)
            path = self.out / f"{self.task.name}_{label}.gif"
            imageio.mimsave(path, frames, duration=0.08, loop=0)
        return bool(res.success)

    def report(self, C_eef: F64) -> None:
        """Print ``C`` and its error against the simulator's truth ``S · D⁻¹`` (evaluation only)."""
        from skilladapt.geometry.metrics import pose_errors

        truth = self.S @ se3.inverse(self.D)
        e = pose_errors(C_eef, truth)
        print(
            f"{self.task.name:12s} new grasp {1e3 * np.linalg.norm(truth[:3, 3]):.0f} mm / "
            f"{np.degrees(se3.geodesic_angle(truth)):.0f} deg from the skill grasp; C: "
            f"{1e3 * np.linalg.norm(C_eef[:3, 3]):.1f} mm / {np.degrees(se3.geodesic_angle(C_eef)):.1f} deg, "
            f"error vs the truth {e.translation_mm[0]:.2f} mm / {e.angle_deg[0]:.2f} deg (evaluation only)",
            flush=True,
        )

    def close(self) -> None:
        self.world.close()

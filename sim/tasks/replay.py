"""Replaying EEF paths on the simulated Sawyer (used by the evaluation and the examples).

The Sawyer is redundant (7 joints): which IK branch the arm starts on decides whether a whole path
can be tracked (a horizontal gripper near the table, a gripper tilted by a deployment grasp).
:func:`plan_start_posture` picks the start posture: IK of the first pose from several seeds, then
warm-started IK along the whole path (every ``check_every``-th pose), rejecting branches that lose
track, move a joint faster than the robot can, or put the arm into the table or a fixture. The replay
(:func:`replay_on_robot`) then starts there and streams every pose with ``SimRobot.servo_eef``.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray
from skilladapt.sim.tasks.base import Task, TaskResult

from skilladapt.errors import SkillAdaptError

F64 = NDArray[np.float64]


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


def plan_start_posture(robot: Any, poses: F64, *, check_every: int = 4, n_seeds: int = 8,
                       seed: int = 0) -> tuple[F64, bool]:
    """A start posture from which the whole path ``poses`` tracks; ``(q, feasible)``."""
    world, ik = robot.world, robot.ik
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
            if not r.success or np.abs(r.q - q).max() > max_step or (i % (4 * check_every) == 0 and
                                                                       _robot_collides(world, r.q)):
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


def replay_on_robot(robot: Any, task: Task, poses: F64, *, frames: list[np.ndarray] | None = None,
                    camera: Any = None, frame_every: int = 5) -> TaskResult:
    """Start at a planned posture for ``poses[0]``, stream ``poses[1:]`` with ``servo_eef`` and judge the task.

    The world's fixture pose and grasp must already be set. With ``frames`` (and a ``camera`` with
    ``render_rgb()``) RGB frames are appended every ``frame_every`` control steps."""
    world = robot.world
    q0, feasible = plan_start_posture(robot, poses)
    world.set_arm_qpos(q0)
    mon = task.monitor(world.model)
    try:
        for i, T in enumerate(poses[1:], start=1):
            robot.servo_eef(T)
            mon.update(world.data)
            if frames is not None and camera is not None and (i % frame_every == 0 or i == len(poses) - 1):
                frames.append(camera.render_rgb())
    except SkillAdaptError as exc:
        return TaskResult(False, {"unreachable": 1.0, "planned": float(feasible), "error": str(exc)[:160]})  # type: ignore[dict-item]
    res = mon.result(world.data)
    res.info["planned"] = float(feasible)
    return res


def run_example(task_name: str, *, seed: int = 0, out_dir: str = "out", gif: bool = True) -> dict[str, bool]:
    """The examples' script: replay a task's scripted skill on the Sawyer three ways and save GIFs.

    1. under the skill grasp S (succeeds); 2. under a sampled new grasp D without adaptation (usually
    fails); 3. under D with the skill adapted through :class:`skilladapt.adapter.GraspAdapter`, whose
    aligner is the sim's :class:`~skilladapt.sim.oracle.OracleAligner` (the exact corrective transform).
    Each run's external-camera view is written to ``<out_dir>/<task>_<run>.gif``; returns the outcomes.
    """
    from pathlib import Path

    import imageio.v2 as imageio
    from skilladapt.sim.camera import SimCamera
    from skilladapt.sim.grasp import GraspSampler
    from skilladapt.sim.oracle import OracleAligner
    from skilladapt.sim.robot import SimRobot
    from skilladapt.sim.scene import CameraConfig, SceneConfig, build_world
    from skilladapt.sim.skills_scripted import record_demo
    from skilladapt.sim.tasks import get_task

    from skilladapt import se3
    from skilladapt.adapter import GraspAdapter

    task = get_task(task_name)
    rng = np.random.default_rng(seed)
    T_fix = task.sample_fixture_pose(rng)
    fx, fy, fz = T_fix[:3, 3]
    cam = CameraConfig(pos=(fx + 0.05, fy - 0.75, fz + 0.38), lookat=(fx - 0.02, fy, fz + 0.12), fovy=45.0,
                       resolution=(240, 320))
    world = build_world(SceneConfig(camera=cam, control_dt=task.dt), task.obj, task, task_layout=T_fix,
                        T_eef_obj=task.skill_grasp)
    robot = SimRobot(world)
    camera = SimCamera(world, "rgb")
    S = task.skill_grasp
    demo = record_demo(task, T_fix, S)
    D = GraspSampler(world, S, seed=seed, max_slide_m=0.10, max_rot_deg=90.0).sample()
    adapter = GraspAdapter({task.object_name: OracleAligner(world, R_eef_obj=se3.identity())})
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    outcomes: dict[str, bool] = {}

    def replay(label: str, grasp: F64, poses: F64) -> None:
        world.reset()
        task.place_fixture(world.model, world.data, T_fix)
        world.set_grasp(grasp)
        frames: list[np.ndarray] = []
        res = replay_on_robot(robot, task, poses, frames=frames if gif else None, camera=camera, frame_every=4)
        outcomes[label] = bool(res.success)
        info = ", ".join(f"{k} {v:.1f}" for k, v in res.info.items() if isinstance(v, float))
        print(f"{task.name:12s} {label:<22s} {'SUCCESS' if res.success else 'failure'}   ({info})")
        if gif and frames:
            imageio.mimsave(out / f"{task.name}_{label}.gif", frames, duration=0.08, loop=0)

    # 1. the skill grasp: record the skill grasp's alignment, replay the demonstration
    world.set_grasp(S)
    adapter.record_skill_grasp(task.name, task.object_name, robot, camera)
    replay("skill_grasp", S, demo.eef_poses())
    # 2. a new grasp, no adaptation
    replay("new_grasp_no_adapt", D, demo.eef_poses())
    # 3. the new grasp aligned, the skill adapted (the approach poses by C, the DOME skill by the adapter)
    world.set_grasp(D)
    adapter.deploy(task.object_name, robot, camera)
    C = adapter.correction(task.name).C_eef
    if demo.kind == "pose":
        adapted = adapter.adapt(task.name, demo.trajectory).world_poses()  # type: ignore[union-attr]
    else:
        dome = adapter.adapt(task.name, demo.dome)
        adapted = np.concatenate([demo.approach.world_poses() @ C, dome.world_poses()[1:]])  # type: ignore[union-attr]
    replay("new_grasp_adapted", D, adapted)
    world.close()
    return outcomes


def example_main(task_name: str) -> int:
    """``python examples/<task>.py [--seed N] [--out DIR] [--no-gif]``."""
    import argparse
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    ap = argparse.ArgumentParser(description=f"replay the {task_name} skill under the skill grasp, a new grasp, "
                                             "and the new grasp with adaptation")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="out")
    ap.add_argument("--no-gif", action="store_true")
    a = ap.parse_args()
    run_example(task_name, seed=a.seed, out_dir=a.out, gif=not a.no_gif)
    return 0

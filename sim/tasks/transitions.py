"""The first-command transition on each sim task, under the largest sampled grasp change (issue 7).

Per task: the deployment grasps of ``evaluate`` (seeds ``0..N-1``, the same fixture poses and grasps) are
sampled and the one whose adapted start pose ``T₀ · C`` lies farthest from the skill's start pose ``T₀`` is
kept (largest translation + 0.1 m/rad × rotation), among those where the hand and the tool are clear of
the fixtures at ``T₀`` (a large grasp change can put the tool into the fixture there: the arm could not
stand at ``T₀``). The Sawyer, holding that grasp, stands at ``T₀`` (what the unadapted skill would start
from); a :class:`~skilladapt.safety.CommandGuard` at the robot's
``control_dt`` with the sim's workspace box (:func:`~skilladapt.sim.tasks.replay.sim_guard`) starts from
the measured pose and reaches ``T₀ · C`` by its planned, speed- and acceleration-limited transition; the
adapted skill then runs to the end and the task is judged. The table gives the peak EEF speed and
acceleration *measured* in the simulation (:func:`skilladapt.safety.measure_profile` on the measured EEF
poses of the transition), against the configured limits::

    python -m skilladapt.sim.tasks.transitions --seeds 20 --out out/transitions.json
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from skilladapt.errors import InvalidInputError
from skilladapt.geometry.correction import corrective_from_grasps
from skilladapt.safety import measure_profile, pose_distance
from skilladapt.sim.skills_scripted import record_demo
from skilladapt.sim.tasks import TASKS, get_task
from skilladapt.sim.tasks.base import Task
from skilladapt.sim.tasks.evaluate import RobotRunner, sample_deployment_grasp
from skilladapt.sim.tasks.replay import replay_on_robot, sim_guard


def largest_change(task: Task, runner: RobotRunner, seeds: Sequence[int]) -> dict[str, Any]:
    """The seed whose adapted start pose is farthest from the skill's: fixture pose, grasp, C, distance."""
    best: dict[str, Any] | None = None
    S = task.skill_grasp
    for seed in seeds:
        T_fix = task.sample_fixture_pose(np.random.default_rng(seed))
        D, _ = sample_deployment_grasp(runner, task, T_fix, seed)
        C = corrective_from_grasps(S, D)
        T0 = record_demo(task, T_fix, S).eef_poses()[0]
        dp, dth = pose_distance(T0, T0 @ C)
        score = dp + 0.1 * dth
        if best is not None and score <= best["score"]:
            continue
        if runner.hand_clearance(T_fix, D, T0[None], with_tool=True) < 0.005:
            continue
        if best is None or score > best["score"]:
            best = {"seed": int(seed), "T_fix": T_fix, "D": D, "C": C, "dp": dp, "dth": dth, "score": score}
    if best is None:
        raise InvalidInputError(f"task {task.name}: no sampled grasp leaves the skill's start pose free")
    return best


def measure_task(task: Task, seeds: Sequence[int]) -> dict[str, Any]:
    """Run the transition + adapted skill for the task's largest grasp change; the measured profile."""
    runner = RobotRunner(task)
    try:
        b = largest_change(task, runner, seeds)
        demo = record_demo(task, b["T_fix"], task.skill_grasp)
        T0 = demo.eef_poses()[0]
        w = runner.world
        w.reset()
        task.place_fixture(w.model, w.data, b["T_fix"])
        w.set_grasp(b["D"])
        guard = sim_guard(runner.robot)
        log: dict[str, list[Any]] = {}
        res = replay_on_robot(runner.robot, task, demo.eef_poses(b["C"]), guard=guard, start_pose=T0, log=log)
        n = int(log["transition_steps"])  # type: ignore[call-overload]
        measured = np.asarray(log["measured"][: n + 1])  # the transition, and the first cycle of the skill
        start = np.asarray(log["measured_start"])  # the true start (T0 plus the arm's calibration error)
        prof = measure_profile(np.concatenate([start[None], measured]), runner.robot.control_dt)
        lim = guard.limits
        return {
            "task": task.name,
            "seed": b["seed"],
            "start_shift_mm": 1e3 * b["dp"],
            "start_shift_deg": float(np.degrees(b["dth"])),
            "transition_s": n * runner.robot.control_dt,
            **prof,
            "limits": {
                "linear_speed": lim.max_linear_speed,
                "angular_speed": lim.max_angular_speed,
                "linear_accel": lim.max_linear_accel,
                "angular_accel": lim.max_angular_accel,
            },
            "within_limits": bool(
                prof["peak_linear_speed"] <= lim.max_linear_speed
                and prof["peak_angular_speed"] <= lim.max_angular_speed
                and prof["peak_linear_accel"] <= lim.max_linear_accel
                and prof["peak_angular_accel"] <= lim.max_angular_accel
            ),
            "guard": {"ok": guard.stats.ok, "clamped": guard.stats.clamped, "rejected": guard.stats.rejected},
            "task_success": bool(res.success),
        }
    finally:
        runner.close()


def format_table(rows: list[dict[str, Any]]) -> str:
    lim = rows[0]["limits"] if rows else {}
    head = (
        f"first-command transition to the adapted start pose (largest sampled grasp change), measured EEF; "
        f"limits {lim.get('linear_speed', 0):g} m/s, {lim.get('angular_speed', 0):g} rad/s, "
        f"{lim.get('linear_accel', 0):g} m/s², {lim.get('angular_accel', 0):g} rad/s²"
    )
    lines = [
        head,
        f"{'task':<12} {'seed':>4} {'shift mm':>8} {'shift °':>7} {'dur s':>5} {'v m/s':>6} {'w rad/s':>7} "
        f"{'a m/s²':>7} {'α rad/s²':>8} {'in lim':>6} {'clamp':>5} {'task':>5}",
    ]
    for r in rows:
        lines.append(
            f"{r['task']:<12} {r['seed']:>4} {r['start_shift_mm']:>8.1f} {r['start_shift_deg']:>7.1f} "
            f"{r['transition_s']:>5.2f} {r['peak_linear_speed']:>6.3f} {r['peak_angular_speed']:>7.3f} "
            f"{r['peak_linear_accel']:>7.3f} {r['peak_angular_accel']:>8.3f} "
            f"{'yes' if r['within_limits'] else 'NO':>6} {r['guard']['clamped']:>5d} "
            f"{'ok' if r['task_success'] else 'fail':>5}"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m skilladapt.sim.tasks.transitions", description=__doc__.split("\n")[0])
    ap.add_argument("--tasks", nargs="*", default=list(TASKS), help=f"subset of {', '.join(TASKS)}")
    ap.add_argument("--seeds", type=int, default=20, help="deployment grasps searched per task (seeds 0..N-1)")
    ap.add_argument("--out", type=Path, default=Path("out/transitions.json"))
    args = ap.parse_args(argv)
    t0 = time.time()
    rows = [measure_task(get_task(n), range(args.seeds)) for n in args.tasks]
    print(format_table(rows))
    print(f"({time.time() - t0:.0f} s)")
    from skilladapt.io import atomic_write_json

    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.out, {"seeds": args.seeds, "rows": rows})
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

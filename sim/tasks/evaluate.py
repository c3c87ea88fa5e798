"""Task success under the skill grasp, under new grasps without adaptation, and with the exact correction.

For every task and seed: sample a fixture pose (``task.sample_fixture_pose``), record the scripted
demonstration under the task's skill grasp S (:mod:`skilladapt.sim.skills_scripted`), sample a new
grasp D with the sim core's :class:`~skilladapt.sim.grasp.GraspSampler` (up to 10 cm along the handle
and 90° about the closing axis E y, valid grasps only), and replay

* ``skill``    — under S (must always succeed);
* ``no_adapt`` — the same EEF commands under D (should usually fail);
* ``oracle``   — under D, the skill adapted with the exact ``C = S · D⁻¹`` (``adapt(skill, C)``).

Deployment grasps that make the task physically impossible are redrawn: with the tool on the task's
path, the hand itself (gripper, fingers and the last link, all rigid with E) would have to pass
through a fixture — e.g. a glass held low on its stem with the gripper tilted upwards puts the palm
below the glass's foot. No arm posture and no correction can help there (the paper's deployment
grasps are ones a person chooses to do the task with). :func:`sample_deployment_grasp` applies the
test (:func:`~skilladapt.sim.tasks.replay.hand_clearance` ≥ :data:`MIN_HAND_CLEARANCE_M` along the
oracle path); the number of redrawn grasps is recorded per trial (``grasps_redrawn``).

``--world robot`` (default) runs the Sawyer scene (:func:`skilladapt.sim.scene.build_world`,
:class:`~skilladapt.sim.robot.SimRobot`: the arm starts at a planned IK posture for the first pose,
:func:`~skilladapt.sim.tasks.replay.replay_on_robot`, then ``servo_eef`` every control step);
``--world mocap`` the arm-less :class:`~skilladapt.sim.tasks.testworld.MocapWorld`.
Prints a table and writes JSON::

    python -m skilladapt.sim.tasks.evaluate --seeds 20 --out out/task_success.json
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from skilladapt.geometry import se3
from skilladapt.geometry.correction import corrective_from_grasps
from skilladapt.sim.skills_scripted import record_demo
from skilladapt.sim.tasks import TASKS, get_task
from skilladapt.sim.tasks.base import Task, TaskResult
from skilladapt.sim.tasks.replay import replay_on_robot

CONDITIONS = ("skill", "no_adapt", "oracle")
#: the hand must clear the fixtures by this much (m) along the oracle path for a deployment grasp to count
MIN_HAND_CLEARANCE_M = 0.0


class RobotRunner:
    """Replays EEF paths on the simulated Sawyer (one compiled world per task)."""

    def __init__(self, task: Task) -> None:
        from skilladapt.sim.robot import SimRobot
        from skilladapt.sim.scene import SceneConfig, build_world

        self.task = task
        self.world = build_world(
            SceneConfig(control_dt=task.dt),
            task.obj,
            task,
            task_layout=task.nominal_T_world_fixture,
            T_eef_obj=task.skill_grasp,
        )
        self.robot = SimRobot(self.world)

    def sampler(self, seed: int) -> Any:
        from skilladapt.sim.grasp import GraspSampler

        return GraspSampler(self.world, self.task.skill_grasp, seed=seed, max_slide_m=0.10, max_rot_deg=90.0)

    def hand_clearance(
        self, T_world_fixture: np.ndarray, grasp: np.ndarray, eef_poses: np.ndarray, with_tool: bool = False
    ) -> float:
        """:func:`~skilladapt.sim.tasks.replay.hand_clearance` of the path under ``grasp`` (m)."""
        from skilladapt.sim.tasks.replay import hand_clearance

        w = self.world
        self.task.place_fixture(w.model, w.data, T_world_fixture)
        w.set_grasp(grasp)
        return hand_clearance(w, self.task, eef_poses, with_tool=with_tool)

    def run(self, T_world_fixture: np.ndarray, grasp: np.ndarray, eef_poses: np.ndarray) -> TaskResult:
        """One replay. The arm's errors (encoders, arrivals, slip) are seeded from the run's own inputs,
        so a run's outcome never depends on the runs before it on this robot."""
        import hashlib

        w, task = self.world, self.task
        w.reset()
        digest = hashlib.blake2b(digest_size=8)
        for a in (T_world_fixture, grasp, eef_poses):
            digest.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
        self.robot.reseed([0xE7A1, int.from_bytes(digest.digest(), "little")])
        task.place_fixture(w.model, w.data, T_world_fixture)
        w.set_grasp(grasp)
        return replay_on_robot(self.robot, task, eef_poses)

    def close(self) -> None:
        self.world.close()


class MocapRunner:
    """Replays EEF paths in the arm-less mocap world (grasps still sampled against the real gripper)."""

    def __init__(self, task: Task) -> None:
        from skilladapt.sim.tasks.testworld import MocapWorld

        self.task = task
        self.world = MocapWorld(task, camera=False)
        self._grasp_world: Any = None

    def sampler(self, seed: int) -> Any:
        from skilladapt.sim.grasp import GraspSampler
        from skilladapt.sim.scene import build_world

        if self._grasp_world is None:
            self._grasp_world = build_world(obj=self.task.obj, T_eef_obj=self.task.skill_grasp)
        return GraspSampler(self._grasp_world, self.task.skill_grasp, seed=seed, max_slide_m=0.10, max_rot_deg=90.0)

    def hand_clearance(
        self, T_world_fixture: np.ndarray, grasp: np.ndarray, eef_poses: np.ndarray, with_tool: bool = False
    ) -> float:
        return float("inf")  # the mocap hand is a proxy: the robot world decides which grasps are possible

    def run(self, T_world_fixture: np.ndarray, grasp: np.ndarray, eef_poses: np.ndarray) -> TaskResult:
        self.world.place_fixture(T_world_fixture)
        self.world.set_grasp(grasp)
        return self.world.run(eef_poses)

    def close(self) -> None:
        self.world.close()


def sample_deployment_grasp(
    runner: Any, task: Task, T_world_fixture: np.ndarray, seed: int, *, max_draws: int = 50
) -> tuple[np.ndarray, int]:
    """A deployment grasp D (``runner.sampler(seed)``) with which the task is physically possible: the
    hand clears the fixtures along the oracle path. Returns ``(D, redrawn)``; after ``max_draws`` the
    last draw is kept."""
    sampler = runner.sampler(seed)
    S = task.skill_grasp
    demo = record_demo(task, T_world_fixture, S)
    D = sampler.sample()
    for k in range(max_draws):
        if (
            runner.hand_clearance(T_world_fixture, D, demo.eef_poses(corrective_from_grasps(S, D)))
            >= MIN_HAND_CLEARANCE_M
        ):
            return D, k
        D = sampler.sample()
    return D, max_draws


def evaluate_task(task: Task, seeds: Sequence[int], world: str = "robot") -> list[dict[str, Any]]:
    """One record per seed: fixture pose, grasps and the three outcomes."""
    runner = RobotRunner(task) if world == "robot" else MocapRunner(task)
    records = []
    try:
        for seed in seeds:
            rng = np.random.default_rng(seed)
            T_fix = task.sample_fixture_pose(rng)
            S = task.skill_grasp
            D, redrawn = sample_deployment_grasp(runner, task, T_fix, seed)
            demo = record_demo(task, T_fix, S)
            C = corrective_from_grasps(S, D)
            rec: dict[str, Any] = {
                "seed": int(seed),
                "grasps_redrawn": int(redrawn),
                "grasp_change_mm": float(1e3 * np.linalg.norm(C[:3, 3])),
                "grasp_change_deg": float(np.degrees(se3.geodesic_angle(C))),
            }
            for cond, grasp, poses in (
                ("skill", S, demo.eef_poses()),
                ("no_adapt", D, demo.eef_poses()),
                ("oracle", D, demo.eef_poses(C)),
            ):
                r = runner.run(T_fix, grasp, poses)
                rec[cond] = bool(r.success)
                rec[cond + "_info"] = {
                    k: (float(v) if isinstance(v, int | float | np.floating) else v) for k, v in r.info.items()
                }
            records.append(rec)
    finally:
        runner.close()
    return records


def summarise(results: dict[str, list[dict[str, Any]]]) -> dict[str, dict[str, float]]:
    return {
        name: {c: float(np.mean([r[c] for r in recs])) for c in CONDITIONS}
        | {"n": float(len(recs)), "redrawn": float(sum(r.get("grasps_redrawn", 0) for r in recs))}
        for name, recs in results.items()
    }


def format_table(summary: dict[str, dict[str, float]], world: str) -> str:
    lines = [
        f"task success rate ({world} world), n trials per task",
        f"{'task':<12} {'n':>3} {'skill grasp':>12} {'new grasp, no adapt':>20} {'new grasp, oracle C':>20} "
        f"{'redrawn':>8}",
    ]
    for name, s in summary.items():
        lines.append(
            f"{name:<12} {int(s['n']):>3} {100 * s['skill']:>11.0f}% {100 * s['no_adapt']:>19.0f}% "
            f"{100 * s['oracle']:>19.0f}% {int(s.get('redrawn', 0)):>8d}"
        )
    lines.append("redrawn: deployment grasps drawn again because the hand itself would pass through a fixture")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    from skilladapt.cli import HelpFormatter

    ap = argparse.ArgumentParser(
        prog="skilladapt task-eval", description=__doc__.split("\n")[0], formatter_class=HelpFormatter
    )
    ap.add_argument("--tasks", nargs="*", default=list(TASKS), help=f"subset of {', '.join(TASKS)}")
    ap.add_argument("--seeds", type=int, default=20, help="trials per task (seeds 0..N-1)")
    ap.add_argument(
        "--world",
        choices=("robot", "mocap"),
        default="robot",
        help="robot: the Sawyer's joints; mocap: a kinematic stand-in for the EEF (default robot)",
    )
    ap.add_argument("--out", type=Path, default=Path("out/task_success.json"), help="results file (JSON)")
    args = ap.parse_args(argv)
    tasks = [get_task(n) for n in args.tasks]
    results: dict[str, list[dict[str, Any]]] = {}
    t0 = time.time()
    for task in tasks:
        t = time.time()
        results[task.name] = evaluate_task(task, range(args.seeds), args.world)
        s = summarise({task.name: results[task.name]})[task.name]
        print(
            f"{task.name:<12} skill {s['skill']:.0%}  no_adapt {s['no_adapt']:.0%}  oracle {s['oracle']:.0%}  "
            f"({time.time() - t:.1f} s)",
            file=sys.stderr,
            flush=True,
        )
    summary = summarise(results)
    print(format_table(summary, args.world))
    print(f"({time.time() - t0:.0f} s)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    from skilladapt.io import atomic_write_json

    atomic_write_json(args.out, {"world": args.world, "seeds": args.seeds, "summary": summary, "trials": results})
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

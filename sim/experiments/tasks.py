"""Experiments 2 and 3 — adapting skills to new grasps: peg-in-hole and the everyday DOME-style tasks.

A trial of task ``t`` (paper §V-B, §V-C): a random fixture pose (``task.sample_fixture_pose``); the
task's scripted demonstration recorded under its skill grasp ``S`` (``record_demo``: a pose
trajectory for the pegs, an approach + bottleneck + EEF twists for the DOME tasks); a deployment
grasp ``D`` within ~10 cm / ~90° of ``S`` on the axes the fingers do not constrain
(:class:`~skilladapt.sim.grasp.GraspSampler`, as ``sim/tasks/evaluate.py``), redrawn when the hand
itself would have to pass through a fixture (as ``skilladapt task-eval`` does; the count is
recorded per trial). The method aligns ``S`` (``record_skill_grasp``) and, after the regrasp, ``D``
(``deploy``), at the reference pose in front of the camera; the adapted skill
(``demo.eef_poses(C)``: the approach by ``T · C``, the interaction as the adapted DOME skill) is
replayed on the simulated Sawyer with ``D`` in the gripper and the task's physical success test
decides. The approach may use the fixture pose (DOME servoes to the target with its wrist camera);
the grasp is never given to a method. A failed alignment is a failed trial.

Every method sees the same fixture poses and grasps (they are seeded per trial, not per method).
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np

from skilladapt.geometry import se3
from skilladapt.geometry.metrics import pose_errors
from skilladapt.sim.experiments.common import align_pair, camera_for, deploy_lighting, sample_grasp, trial_scene
from skilladapt.sim.experiments.runner import TrialSpec, worker_cache

PEG_TASKS = ("peg_2mm", "peg_4mm", "peg_8mm", "peg_12mm")
EVERYDAY_TASKS = ("hammer", "screwdriver", "bread", "spoon", "wrench", "glass")
DEPLOY_MAX_SLIDE_M = 0.10
DEPLOY_MAX_ROT_DEG = 90.0
MAX_GRASP_DRAWS = 50


def make_specs(
    experiment: str,
    tasks: list[str],
    methods: list[str],
    labels: dict[str, str],
    *,
    n: int,
    seed: int,
    options: dict[str, Any],
) -> list[TrialSpec]:
    return [
        TrialSpec(experiment, "replay", t, m, labels[m], seed, (k,), dict(options))
        for t in tasks
        for m in methods
        for k in range(n)
    ]


class _Bundle(tuple):
    def close(self) -> None:
        self[0].close()


def _world(task_name: str, scene: Any) -> _Bundle:
    from dataclasses import replace

    from skilladapt.sim.robot import SimRobot
    from skilladapt.sim.scene import build_world
    from skilladapt.sim.tasks import get_task

    task = get_task(task_name)
    world = build_world(
        replace(scene, control_dt=task.dt),
        task.obj,
        task,
        task_layout=task.nominal_T_world_fixture,
        T_eef_obj=task.skill_grasp,
    )
    return _Bundle((world, SimRobot(world)))


def _possible_grasp(world: Any, task: Any, T_fix: Any, S: Any, demo: Any, seed: list[int]) -> tuple[Any, int]:
    """A deployment grasp with which the task is physically possible: the hand clears the fixtures
    along the oracle path (as ``skilladapt task-eval`` draws them,
    :func:`~skilladapt.sim.tasks.evaluate.sample_deployment_grasp`). Returns ``(D, redraws)``; after
    :data:`MAX_GRASP_DRAWS` the last draw is kept."""
    from skilladapt.sim.tasks.evaluate import MIN_HAND_CLEARANCE_M
    from skilladapt.sim.tasks.replay import hand_clearance

    D = S
    for draw in range(MAX_GRASP_DRAWS):
        words = seed if draw == 0 else [*seed, 7_000_001 + draw]
        D = sample_grasp(world, S, words, max_slide_m=DEPLOY_MAX_SLIDE_M, max_rot_deg=DEPLOY_MAX_ROT_DEG)
        world.reset()
        task.place_fixture(world.model, world.data, T_fix)
        world.set_grasp(D)
        if hand_clearance(world, task, demo.eef_poses(S @ se3.inverse(D))) >= MIN_HAND_CLEARANCE_M:
            return D, draw
    return D, MAX_GRASP_DRAWS


def run_trial(spec: TrialSpec) -> dict[str, Any]:
    """One adaptation trial of a peg or everyday task (runs in a worker process)."""
    from skilladapt.sim.skills_scripted import record_demo
    from skilladapt.sim.tasks import get_task
    from skilladapt.sim.tasks.replay import replay_on_robot

    task = get_task(spec.subject)
    scene = trial_scene(spec)
    world, robot = worker_cache().world(("task", spec.subject, scene), lambda: _world(spec.subject, scene))
    (k,) = spec.index
    T_fix = task.sample_fixture_pose(np.random.default_rng(spec.base_seed("fixture", k)))
    S = np.asarray(task.skill_grasp, float)
    demo = record_demo(task, T_fix, S)
    D, redrawn = _possible_grasp(world, task, T_fix, S, demo, spec.base_seed("grasp", k))
    C_true = S @ se3.inverse(D)

    # align the skill grasp, regrasp, align the deployment grasp (in the air, at the reference pose)
    world.reset()
    robot.reseed(spec.base_seed("robot", *spec.index))  # this trial's arm errors, the same for every method
    deploy_lighting(world, spec)
    task.place_fixture(world.model, world.data, T_fix)
    world.set_grasp(S)
    robot.teleport_eef_to(world.T_world_ref)
    camera = camera_for(world, spec.method, spec.rng_seed("camera"))
    rec = align_pair(spec, world, robot, camera, lambda: world.set_grasp(D))
    e = pose_errors(rec["C_est"], C_true)
    rec.update(
        T_world_fixture=T_fix,
        S=S,
        D=D,
        C_true=C_true,
        translation_mm=float(e.translation_mm[0]),
        angle_deg=float(e.angle_deg[0]),
        grasp_change_mm=float(1e3 * np.linalg.norm(C_true[:3, 3])),
        grasp_change_deg=float(np.degrees(se3.geodesic_angle(C_true))),
        grasp_redrawn=redrawn,
    )

    # replay the adapted skill with D in the gripper; the physics decides
    if rec["aligned"]:
        world.reset()
        task.place_fixture(world.model, world.data, T_fix)
        world.set_grasp(D)
        res = replay_on_robot(robot, task, demo.eef_poses(rec["C_est"]))
        rec["success"] = bool(res.success)
        rec["task_info"] = {
            k2: (float(v) if isinstance(v, int | float | np.floating) else str(v)) for k2, v in res.info.items()
        }
    else:
        rec["success"] = False
        rec["task_info"] = {"alignment_failed": 1.0}
    return rec


# --------------------------------------------------------------------------------------------
# summaries
# --------------------------------------------------------------------------------------------


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate."""
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return float(max(0.0, c - h)), float(min(1.0, c + h))


def summarise(records: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, float]]]:
    """``{task: {label: {success_rate, n, successes, failed_alignments, ci_lo, ci_hi, C_mm, C_deg}}}``."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in records:
        groups[(r["subject"], r["label"])].append(r)
    out: dict[str, dict[str, dict[str, float]]] = {}
    for (task, label), recs in sorted(groups.items()):
        n = len(recs)
        k = sum(bool(r["success"]) for r in recs)
        lo, hi = wilson(k, n)
        out.setdefault(task, {})[label] = {
            "success_rate": k / n,
            "n": float(n),
            "successes": float(k),
            "failed_alignments": float(sum(not r["aligned"] for r in recs)),
            "ci_lo": lo,
            "ci_hi": hi,
            "C_err_mm_median": float(np.median([r["translation_mm"] for r in recs])),
            "C_err_deg_median": float(np.median([r["angle_deg"] for r in recs])),
        }
    return out


def ordered_tasks(summary: dict[str, Any], order: tuple[str, ...]) -> list[str]:
    return [t for t in order if t in summary] + [t for t in summary if t not in order]


def average(summary: dict[str, Any], label: str) -> float:
    vals = [v[label]["success_rate"] for v in summary.values() if label in v]
    return float(np.mean(vals)) if vals else float("nan")


def table(summary: dict[str, Any], labels: list[str], experiment: str) -> str:
    order = PEG_TASKS if experiment == "peg" else EVERYDAY_TASKS
    cols = [lab for lab in labels if any(lab in v for v in summary.values())]
    head = "hole tolerance" if experiment == "peg" else "task"
    md = [
        f"\n### {'peg-in-hole' if experiment == 'peg' else 'everyday tasks (DOME-style replay)'}: "
        "success rate (successes/n; failed alignments in brackets)\n",
        f"| {head} | " + " | ".join(cols) + " |",
        "|---|" + "---|" * len(cols),
    ]
    for t in ordered_tasks(summary, order):
        cells = []
        for lab in cols:
            s = summary[t].get(lab)
            if s is None:
                cells.append("—")
                continue
            f = f" [{int(s['failed_alignments'])}]" if s["failed_alignments"] else ""
            cells.append(f"{100 * s['success_rate']:.0f}% ({int(s['successes'])}/{int(s['n'])}){f}")
        name = t.removeprefix("peg_") if experiment == "peg" else t
        md.append(f"| {name} | " + " | ".join(cells) + " |")
    md.append("| **average** | " + " | ".join(f"**{100 * average(summary, lab):.1f}%**" for lab in cols) + " |")
    md.append("\nmedian corrective-transform error (mm / deg)\n")
    md.append(f"| {head} | " + " | ".join(cols) + " |")
    md.append("|---|" + "---|" * len(cols))
    for t in ordered_tasks(summary, order):
        md.append(
            f"| {t} | "
            + " | ".join(
                (
                    f"{summary[t][lab]['C_err_mm_median']:.1f} / {summary[t][lab]['C_err_deg_median']:.1f}"
                    if lab in summary[t]
                    else "—"
                )
                for lab in cols
            )
            + " |"
        )
    return "\n".join(md).strip() + "\n"


def targets(summary: dict[str, Any], experiment: str, labels: list[str]) -> str:
    """The paper's claims, checked against what was measured (``n/a`` where a row was not run)."""
    from skilladapt.sim.experiments.methods import BASELINES

    def lab_of(method: str) -> str | None:
        return next((lab for lab in labels if lab.split("@")[0] == method), None)

    lines = []
    rgb = lab_of("rgb")
    base_labels = [lab for lab in labels if lab.split("@")[0] in BASELINES]
    best_base = max(base_labels, key=lambda lab: average(summary, lab)) if base_labels else None
    if experiment == "peg":
        a = average(summary, rgb) if rgb else float("nan")
        two = summary.get("peg_2mm", {}).get(rgb or "", {}).get("success_rate", float("nan"))
        lines.append(f"- RGB average peg-in-hole success ≥ 95 %: {_fmt(a)}")
        lines.append(f"- RGB at 2 mm ≥ 90 %: {_fmt(two)}")
    else:
        a = average(summary, rgb) if rgb else float("nan")
        lines.append(f"- RGB everyday-task average ≥ 90 %: {_fmt(a)}")
        for t in ("glass", "spoon"):
            row = summary.get(t, {})
            vals = {m: row.get(lab_of(m) or "", {}).get("success_rate") for m in ("rgb", "depth", "rgbd")}
            if all(v is not None for v in vals.values()):
                lines.append(
                    f"- depth-based methods degrade on {t}: rgb {_fmt(vals['rgb'])}, depth "
                    f"{_fmt(vals['depth'])}, rgbd {_fmt(vals['rgbd'])}"
                )
            else:
                lines.append(f"- depth-based methods degrade on {t}: n/a (rgb/depth/rgbd not all run)")
    if best_base is not None and rgb is not None:
        margin = 100 * (average(summary, rgb) - average(summary, best_base))
        lines.append(f"- margin of RGB over the best baseline ({best_base}) ≥ 28.5 points: {margin:+.1f} points")
    elif best_base is not None:
        lines.append(
            f"- margin over the best baseline ({best_base}, {_fmt(average(summary, best_base))}): n/a (rgb not run)"
        )
    return "\n".join(["\ntargets (paper):", *lines]) + "\n"


def _fmt(x: float | None) -> str:
    return "n/a" if x is None or not np.isfinite(x) else f"{100 * x:.1f} %"


def csv_rows(summary: dict[str, Any]) -> list[dict[str, Any]]:
    return [{"task": t, "method": lab, **s} for t, v in summary.items() for lab, s in v.items()]


def plot(summary: dict[str, Any], labels: list[str], experiment: str, path: str) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    order = PEG_TASKS if experiment == "peg" else EVERYDAY_TASKS
    names = ordered_tasks(summary, order)
    cols = [lab for lab in labels if any(lab in v for v in summary.values())]
    fig, ax = plt.subplots(figsize=(max(8.0, 1.2 * len(names) * max(1, len(cols)) / 3), 4.5))
    x = np.arange(len(names) + 1)
    w = 0.8 / max(1, len(cols))
    for c, lab in enumerate(cols):
        vals = [100 * summary[t][lab]["success_rate"] if lab in summary[t] else np.nan for t in names]
        ax.bar(x + (c - (len(cols) - 1) / 2) * w, [*vals, 100 * average(summary, lab)], w, label=lab)
    ax.set_xticks(x, [*(n.removeprefix("peg_") for n in names), "average"])
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(0, 105)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.set_title("peg-in-hole by hole tolerance" if experiment == "peg" else "everyday tasks (DOME-style replay)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path

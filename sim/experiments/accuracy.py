"""Experiment 1 — accuracy of the corrective transform (paper §V-A, appendix II-A).

Per object (hammer, screwdriver, bread, spoon, wrench, glass): ``K`` skill grasps × ``N/K``
deployment grasps (paper: 4 × 5 = 20). Each trial sets the skill grasp ``S`` (sampled around the
reference grasp the learned models are collected with, :func:`skilladapt.sim.learning.reference_grasp`),
aligns it (``record_skill_grasp``), changes to the deployment grasp,
aligns again (``deploy``) and compares ``C`` with the truth. Two protocols:

* ``emulated`` — the paper's: the grasp is not touched; the EEF is displaced by a random ``M``
  (EEF frame) that the aligner does not know about (:class:`~skilladapt.sim.experiments.methods.DisplacedRobot`:
  the kinematics lie by ``M``). The aligner sees the grasp ``M · S``; the true ``C`` is ``M⁻¹``,
  exactly what the paper reads off the forward kinematics. Finger occlusions are the skill grasp's.
* ``regrasp`` — the object is regrasped in the gripper (``world.set_grasp(D)``): the fingers
  occlude it differently (the harder case); the true ``C = S · D⁻¹`` comes from the oracle.

Errors (:mod:`skilladapt.geometry.metrics`): per-DoF mean ± std in mm and degrees (the paper's table; its
"position" and "orientation" columns are the means over the three DoFs), translation norm and
geodesic angle. The glass is symmetric about its stem: the rotation about it cannot be seen, so its
errors are symmetry-aware (:func:`~skilladapt.geometry.metrics.symmetric_pose_errors`, the nearest
symmetric equivalent of the true ``C``); the raw errors are reported beside them.

Sampling (documented choices; the paper gives no ranges for this experiment): ``S`` and the
regrasped ``D`` are valid grasps within ±3 cm slide / ±25° / ±6 mm depth of the reference grasp ``R``
(``GraspSampler(world, R)``),
``M`` is uniform in ±(30, 10, 20) mm and ±(20, 20, 6)° — together inside the learned aligner's
collection range (±6 / 1.5 / 4 cm, ±45 / 45 / 10°, :data:`skilladapt.learning.collect.DEFAULT_RANGES`).
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np

from skilladapt.geometry import se3
from skilladapt.geometry.metrics import DOF_NAMES, PoseErrors, pose_errors, symmetric_pose_errors
from skilladapt.sim.experiments.common import align_pair, camera_for, deploy_lighting, sample_grasp, trial_scene
from skilladapt.sim.experiments.methods import DisplacedRobot
from skilladapt.sim.experiments.runner import TrialSpec, worker_cache
from skilladapt.types import F64

OBJECTS = ("hammer", "screwdriver", "bread", "spoon", "wrench", "glass")
PROTOCOLS = ("emulated", "regrasp")
GRASP_RANGE = {"max_slide_m": 0.03, "max_rot_deg": 25.0, "max_depth_m": 0.006}
M_TRANSLATION_M = (0.03, 0.01, 0.02)
M_ROTATION_RAD = tuple(float(np.radians(a)) for a in (20.0, 20.0, 6.0))


def _limits() -> dict[str, Any]:
    """:data:`GRASP_RANGE` as keyword arguments of the grasp samplers."""
    return dict(GRASP_RANGE)


def sample_near_reference(world: Any, around: F64, seed: int) -> F64:
    """A valid grasp within :data:`GRASP_RANGE` of ``around`` from an integer seed (up to 20 draws,
    ``seed * 1000 + attempt``): the grasps of ``skilladapt align``, the confidence benchmark and
    the camera check (:mod:`skilladapt.sim.confidence`, :mod:`skilladapt.sim.rig_check`)."""
    from skilladapt.errors import InvalidInputError
    from skilladapt.sim.grasp import GraspSampler

    last: Exception | None = None
    for attempt in range(20):
        try:
            return GraspSampler(world, around, seed=seed * 1000 + attempt, **_limits()).sample()
        except InvalidInputError as e:
            last = e
    raise InvalidInputError(f"no valid grasp: {last}")


def make_specs(
    objects: list[str],
    methods: list[str],
    labels: dict[str, str],
    *,
    n: int,
    skill_grasps: int,
    seed: int,
    protocols: list[str],
    options: dict[str, Any],
) -> list[TrialSpec]:
    """``n`` trials per object: skill grasp ``i = k % K``, deployment ``j = k // K`` (so a smaller ``n``
    is a prefix of a larger one and reuses its cached trials)."""
    K = max(1, min(skill_grasps, n))
    specs = []
    for proto in protocols:
        for obj in objects:
            for m in methods:
                for k in range(n):
                    specs.append(TrialSpec("accuracy", proto, obj, m, labels[m], seed, (k % K, k // K), dict(options)))
    return specs


def _world(obj_name: str, scene: Any) -> _Bundle:
    from skilladapt.sim.learning import reference_grasp
    from skilladapt.sim.objects import get_object
    from skilladapt.sim.robot import SimRobot
    from skilladapt.sim.scene import build_world

    world = build_world(scene, obj=get_object(obj_name), T_eef_obj=reference_grasp(obj_name))
    return _Bundle((world, SimRobot(world)))


class _Bundle(tuple):  # (world, robot) that closes the world when evicted from the worker cache
    def close(self) -> None:
        self[0].close()


def sample_grasps(spec: TrialSpec, world: Any) -> tuple[F64, F64, F64]:
    """(skill grasp S, regrasped deployment grasp D, displacement M) of a trial (method-independent)."""

    from skilladapt.sim.learning import reference_grasp

    i, j = spec.index
    R = reference_grasp(spec.subject)
    S = sample_grasp(world, R, spec.base_seed("skill", i), **_limits())
    D = sample_grasp(world, R, spec.base_seed("deploy", i, j), **_limits())
    M = se3.random_uniform_box(np.random.default_rng(spec.base_seed("displace", i, j)), M_TRANSLATION_M, M_ROTATION_RAD)
    return S, D, np.asarray(M, float).reshape(4, 4)


def run_trial(spec: TrialSpec) -> dict[str, Any]:
    """One accuracy trial (runs in a worker process)."""
    scene = trial_scene(spec)
    world, robot = worker_cache().world(("accuracy", spec.subject, scene), lambda: _world(spec.subject, scene))
    S, D, M = sample_grasps(spec, world)
    world.reset()
    robot.reseed(spec.base_seed("robot", *spec.index))  # this trial's arm errors, the same for every method
    deploy_lighting(world, spec)
    world.set_grasp(S)
    robot.teleport_eef_to(world.T_world_ref)
    camera = camera_for(world, spec.method, spec.rng_seed("camera"))
    if spec.protocol == "emulated":
        bot = DisplacedRobot(robot)

        def to_deployment() -> None:
            bot.M = M

        C_true, D_seen = se3.inverse(M), M @ S
    elif spec.protocol == "regrasp":
        bot = robot

        def to_deployment() -> None:
            world.set_grasp(D)

        C_true, D_seen = S @ se3.inverse(D), D
    else:
        raise ValueError(f"unknown accuracy protocol {spec.protocol!r}")
    rec = align_pair(spec, world, bot, camera, to_deployment)
    rec.update(S=S, D=D_seen, M=M if spec.protocol == "emulated" else None, C_true=C_true)
    e = pose_errors(rec["C_est"], C_true)
    rec.update(translation_mm=float(e.translation_mm[0]), angle_deg=float(e.angle_deg[0]))
    return rec


# --------------------------------------------------------------------------------------------
# summaries
# --------------------------------------------------------------------------------------------


def errors_of(records: list[dict[str, Any]], obj: str, symmetric: bool) -> PoseErrors:
    from skilladapt.sim.objects import get_object

    est = np.array([r["C_est"] for r in records], float)
    true = np.array([r["C_true"] for r in records], float)
    if symmetric:
        axis = get_object(obj).symmetry_axis
        return symmetric_pose_errors(est, true, np.array([r["D"] for r in records], float), axis)
    return pose_errors(est, true)


def has_symmetry(obj: str) -> bool:
    from skilladapt.sim.objects import get_object

    return get_object(obj).symmetry_axis is not None


def summarise(records: list[dict[str, Any]]) -> dict[str, Any]:
    """``{protocol: {object: {label: summary}}}``; symmetric objects get ``<object>`` (symmetry-aware)
    and ``<object>_raw`` rows. Each summary: :meth:`PoseErrors.summary` + ``failed`` alignments."""
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in records:
        groups[(r["protocol"], r["subject"], r["label"])].append(r)
    out: dict[str, Any] = {}
    for (proto, obj, label), recs in sorted(groups.items()):
        rows = {obj: errors_of(recs, obj, symmetric=has_symmetry(obj))}
        if has_symmetry(obj):
            rows[f"{obj}_raw"] = errors_of(recs, obj, symmetric=False)
        for name, err in rows.items():
            s = err.summary()
            s["failed"] = float(sum(not r["aligned"] for r in recs))
            s["symmetry_aware"] = float(name == obj and has_symmetry(obj))
            out.setdefault(proto, {}).setdefault(name, {})[label] = s

    def rank(name: str) -> tuple[int, str]:
        base = name.removesuffix("_raw")
        return (OBJECTS.index(base) if base in OBJECTS else len(OBJECTS), name)

    return {proto: {n: per[n] for n in sorted(per, key=rank)} for proto, per in out.items()}


def average_row(per_object: dict[str, dict[str, Any]], label: str, key: str) -> tuple[float, float]:
    """The paper's "Average": mean over the objects of their means, ± the std across objects."""
    vals = [v[label][key] for name, v in per_object.items() if not name.endswith("_raw") and label in v]
    return (float(np.mean(vals)), float(np.std(vals))) if vals else (float("nan"), float("nan"))


def tables(summary: dict[str, Any], labels: list[str]) -> str:
    """Markdown: per protocol, the paper's table (position mm / orientation deg, mean ± std), the
    frame-free norms, and the per-DoF detail."""
    md: list[str] = []
    for proto, per_object in summary.items():
        cols = [lab for lab in labels if any(lab in v for v in per_object.values())]
        desc = {
            "emulated": "deployment grasp emulated by EEF motion M (paper's FK protocol; true C = M⁻¹)",
            "regrasp": "true regrasp in the gripper (true C = S·D⁻¹ from the oracle)",
        }.get(proto, proto)
        for title, kp, kr, unit in (
            (
                "per-DoF mean abs error (paper's table): position mm | orientation deg",
                "position_mm",
                "orientation_deg",
                "",
            ),
            ("translation norm mm | geodesic angle deg", "translation_norm_mm", "geodesic_deg", ""),
        ):
            md.append(f"\n### accuracy — {proto}: {desc}\n\n{title}{unit}\n")
            md.append("| object | " + " | ".join(cols) + " |")
            md.append("|---|" + "---|" * len(cols))
            for name, v in per_object.items():
                cells = []
                for lab in cols:
                    s = v.get(lab)
                    if s is None:
                        cells.append("—")
                        continue
                    f = f" ({int(s['failed'])} failed)" if s["failed"] else ""
                    cells.append(
                        f"{s[kp + '_mean']:.2f} ± {s[kp + '_std']:.2f} \\| "
                        f"{s[kr + '_mean']:.2f} ± {s[kr + '_std']:.2f}{f}"
                    )
                shown = f"{name} (symmetry-aware)" if v[next(iter(v))].get("symmetry_aware") else name
                md.append(f"| {shown} (n={int(v[next(iter(v))]['n'])}) | " + " | ".join(cells) + " |")
            avg = []
            for lab in cols:
                pm, ps = average_row(per_object, lab, kp + "_mean")
                rm, rs = average_row(per_object, lab, kr + "_mean")
                avg.append(f"**{pm:.2f} ± {ps:.2f} \\| {rm:.2f} ± {rs:.2f}**")
            md.append("| **average** | " + " | ".join(avg) + " |")
        md.append(f"\n{proto}: per-DoF detail (mean ± std; x y z mm, rx ry rz deg)\n")
        md.append("| object | method | " + " | ".join(DOF_NAMES) + " |")
        md.append("|---|---|" + "---|" * len(DOF_NAMES))
        for name, v in per_object.items():
            for lab in cols:
                if lab in v:
                    s = v[lab]
                    md.append(
                        f"| {name} | {lab} | "
                        + " | ".join(f"{s[d + '_mean']:.2f} ± {s[d + '_std']:.2f}" for d in DOF_NAMES)
                        + " |"
                    )
    return "\n".join(md).strip() + "\n"


def csv_rows(summary: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for proto, per_object in summary.items():
        for name, v in per_object.items():
            for lab, s in v.items():
                rows.append({"protocol": proto, "object": name, "method": lab, **s})
    return rows


def plot(summary: dict[str, Any], labels: list[str], path_prefix: str) -> list[str]:
    """One grouped bar chart per protocol (objects × methods; position and orientation; ±std)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for proto, per_object in summary.items():
        names = [n for n in per_object if not n.endswith("_raw")]
        cols = [lab for lab in labels if any(lab in per_object[n] for n in names)]
        fig, axes = plt.subplots(2, 1, figsize=(max(8.0, 1.4 * len(names) * max(1, len(cols)) / 3), 7), sharex=True)
        x = np.arange(len(names) + 1)
        w = 0.8 / max(1, len(cols))
        for ax, key, unit in ((axes[0], "position_mm", "mm"), (axes[1], "orientation_deg", "degrees")):
            for c, lab in enumerate(cols):
                m = [per_object[n][lab][key + "_mean"] if lab in per_object[n] else np.nan for n in names]
                s = [per_object[n][lab][key + "_std"] if lab in per_object[n] else np.nan for n in names]
                am, asd = average_row(per_object, lab, key + "_mean")
                ax.bar(x + (c - (len(cols) - 1) / 2) * w, [*m, am], w, yerr=[*s, asd], capsize=2, label=lab)
            ax.set_ylabel(f"{key.split('_')[0]} error ({unit})")
            ax.grid(axis="y", alpha=0.3)
        axes[1].set_xticks(x, [*names, "average"])
        axes[0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
        axes[0].set_title(f"corrective-transform error — {proto} (mean ± std over trials; per-DoF mean)")
        fig.tight_layout()
        p = f"{path_prefix}_{proto}.png"
        fig.savefig(p, dpi=120)
        plt.close(fig)
        paths.append(p)
    return paths

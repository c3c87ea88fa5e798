"""Self-supervised data collection (paper Algorithm 1, docs/design.md §2).

From the reference pose ``R_world_eef`` the EEF moves by random EEF-frame displacements ``N``; at
``R_world_eef · N`` the camera captures a frame, stored with the label ``N⁻¹`` (the displacement
that aligns the emulated grasp ``N · R_eef_obj`` back to the reference grasp). The same routine,
run once per robot with nothing in the gripper (``kind="eef"``), gives the EEF segmenter's data.

Default ranges (:data:`DEFAULT_RANGES`, EEF frame: x along the handle, y finger closing, z
approach). Deployment grasps differ from each other by up to ~10 cm / ~90° on the axes the fingers
do not constrain (docs/design.md §4); with the reference grasp between them, each is within ±5 cm / ±45°
of it. We sample translation ±6 cm along x (slide along the handle, with a margin), ±4 cm along z
(deeper or shallower in the fingers), ±1.5 cm along y (the fingers centre the object; a little
slack); rotation ±45° about x (roll about the handle) and about y (pivot in the finger plane), ±10°
about z (the pads resist tilting out of their plane). The paper's ±30 cm / ±60° on every axis
spends most samples on grasps that cannot happen and, on our CPU budget, costs accuracy.

A fraction ``fine_fraction`` of the samples is drawn from the fine range (``fine_scale`` × the
full range), so that the fine model ``g`` has a dense subset near the identity without a second
collection (a subset of a uniform box would hold ``fine_scale⁶`` of the data: far too little).

Sample ``i`` draws its displacement from ``np.random.default_rng([seed, i, attempt])``, so a resumed
collection visits the same poses as an uninterrupted one. A redundant arm must also *stand* alike at
each of them, for the paired collections' frames to differ by the object alone: ``move`` has to
reach a pose in a posture that depends on the pose, not on the moves before it (the simulator's
collections solve IK from the reference posture, :func:`skilladapt.sim.robot.reference_posture_move`;
a real arm's ``move_eef_to`` should do the same, or replay the first collection's joints).

Robot time. The dataset's manifest records ``extra["robot_time_s"]``: how far the robot's clock
(:meth:`Robot.now`) advanced during the collection, from the first move to the return to the
reference pose, summed over resumed sessions. On a real arm that is the collection's duration on the
robot; the simulator teleports for speed and advances its clock by the time each move would take at
the arm's joint limits plus a settle time (:meth:`skilladapt.sim.robot.SimRobot.teleport_eef_to`), so
there it is that modelled robot time, not the compute time the collection took.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from skilladapt.errors import InvalidInputError, UnreachablePoseError
from skilladapt.geometry import se3
from skilladapt.learning.dataset import Dataset, DatasetWriter
from skilladapt.learning.ranges import Ranges
from skilladapt.protocols import Camera, Robot
from skilladapt.types import F64

MoveFn = Callable[[F64], None]

DEFAULT_RANGES = Ranges(
    translation_m=(0.06, 0.015, 0.04),
    rotation_rad=(float(np.deg2rad(45.0)), float(np.deg2rad(45.0)), float(np.deg2rad(10.0))),
)
DEFAULT_FINE_SCALE = 0.25
DEFAULT_FINE_FRACTION = 0.35
MAX_ATTEMPTS = 20


def _rig_id(rig: Mapping[str, Any] | None) -> Any:
    """What identifies a rig description (its ``"fingerprint"``, else the whole description)."""
    return None if rig is None else rig.get("fingerprint", dict(rig))


def sample_displacement(
    seed: int, i: int, ranges: Ranges, fine_ranges: Ranges | None, fine_fraction: float, attempt: int = 0
) -> F64:
    """The displacement ``N`` of sample ``i`` (deterministic in ``seed, i, attempt``)."""
    rng = np.random.default_rng([int(seed), int(i), int(attempt)])
    use_fine = fine_ranges is not None and rng.random() < fine_fraction
    r = fine_ranges if (use_fine and fine_ranges is not None) else ranges
    return se3.random_uniform_box(rng, r.translation_m, r.rotation_rad)


def collect(
    robot: Robot,
    camera: Camera,
    root: Path,
    *,
    n_samples: int,
    kind: str = "object",
    object_name: str = "object",
    modality: str = "rgb",
    R_world_eef: F64 | None = None,
    ranges: Ranges = DEFAULT_RANGES,
    fine_scale: float | None = DEFAULT_FINE_SCALE,
    fine_fraction: float = DEFAULT_FINE_FRACTION,
    seed: int = 0,
    chunk_size: int = 256,
    move: MoveFn | None = None,
    resume: bool = True,
    progress: bool = True,
    rig: Mapping[str, Any] | None = None,
) -> Dataset:
    """Run Algorithm 1's collection loop into ``root`` and return the finished dataset.

    ``R_world_eef``: the reference pose (default: where the EEF is now). ``move``: how to send the
    EEF to a pose (default ``robot.move_eef_to``; a simulator may pass a faster kinematic move).
    With ``resume`` an existing partial dataset in ``root`` is continued (its settings must match).
    ``rig``: a JSON-able description of the rig (camera, scene, object), stored in the manifest's
    ``extra["rig"]``; a resume whose rig has another ``"fingerprint"`` is refused.
    A pose the robot refuses (:class:`UnreachablePoseError`) is replaced by a fresh draw. The
    manifest's ``extra["robot_time_s"]`` is the robot time the collection took (module docstring).
    """
    root = Path(root)
    if n_samples < 1:
        raise InvalidInputError(f"n_samples must be >= 1; got {n_samples}")
    if not 0.0 <= fine_fraction <= 1.0:
        raise InvalidInputError(f"fine_fraction must be in [0, 1]; got {fine_fraction}")
    fine_ranges = None if fine_scale is None else ranges.scaled(fine_scale)
    do_move: MoveFn = move if move is not None else (lambda T: robot.move_eef_to(T))

    if (root / "manifest.json").exists():
        if not resume:
            raise InvalidInputError(f"{root} already holds a dataset and resume=False")
        writer = DatasetWriter.open(root)
        m = writer.manifest
        R = m.R_world_eef
        mismatch = [
            name
            for name, ok in (
                ("kind", m.kind == kind),
                ("object", m.object == object_name),
                ("modality", m.modality == modality),
                ("ranges", m.ranges == ranges),
                ("seed", m.seed == seed),
                ("R_world_eef", R_world_eef is None or np.allclose(R, R_world_eef, atol=1e-9)),
                ("resolution", tuple(m.resolution) == tuple(camera.resolution)),
                ("rig", _rig_id(m.extra.get("rig")) == _rig_id(rig)),
            )
            if not ok
        ]
        if mismatch:
            raise InvalidInputError(f"cannot resume {root}: its {', '.join(mismatch)} differ from the ones requested")
        m.target_count = max(m.target_count, n_samples)
    else:
        R = se3.check_rigid(robot.eef_pose() if R_world_eef is None else R_world_eef, "R_world_eef")
        writer = DatasetWriter.create(
            root,
            kind=kind,
            object_name=object_name,
            modality=modality,
            resolution=camera.resolution,
            R_world_eef=R,
            ranges=ranges,
            fine_ranges=fine_ranges,
            seed=seed,
            target_count=n_samples,
            chunk_size=chunk_size,
            extra={"fine_fraction": fine_fraction, "fine_scale": fine_scale, "rig": None if rig is None else dict(rig)},
        )
    fine_fraction = float(writer.manifest.extra.get("fine_fraction", fine_fraction))
    fine_ranges = writer.manifest.fine_ranges

    robot_time_s = float(writer.manifest.extra.get("robot_time_s", 0.0))
    t_start, count0, had_reference = robot.now(), writer.count, writer.has_reference
    if not writer.has_reference:
        do_move(R)
        writer.set_reference(camera.capture(), robot.eef_pose())

    bar = tqdm(total=n_samples, initial=writer.count, desc=f"collect {kind}:{object_name}", disable=not progress)
    skipped = int(writer.manifest.extra.get("skipped", 0))
    try:
        while writer.count < n_samples:
            i = writer.count
            for attempt in range(MAX_ATTEMPTS):
                N = sample_displacement(
                    writer.manifest.seed, i, writer.manifest.ranges, fine_ranges, fine_fraction, attempt
                )
                try:
                    do_move(R @ N)
                    break
                except UnreachablePoseError:
                    skipped += 1
            else:
                raise UnreachablePoseError(f"{MAX_ATTEMPTS} displacements around the reference pose were unreachable")
            frame = camera.capture()
            T_meas = robot.eef_pose()
            # label from the measured pose (forward kinematics), not the command
            writer.append(frame, se3.project_to_se3(se3.inverse(R) @ T_meas), T_meas)
            bar.update(1)
        do_move(R)
    finally:
        bar.close()
        writer.manifest.extra["skipped"] = skipped
        if writer.count > count0 or not had_reference:  # re-opening a finished dataset adds nothing
            writer.manifest.extra["robot_time_s"] = robot_time_s + max(0.0, robot.now() - t_start)
    return writer.finalize()

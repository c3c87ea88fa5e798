"""The simulator as a rig of ``skilladapt collect | train | align | calibrate`` (``--rig skilladapt.sim.rig:make_rig``,
the default when the simulator is installed; the contract: :mod:`skilladapt.commands.rig`, docs/cli.md).

The simulated cell takes over the steps it does its own way: collection and training go through
:mod:`skilladapt.sim.learning`'s caches (content-hashed folders, every step resumable), an alignment
is made under another lighting draw than the collection's, at a random grasp near the reference
grasp (or one given by ``--slide-mm`` / ``--pitch-deg``), and its error against the simulator's
truth is printed beside ``X`` (evaluation only: the aligner receives the Robot / Camera protocols
alone, :mod:`skilladapt.sim.proxies`).

Its own flags: ``--scene`` (a scene file: camera, lighting, backdrop) on every command; on
``align`` also ``--seed``, ``--slide-mm`` and ``--pitch-deg``.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager
from pathlib import Path
from typing import Any, cast

import numpy as np

from skilladapt.commands.rig import Station
from skilladapt.geometry import se3
from skilladapt.types import F64

os.environ.setdefault("MUJOCO_GL", "egl")


def add_arguments(p: Any, command: str) -> None:
    """The sim rig's flags (``p``: an argparse parser or argument group)."""
    p.add_argument(
        "--scene",
        type=Path,
        default=None,
        help="a scene file (.toml / .json: camera pose and intrinsics, lighting, backdrop); default: the default rig",
    )
    if command == "align":
        p.add_argument("--seed", type=int, default=0, help="seed of the random grasp and the camera noise (default 0)")
        p.add_argument("--slide-mm", type=float, default=None, help="grasp: slide along the handle from the reference")
        p.add_argument("--pitch-deg", type=float, default=None, help="grasp: rotation about the closing axis E y")


def make_rig(
    scene: Path | None = None, seed: int | str = 0, slide_mm: float | None = None, pitch_deg: float | None = None
) -> SimRig:
    """The simulated cell under ``scene`` (a scene file; None: the default rig)."""
    return SimRig(
        scene,
        seed=int(seed),
        slide_mm=None if slide_mm is None else float(slide_mm),
        pitch_deg=None if pitch_deg is None else float(pitch_deg),
    )


def sample_align_grasp(world: Any, R_grasp: F64, seed: int, slide_mm: float | None, pitch_deg: float | None) -> F64:
    """The grasp ``skilladapt align`` aligns: a random valid one near the reference (``seed``), or the
    reference slid by ``slide_mm`` along the handle and turned by ``pitch_deg`` about E y."""
    if slide_mm is None and pitch_deg is None:
        from skilladapt.sim.experiments.accuracy import sample_near_reference

        return sample_near_reference(world, R_grasp, seed)
    from skilladapt.sim.grasp import check_grasp

    slide = (slide_mm or 0.0) / 1000.0
    pitch = np.radians(pitch_deg or 0.0)
    D = se3.make(se3.so3_exp([0.0, pitch, 0.0]), np.zeros(3)) @ R_grasp @ se3.make(np.eye(3), [slide, 0.0, 0.0])
    check_grasp(world, D)  # refuses a grasp the hand cannot take, and says why
    return D


class SimRig:
    """The MuJoCo cell of :mod:`skilladapt.sim` (see the module's docstring)."""

    def __init__(
        self,
        scene_file: Path | None = None,
        *,
        seed: int = 0,
        slide_mm: float | None = None,
        pitch_deg: float | None = None,
    ) -> None:
        from skilladapt.sim.descriptions import load_scene

        self.scene_file = scene_file
        self.scene = load_scene(scene_file)
        self.seed, self.slide_mm, self.pitch_deg = seed, slide_mm, pitch_deg

    # the steps the simulator does its own way ------------------------------------------------

    def resolve_object(self, name: str) -> str:
        from skilladapt.sim.descriptions import resolve_object

        return str(resolve_object(name))

    def _paths(self, obj: str, modality: str, preset: str, root: Path) -> Any:
        from skilladapt.sim.learning import ModelPaths

        return ModelPaths(Path(root), obj, modality, preset, scene=self.scene)

    def model_dir(self, obj: str, modality: str, preset: str, root: Path) -> Path:
        return Path(self._paths(obj, modality, preset, root).models)

    def models_ready(self, model_dir: Path) -> bool:
        from skilladapt.learning.bundle import BUNDLE, bundle_complete, read_bundle
        from skilladapt.sim.learning import _complete

        b = Path(model_dir) / BUNDLE
        return b.exists() and bundle_complete(read_bundle(model_dir)) and _complete(Path(model_dir))

    def ensure_datasets(self, obj: str, modality: str, preset: str, root: Path, progress: bool) -> tuple[Path, Path]:
        from skilladapt.sim.learning import ensure_datasets

        return ensure_datasets(obj, modality, preset=preset, root=root, scene=self.scene, progress=progress)

    def ensure_models(
        self, obj: str, modality: str, preset: str, root: Path, progress: bool, device: str | None = None
    ) -> Path:
        from skilladapt.sim.learning import ensure_models

        return ensure_models(
            obj, modality, preset=preset, root=root, scene=self.scene, progress=progress, device=device
        )

    def train_objects(
        self,
        objects: list[str],
        modality: str,
        preset: str,
        root: Path,
        *,
        progress: bool,
        address: str | None,
        workers: int | None,
        threads_per_task: int,
    ) -> dict[tuple[str, str], Path]:
        """Several objects' models at once, one Ray task each (:func:`skilladapt.sim.training.train_objects`)."""
        from skilladapt.sim.training import train_objects

        return train_objects(
            objects,
            [modality],
            preset,
            address=address,
            workers=workers,
            threads_per_task=threads_per_task,
            models_root=root,
            scene=self.scene,
            progress=progress,
        )

    def recalibrate(
        self, model_dir: Path, obj: str, modality: str, preset: str, root: Path, device: str | None = None
    ) -> None:
        # ensure_models calibrates when confidence.json is missing (the choice of servo models included)
        self.ensure_models(obj, modality, preset, root, False, device)

    def train_report(self, model_dir: Path) -> list[str]:
        from skilladapt.sim.learning import segmentation_eval

        seg = segmentation_eval(model_dir)
        if not seg:
            return []
        iou = seg["object_segmenter_iou"]["mean"]
        return [f"object segmenter IoU against the simulator's masks (evaluation only): {iou:.2f}"]

    # the robot and the camera ----------------------------------------------------------------

    @contextmanager
    def _station(self, held: str | None, modality: str, purpose: str) -> Iterator[Station]:
        from skilladapt.sim.camera import SimCamera, stream_seed
        from skilladapt.sim.learning import reference_grasp, rig_description
        from skilladapt.sim.objects import get_object
        from skilladapt.sim.proxies import protocol_rig
        from skilladapt.sim.robot import SimRobot
        from skilladapt.sim.scene import build_world, deployment_scene

        if purpose == "align":
            if held is None:
                raise ValueError("an alignment needs an object in the gripper")
            R_grasp = reference_grasp(held)
            # deployment under another lighting than the collection's
            world = build_world(deployment_scene(self.scene, self.seed), obj=get_object(held), T_eef_obj=R_grasp)
            try:
                D = sample_align_grasp(world, R_grasp, self.seed, self.slide_mm, self.pitch_deg)
                world.set_grasp(D)
                seed = stream_seed("align", held, modality, self.seed)
                # the learned aligner receives the Robot / Camera protocols only (skilladapt.sim.proxies)
                robot, camera = protocol_rig(
                    SimRobot(world, noise_seed=stream_seed("robot", "align", held, self.seed)),
                    SimCamera(world, cast(Any, modality), seed=seed),
                )
                X_true = R_grasp @ se3.inverse(D)  # X aligns the grasp held now to the reference grasp
                yield Station(robot, camera, truth_X=X_true, info={"grasp": D})
            finally:
                world.close()
            return
        # collect / calibrate: the object (or nothing) at its reference grasp, under the collection's light
        if held is None:
            world = build_world(self.scene)
        else:
            world = build_world(self.scene, obj=get_object(held), T_eef_obj=reference_grasp(held))
        try:
            seed = stream_seed(purpose, held or "eef", modality, self.scene.seed)
            robot, camera = protocol_rig(
                SimRobot(world, noise_seed=stream_seed("robot", seed)), SimCamera(world, cast(Any, modality), seed=seed)
            )
            yield Station(
                robot,
                camera,
                reference_pose=world.T_world_ref,
                move=robot.teleport_eef_to,
                description=rig_description(self.scene, held),
            )
        finally:
            world.close()

    def station(self, held: str | None, modality: str, purpose: str) -> AbstractContextManager[Station]:
        return self._station(held, modality, purpose)

"""The self-supervised learning pipeline run on the simulated rig (paper Algorithm 1 and appendix I).

The method itself (``skilladapt.collect``, ``segment``, ``align``, ``pipeline``) sees only the
Robot and Camera protocols. This module supplies them from the simulation and caches what it
produces, one folder per object, modality and preset::

    <root>/eef/<modality>-<preset>/            EEF-only dataset (once per robot and camera)
    <root>/<object>/<modality>-<preset>/data/  the object's dataset (reference grasp held)
    <root>/<object>/<modality>-<preset>/models/  segmenters, f, g, bundle.json, timings.json

Every step is resumable: a finished step is skipped, an interrupted collection or training
continues where it stopped. Collection moves the arm kinematically (``teleport_eef_to``: IK and
set the joints, no dynamics), as a real robot would after settling at each pose.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skilladapt import pipeline
from skilladapt.errors import CorruptStateError, InvalidInputError
from skilladapt.io import atomic_write_json
from skilladapt.protocols import Frame
from skilladapt.sim.camera import SimCamera
from skilladapt.sim.objects import get_object
from skilladapt.sim.robot import SimRobot
from skilladapt.sim.scene import SceneConfig, SimWorld, build_world

F64 = NDArray[np.float64]
DEFAULT_ROOT = Path("artifacts/models")
MODALITIES = ("rgb", "depth", "rgbd")


def reference_grasp(object_name: str) -> F64:
    """The grasp the object is held at during collection: the natural grasp for the object (the one
    its task's demonstration uses — handle along E x for most tools, along the approach axis for the
    peg and the bread). Any grasp works; the method never knows its value."""
    from skilladapt.sim.tasks import TASKS

    get_object(object_name)
    for task in TASKS.values():
        if task.object_name == object_name:
            return np.array(task.skill_grasp, dtype=np.float64)
    return np.eye(4)


@dataclass(frozen=True)
class ModelPaths:
    root: Path
    object_name: str
    modality: str
    preset: str

    @property
    def run(self) -> Path:
        return self.root / self.object_name / f"{self.modality}-{self.preset}"

    @property
    def data(self) -> Path:
        return self.run / "data"

    @property
    def models(self) -> Path:
        return self.run / "models"

    @property
    def eef_data(self) -> Path:
        return self.root / "eef" / f"{self.modality}-{self.preset}"

    @property
    def timings(self) -> Path:
        return self.models / "timings.json"


def _world(scene: SceneConfig, object_name: str | None) -> SimWorld:
    if object_name is None:
        return build_world(scene)
    return build_world(scene, obj=get_object(object_name), T_eef_obj=reference_grasp(object_name))


def _timed(timings: dict[str, float], key: str, fn: Callable[[], Any]) -> Any:
    t0 = time.perf_counter()
    out = fn()
    timings[key] = timings.get(key, 0.0) + time.perf_counter() - t0
    return out


def models_ready(paths: ModelPaths) -> bool:
    return (paths.models / pipeline.BUNDLE).exists()


def ensure_models(
    object_name: str,
    modality: str = "rgb",
    *,
    preset: str = "default",
    root: Path = DEFAULT_ROOT,
    scene: SceneConfig | None = None,
    config: pipeline.PipelineConfig | None = None,
    progress: bool = True,
) -> Path:
    """Collect, segment and train what ``object_name`` needs (skipping what is done); returns the model dir."""
    if modality not in MODALITIES:
        raise InvalidInputError(f"modality must be one of {MODALITIES}; got {modality!r}")
    paths = ModelPaths(Path(root), object_name, modality, preset)
    if models_ready(paths):
        return paths.models
    cfg = config or pipeline.preset(preset)
    cfg.collect.modality = modality
    scene = scene or SceneConfig()
    timings: dict[str, float] = json.loads(paths.timings.read_text()) if paths.timings.exists() else {}

    def collect_eef() -> None:
        world = _world(scene, None)
        try:
            robot = SimRobot(world)
            pipeline.collect_eef(
                robot,
                SimCamera(world, modality),
                paths.eef_data,
                config=cfg.collect,
                R_world_eef=world.T_world_ref,
                move=robot.teleport_eef_to,
                progress=progress,
            )
        finally:
            world.close()

    def collect_object() -> None:
        world = _world(scene, object_name)
        try:
            robot = SimRobot(world)
            pipeline.collect_object(
                robot,
                SimCamera(world, modality),
                paths.data,
                object_name=object_name,
                config=cfg.collect,
                R_world_eef=world.T_world_ref,
                move=robot.teleport_eef_to,
                progress=progress,
            )
        finally:
            world.close()

    paths.models.mkdir(parents=True, exist_ok=True)
    _timed(timings, "collect_eef_s", collect_eef)
    _timed(timings, "collect_object_s", collect_object)
    _timed(
        timings,
        "segmenters_s",
        lambda: pipeline.train_segmenters(paths.data, paths.eef_data, paths.models, config=cfg, progress=progress),
    )
    atomic_write_json(paths.timings, timings)
    stats = _timed(
        timings,
        "alignment_s",
        lambda: pipeline.train_alignment(paths.data, paths.models, config=cfg, progress=progress),
    )
    timings["total_s"] = sum(v for k, v in timings.items() if k.endswith("_s") and k != "total_s")
    atomic_write_json(paths.timings, timings)
    atomic_write_json(paths.models / "train_stats.json", json.loads(json.dumps(stats, default=str)))
    return paths.models


def object_segmenter(model_dir: Path) -> Callable[[Frame], NDArray[np.bool_]]:
    """The trained object segmenter of a model dir as ``frame -> bool mask`` (what the baselines use)."""
    from skilladapt.segment.train import Segmenter

    model_dir = Path(model_dir)
    try:
        b = json.loads((model_dir / pipeline.BUNDLE).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise CorruptStateError(f"{model_dir} has no readable {pipeline.BUNDLE}: {exc}") from exc
    seg = Segmenter.load(model_dir / b["segmenter"], role="object", object_name=b["object"], modality=b["modality"])
    return seg.predict


def timings(model_dir: Path) -> dict[str, float]:
    p = Path(model_dir) / "timings.json"
    return json.loads(p.read_text()) if p.exists() else {}

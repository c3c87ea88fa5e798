"""The self-supervised learning pipeline run on the simulated rig (paper Algorithm 1 and appendix I).

The method itself (``skilladapt.learning.collect``, ``segment``, ``align``, ``pipeline``) sees only the
Robot and Camera protocols. This module supplies them from the simulation and caches what it
produces, one folder per object, modality and preset::

    <root>/eef/<modality>-<c>/                        EEF-only dataset (once per robot and camera)
    <root>/<object>/data-<modality>-<c>/               the object's dataset (reference grasp held)
    <root>/<object>/<modality>-<preset>-<h>/models/    segmenters, f, g, bundle.json, timings.json

``<c>`` hashes the collection config and the rig that collected (the scene: camera, lighting,
robot, backdrop; for the object's dataset also the object's description), ``<h>`` the whole
pipeline config (wall-clock budgets excluded) on top of that, so a changed preset retrains, and a
changed collection, camera or object recollects, never reusing stale files; datasets are shared
by the presets that collect alike.

Every step is resumable: a finished step is skipped, an interrupted collection or training
continues where it stopped. Collection moves the arm kinematically (``teleport_eef_to``: IK and
set the joints, no dynamics), as a real robot would after settling at each pose.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import InvalidInputError, SegmentationQualityError
from skilladapt.geometry import se3
from skilladapt.geometry.symmetry import Symmetry
from skilladapt.io import atomic_write_json
from skilladapt.learning import pipeline
from skilladapt.learning.augment import hash_view
from skilladapt.learning.bundle import BUNDLE, bundle_member, read_bundle, write_bundle
from skilladapt.learning.cascade_set import CASCADE_PRESET, INNER, ensure_cascade, is_cascade
from skilladapt.protocols import Frame
from skilladapt.sim.camera import SimCamera, stream_seed
from skilladapt.sim.objects import get_object
from skilladapt.sim.proxies import protocol_rig
from skilladapt.sim.robot import SimRobot, reference_posture_move
from skilladapt.sim.scene import SceneConfig, SimWorld, build_world
from skilladapt.sim.scene_config import FINGERPRINT_OMIT_DEFAULT
from skilladapt.types import F64

DEFAULT_ROOT = Path("artifacts/models")
MODALITIES = ("rgb", "depth", "rgbd")
SEG_FILES = (".json", ".safetensors")
#: bump when the simulated collection itself changes (so cached datasets made by older code are not reused):
#: 2 = the honest rig's paired collections replay one joint sequence (2026-12-16)
#: 3 = every sample's IK starts from the reference posture (sim.robot.reference_posture_move): a resumed
#:     collection's postures no longer follow another path than the uninterrupted one's (2026-12-17)
DATA_VERSION = 3
#: beside the models: the scene and object they were trained on (rig_description)
RIG_FILE = "rig.json"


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


#: how far (degrees) the simulated user's declared symmetry axis is tilted off the true one: a user
#: reads the axis of the held tool off by eye or a drawing, a few degrees out
DECLARED_AXIS_ERROR_DEG = 3.0


def true_object_symmetry(object_name: str) -> Symmetry | None:
    """The simulator's true symmetry of an object in the EEF frame of its reference grasp, or None
    (ground truth: scoring only; what the method is given is :func:`object_symmetry`)."""
    axis = get_object(object_name).symmetry_axis
    return None if axis is None else Symmetry.from_object(axis, reference_grasp(object_name))


def tilted_symmetry(symmetry: Symmetry, angle_deg: float, seed: int) -> Symmetry:
    """``symmetry`` with its axis tilted by ``angle_deg`` about a seeded random direction
    perpendicular to it (same point on the line)."""
    if not (np.isfinite(angle_deg) and 0.0 <= angle_deg <= 90.0):
        raise InvalidInputError(f"a declared axis error must be in [0, 90] degrees; got {angle_deg}")
    u = np.asarray(symmetry.axis_eef, float)
    v = np.random.default_rng(seed).normal(size=3)
    v -= float(v @ u) * u
    v /= np.linalg.norm(v)
    a = se3.so3_exp(v * np.radians(angle_deg)) @ u
    return Symmetry((float(a[0]), float(a[1]), float(a[2])), symmetry.point_eef_m)


def object_symmetry(
    object_name: str, *, axis_error_deg: float = DECLARED_AXIS_ERROR_DEG, seed: int = 0
) -> Symmetry | None:
    """The symmetry the user declares for an object (EEF frame of its reference grasp), or None.

    A declaration, not the truth: the sim's user declares the true axis tilted by ``axis_error_deg``
    (default :data:`DECLARED_AXIS_ERROR_DEG`, 3°) in a direction drawn from ``seed`` and the object's
    name, as a person measuring a held glass would. ``axis_error_deg=0`` gives the truth
    (:func:`true_object_symmetry`). ``tests/sim/test_robot_realism.py`` measures what the tilt costs."""
    truth = true_object_symmetry(object_name)
    if truth is None or axis_error_deg == 0.0:
        return truth
    return tilted_symmetry(truth, axis_error_deg, stream_seed("declared symmetry", object_name, seed))


def _at_omitted_default(obj: Any, f: Any) -> bool:
    """Whether dataclass field ``f`` of ``obj`` is left out of the fingerprint: it is marked
    :data:`~skilladapt.sim.scene_config.FINGERPRINT_OMIT_DEFAULT` and holds its default."""
    import dataclasses

    if not f.metadata.get(FINGERPRINT_OMIT_DEFAULT):
        return False
    default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
    return bool(getattr(obj, f.name) == default)


def _fingerprint(value: Any) -> str:
    """Short hash of a dataclass (nested dataclasses, tuples, arrays) by its field values."""
    import dataclasses

    def plain(v: Any) -> Any:
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v) if not _at_omitted_default(v, f)}
        if isinstance(v, Mapping):
            return {str(k): plain(x) for k, x in sorted(v.items(), key=lambda kv: str(kv[0]))}
        if isinstance(v, (list, tuple)):
            return [plain(x) for x in v]
        if isinstance(v, np.ndarray):
            return np.round(v.astype(float), 12).tolist()
        if isinstance(v, (float, np.floating)):
            return round(float(v), 12)
        return v if isinstance(v, (str, int, bool, type(None))) else repr(v)

    return hashlib.sha256(json.dumps(plain(value), sort_keys=True, default=str).encode()).hexdigest()[:8]


def scene_fingerprint(scene: SceneConfig) -> str:
    """Short hash of everything a scene sets (camera, lighting, robot, backdrop, ...): the rig."""
    return _fingerprint(scene)


def object_fingerprint(object_name: str) -> str:
    """Short hash of an object's description (parts, colours, surface, grasp width, symmetry)."""
    return _fingerprint(get_object(object_name))


def rig_description(scene: SceneConfig, object_name: str | None) -> dict[str, Any]:
    """What a dataset records of the rig that collected it: the scene (camera, lighting, robot,
    backdrop) and the object, and a ``fingerprint`` of both (a resume under another is refused)."""
    fp = {"scene": scene_fingerprint(scene), "object": None if object_name is None else object_fingerprint(object_name)}
    scene_json = json.loads(json.dumps(asdict(scene), default=str))
    return {"fingerprint": fp, "scene": scene_json, "object": object_name}


def config_hash(config: pipeline.PipelineConfig | dict[str, Any], modality: str | None = None) -> str:
    """Short hash of a pipeline config (or any part of it, as a JSON-able dict) and the modality."""
    d = config.to_json() if isinstance(config, pipeline.PipelineConfig) else json.loads(json.dumps(config, default=str))
    if isinstance(d.get("collect"), dict) and modality is not None:
        d["collect"]["modality"] = modality
    if modality == "rgb":
        d.pop("depth_window_m", None)  # depth normalisation: nothing an RGB model learns from
    d.pop("calibration_n", None)  # how the confidence is calibrated after training: not what is learned
    d.pop("servo", None)  # applied when the models are loaded (ensure_models updates the bundle's copy)
    for role in ("coarse", "fine"):
        train = d.get(role, {})
        train.pop("budget_s", None)  # a budget only caps time: not what is learned
        if isinstance(train.get("augment"), dict):
            train["augment"] = hash_view(train["augment"])
    d.get("segmenter", {}).pop("budget_s", None)
    return hashlib.sha256(json.dumps([d, modality], sort_keys=True).encode()).hexdigest()[:8]


@dataclass(frozen=True)
class ModelPaths:
    """Where a run's data and models live. The folder names carry a short hash of what produced
    them (the collection config and the rig - ``scene`` - for the datasets, and the object's
    description for its own; the whole pipeline config on top for the models), so a changed
    preset, camera, lighting or object never reuses stale files; ``config`` defaults to the named
    preset's, ``scene`` to :class:`SceneConfig` ()."""

    root: Path
    object_name: str
    modality: str
    preset: str
    config: pipeline.PipelineConfig | None = None
    scene: SceneConfig | None = None

    def _cfg(self) -> pipeline.PipelineConfig:
        return self.config if self.config is not None else pipeline.preset(self.preset)

    def _collect_hash(self, *, with_object: bool = True) -> str:
        rig: dict[str, Any] = {"scene": scene_fingerprint(self.scene or SceneConfig()), "version": DATA_VERSION}
        if with_object:
            rig["object"] = object_fingerprint(self.object_name)
        return config_hash(asdict(self._cfg().collect) | {"modality": self.modality, "rig": rig}, self.modality)

    @property
    def run(self) -> Path:
        h = config_hash({"config": config_hash(self._cfg(), self.modality), "data": self._collect_hash()})
        sym = object_symmetry(self.object_name)
        if sym is not None:  # trained with canonical labels: not the same models
            h = config_hash({"config": h, "symmetry": sym.to_json()})
        return self.root / self.object_name / f"{self.modality}-{self.preset}-{h}"

    @property
    def data(self) -> Path:
        return self.root / self.object_name / f"data-{self.modality}-{self._collect_hash()}"

    @property
    def models(self) -> Path:
        return self.run / "models"

    @property
    def segmenters(self) -> Path:
        """Cache of the segmenters, shared by the runs that collect and segment alike."""
        c = self._cfg()
        h = config_hash({"data": self._collect_hash(), "seg": asdict(c.segmenter)})
        return self.root / self.object_name / f"segmenters-{self.modality}-{h}"

    @property
    def eef_segmenter(self) -> Path:
        """Cache of the EEF segmenter: once per robot, camera and modality, shared by every object."""
        h = config_hash({"data": self._collect_hash(with_object=False), "seg": asdict(self._cfg().segmenter)})
        return self.root / "eef" / f"{self.modality}-segmenter-{h}"

    @property
    def eef_data(self) -> Path:
        return self.root / "eef" / f"{self.modality}-{self._collect_hash(with_object=False)}"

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


def _update_servo(model_dir: Path, cfg: pipeline.PipelineConfig) -> None:
    """The servo settings are not learned: a cached bundle takes the preset's current ones."""
    b = read_bundle(model_dir)
    servo = json.loads(json.dumps(asdict(cfg.servo)))
    if b.servo != servo:
        write_bundle(model_dir, replace(b, servo=servo))


def torch_threads_for_load() -> int:
    """Intra-op threads for training: all cores, or ``SKILLADAPT_TORCH_THREADS``.

    On a shared machine set it to the cores left free: torch's OpenMP workers spin at every barrier
    and collapse when the cores are oversubscribed (measured ~6 img/s instead of ~130 with 2
    threads on 2 busy cores). The load average is no guide: it counts this process's own work."""
    env = os.environ.get("SKILLADAPT_TORCH_THREADS")
    if env:
        try:
            return max(1, int(env))
        except ValueError as e:
            raise InvalidInputError(f"SKILLADAPT_TORCH_THREADS must be a positive integer; got {env!r}") from e
    return max(1, os.cpu_count() or 1)


def models_ready(paths: ModelPaths) -> bool:
    """A finished model dir: a bundle, and nothing in it cut short by an opt-in training budget."""
    b = paths.models / BUNDLE
    return b.exists() and read_bundle(paths.models).complete and _complete(paths.models)


def _complete(folder: Path, names: Iterable[str] = ()) -> bool:
    """Every file ``names`` is in ``folder`` and no model manifest there says an opt-in training
    budget cut it short (``training.complete`` false): an incomplete model is never a cache hit."""
    if not all((folder / n).exists() for n in names):
        return False
    for p in Path(folder).glob("*.json"):
        try:
            d = json.loads(p.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(d, dict) and isinstance(d.get("training"), dict) and d["training"].get("complete") is False:
            return False
    return True


def _run_paths(
    object_name: str,
    modality: str,
    preset: str,
    root: Path,
    config: pipeline.PipelineConfig | None,
    scene: SceneConfig | None = None,
) -> tuple[pipeline.PipelineConfig, ModelPaths]:
    """The run's config (the preset's unless given, collecting ``modality``) and where its files live."""
    if modality not in MODALITIES:
        raise InvalidInputError(f"modality must be one of {MODALITIES}; got {modality!r}")
    cfg = config or pipeline.preset(preset)
    cfg.collect.modality = modality
    return cfg, ModelPaths(Path(root), object_name, modality, preset, cfg, scene)


def ensure_models(
    object_name: str | Any,
    modality: str = "rgb",
    *,
    preset: str = "default",
    root: Path = DEFAULT_ROOT,
    scene: SceneConfig | None = None,
    config: pipeline.PipelineConfig | None = None,
    progress: bool = True,
    device: str | None = None,
) -> Path:
    """Collect, segment and train what ``object_name`` needs (skipping what is done); returns the model dir.

    ``object_name``: a known object's name, a tool file (``.toml`` / ``.json``) or an
    :class:`~skilladapt.sim.objects.ObjectModel` (registered under its name). ``device``: where the
    networks train and run (:func:`skilladapt.learning.device.resolve_device`; default the CPU; not
    part of the cache key: what is learned is the same)."""
    from skilladapt.sim.descriptions import resolve_object

    object_name = resolve_object(object_name)
    scene = scene or SceneConfig()
    if preset == CASCADE_PRESET:  # two model sets in one directory (skilladapt.learning.cascade_set)
        if config is not None:
            raise InvalidInputError("the cascade preset trains the wide and default presets; it takes no config")
        mdir = ensure_cascade(
            lambda p: ensure_models(
                object_name, modality, preset=p, root=root, scene=scene, progress=progress, device=device
            ),
            modality,
        )
        if not (mdir / pipeline.CONFIDENCE).exists():
            _calibrate_cascade(mdir, object_name, modality, scene, device)
        return mdir
    cfg, paths = _run_paths(object_name, modality, preset, root, config, scene)
    if models_ready(paths):
        _update_servo(paths.models, cfg)
        _finish(paths, object_name, modality, scene, cfg, device)  # models made before these steps existed
        return paths.models
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(min(threads, torch_threads_for_load()))
    try:
        return _ensure(paths, object_name, modality, cfg, scene, progress, device=device)
    finally:
        torch.set_num_threads(threads)


def ensure_datasets(
    object_name: str | Any,
    modality: str = "rgb",
    *,
    preset: str = "default",
    root: Path = DEFAULT_ROOT,
    scene: SceneConfig | None = None,
    config: pipeline.PipelineConfig | None = None,
    progress: bool = True,
) -> tuple[Path, Path]:
    """Algorithm 1 alone: the empty-gripper and the object collections ``ensure_models`` trains
    from (cached and resumable the same way); returns ``(eef_dataset_dir, object_dataset_dir)``."""
    from skilladapt.sim.descriptions import resolve_object

    object_name = resolve_object(object_name)
    scene = scene or SceneConfig()
    cfg, paths = _run_paths(object_name, modality, preset, root, config, scene)
    _ensure(paths, object_name, modality, cfg, scene, progress, collect_only=True)
    return paths.eef_data, paths.data


def _ensure(
    paths: ModelPaths,
    object_name: str,
    modality: str,
    cfg: pipeline.PipelineConfig,
    scene: SceneConfig,
    progress: bool,
    collect_only: bool = False,
    device: str | None = None,
) -> Path:
    timings: dict[str, float] = json.loads(paths.timings.read_text()) if paths.timings.exists() else {}

    def collect(held: str | None) -> None:
        """Algorithm 1 on the sim: ``held`` is the object in the gripper (None: the empty gripper)."""
        world = _world(scene, held)
        try:
            seed = stream_seed("collect", held or "eef", modality, scene.seed, cfg.collect.seed)  # its own noise
            # the method sees the Robot / Camera protocols only (sim.proxies); the robot's own errors
            # (encoder noise, arrivals) are drawn per collection too
            sim_robot = SimRobot(world, noise_seed=stream_seed("robot", seed))
            robot, camera = protocol_rig(sim_robot, SimCamera(world, modality, seed=seed))
            common: dict[str, Any] = {
                "config": cfg.collect,
                "R_world_eef": world.T_world_ref,
                # a sample's posture depends on its target alone: the two collections pair posture
                # for posture, and a resumed collection continues as if never stopped
                "move": reference_posture_move(sim_robot, world.T_world_ref),
                "rig": rig_description(scene, held),  # in the manifest; a resume under another rig is refused
            }
            if held is None:
                pipeline.collect_eef(robot, camera, paths.eef_data, progress=progress, **common)
            else:
                pipeline.collect_object(robot, camera, paths.data, object_name=held, progress=progress, **common)
        finally:
            world.close()

    def collect_eef() -> None:
        collect(None)

    def collect_object() -> None:
        collect(object_name)

    def cached(key: str, fn: Callable[[], Any], where: Path) -> None:
        """Run ``fn`` timed; a step whose output is shared with other runs (``where``) records the
        time it took when it was made, so the timings are the pipeline's, reused or not."""
        if key in timings and _complete(where):
            return
        marker = where.with_name(where.name + ".seconds.json")
        if marker.exists():
            fn()  # verifies / finishes it (fast when complete)
            timings[key] = float(json.loads(marker.read_text())["seconds"])
            timings[key.removesuffix("_s") + "_reused"] = 1.0
            return
        _timed(timings, key, fn)
        atomic_write_json(marker, {"seconds": timings[key]})

    paths.models.mkdir(parents=True, exist_ok=True)
    cached("collect_eef_s", collect_eef, paths.eef_data)
    cached("collect_object_s", collect_object, paths.data)
    # the robot time the collections took (the sim teleports: its modelled time, skilladapt.learning.collect),
    # beside their compute time; "_robot_s" keys are not part of total_s
    for key, where in (("collect_eef_robot_s", paths.eef_data), ("collect_object_robot_s", paths.data)):
        timings[key] = _robot_time_s(where)
    if collect_only:
        atomic_write_json(paths.timings, timings)
        return paths.data

    def eef_segmenter() -> None:
        names = [f"{pipeline.EEF_SEGMENTER}{ext}" for ext in SEG_FILES]
        cache = paths.eef_segmenter
        if _complete(cache, names):
            return
        old = paths.segmenters  # made before the EEF segmenter had a cache of its own: same training
        if _complete(old, names):
            _publish(cache, lambda tmp: [shutil.copy2(old / n, tmp / n) for n in names])
            return
        from skilladapt.learning.dataset import Dataset
        from skilladapt.learning.segment.train import train_eef_segmenter

        def train(tmp: Path) -> None:
            eef_ds = Dataset.open(paths.eef_data, require_complete=True)
            train_eef_segmenter(eef_ds, cfg.segmenter, progress, device=device).save(tmp / pipeline.EEF_SEGMENTER)

        _publish(cache, train)

    def segmenters() -> None:
        names = [f"{n}{ext}" for n in (pipeline.EEF_SEGMENTER, pipeline.OBJECT_SEGMENTER) for ext in SEG_FILES]
        cache = paths.segmenters
        refused = cache.with_name(cache.name + ".refused.json")
        if refused.exists():  # the same data and settings were refused before: say so at once
            raise SegmentationQualityError(json.loads(refused.read_text())["error"] + f" (recorded in {refused})")
        if not _complete(cache, names):
            eef = paths.eef_segmenter / pipeline.EEF_SEGMENTER
            try:
                _publish(
                    cache,
                    lambda tmp: pipeline.train_segmenters(
                        paths.data,
                        paths.eef_data,
                        tmp,
                        config=cfg,
                        progress=progress,
                        eef_segmenter=eef,
                        device=device,
                    ),
                )
            except SegmentationQualityError as e:
                atomic_write_json(refused, {"error": str(e)})
                raise
        for n in names:
            shutil.copy2(cache / n, paths.models / n)

    # the EEF segmenter is once per robot, like its collection: timed apart from the object's steps
    cached("eef_segmenter_s", eef_segmenter, paths.eef_segmenter)
    cached("segmenters_s", segmenters, paths.segmenters)
    atomic_write_json(paths.timings, timings)
    stats = _timed(
        timings,
        "alignment_s",
        lambda: pipeline.train_alignment(
            paths.data,
            paths.models,
            config=cfg,
            progress=progress,
            symmetry=object_symmetry(object_name),
            device=device,
        ),
    )
    timings["total_s"] = _total_s(timings)
    timings["cpu_load_1min"] = os.getloadavg()[0]  # the machine's load when it finished (shared CPUs)
    timings["torch_threads"] = float(__import__("torch").get_num_threads())
    atomic_write_json(paths.timings, timings)
    atomic_write_json(paths.models / "train_stats.json", json.loads(json.dumps(stats, default=str)))
    atomic_write_json(paths.models / RIG_FILE, rig_description(scene, object_name))  # the rig the models know
    _finish(paths, object_name, modality, scene, cfg, device)
    return paths.models


def _total_s(t: dict[str, float]) -> float:
    """The pipeline's compute time: its steps' seconds, not the collections' robot time."""
    return sum(v for k, v in t.items() if k.endswith("_s") and k != "total_s" and not k.endswith("_robot_s"))


def _robot_time_s(dataset_dir: Path) -> float:
    """The robot time a collection took (its manifest's ``extra["robot_time_s"]``; 0 when not recorded)."""
    try:
        m = json.loads((Path(dataset_dir) / "manifest.json").read_text())
    except (OSError, json.JSONDecodeError):
        return 0.0
    return float((m.get("extra") or {}).get("robot_time_s", 0.0))


def _publish(cache: Path, make: Callable[[Path], Any]) -> None:
    """Make a cache folder atomically: ``make`` fills a temporary sibling, renamed when it is done,
    so an interrupted step never leaves a half-written cache that a later run would trust."""
    tmp = cache.with_name(cache.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        make(tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)  # nothing in it is resumable: the step starts afresh
        raise
    shutil.rmtree(cache, ignore_errors=True)
    tmp.rename(cache)


def _finish(
    paths: ModelPaths,
    object_name: str,
    modality: str,
    scene: SceneConfig,
    cfg: pipeline.PipelineConfig,
    device: str | None = None,
) -> None:
    """The steps after training: the object's reference mask, the self-supervised confidence
    calibration (timed: part of the pipeline) and the segmentation evaluation (not timed: evaluation only)."""
    m = paths.models
    if not (m / pipeline.OBJECT_REFERENCE_MASK).exists():
        from skilladapt.learning.dataset import Dataset
        from skilladapt.learning.segment.train import Segmenter

        seg = Segmenter.load(m / pipeline.OBJECT_SEGMENTER, role="object", object_name=object_name, device=device)
        ref = seg.predict(Dataset.open(paths.data).reference_frame())
        np.save(m / pipeline.OBJECT_REFERENCE_MASK, ref)
    if not (m / pipeline.CONFIDENCE).exists():
        t = timings(m)
        t.pop("calibrate_s", None)  # a recalibration replaces the earlier one's time
        world = _world(scene, object_name)
        try:
            seed = stream_seed("calibrate", object_name, modality, scene.seed)
            robot, camera = protocol_rig(
                SimRobot(world, noise_seed=stream_seed("robot", seed)), SimCamera(world, modality, seed=seed)
            )
            _timed(
                t,
                "calibrate_s",
                lambda: pipeline.calibrate_confidence(m, robot, camera, n=cfg.calibration_n, device=device),
            )
        finally:
            world.close()
        t["total_s"] = _total_s(t)
        atomic_write_json(paths.timings, t)
    _evaluate_segmentation(paths, object_name, scene)


def _calibrate_cascade(mdir: Path, object_name: str, modality: str, scene: SceneConfig, device: str | None) -> None:
    """The cascade's own confidence calibration on the simulated rig (timed into its timings.json)."""
    world = _world(scene, object_name)
    try:
        seed = stream_seed("calibrate cascade", object_name, modality, scene.seed)
        robot, camera = protocol_rig(
            SimRobot(world, noise_seed=stream_seed("robot", seed)), SimCamera(world, modality, seed=seed)
        )
        t0 = time.perf_counter()
        pipeline.calibrate_cascade(mdir, robot, camera, device=device)
        atomic_write_json(mdir / "timings.json", {"calibrate_s": time.perf_counter() - t0})
    finally:
        world.close()


def _evaluate_segmentation(paths: ModelPaths, object_name: str, scene: SceneConfig, n: int = 60) -> None:
    """Score the segmenters against the simulator's masks (evaluation only: the method never reads it)."""
    from skilladapt.sim import segmentation

    out = paths.models / segmentation.EVAL_FILE
    if out.exists():
        return
    r = segmentation.evaluate(
        paths.models, paths.data, paths.eef_data, object_name, reference_grasp(object_name), n=n, scene=scene
    )
    atomic_write_json(out, json.loads(json.dumps(r, default=float)))


def segmentation_eval(model_dir: Path) -> dict[str, Any]:
    """What :func:`ensure_models` measured of the segmentation (empty if it was not measured)."""
    from skilladapt.sim.segmentation import EVAL_FILE

    p = Path(model_dir) / EVAL_FILE
    return json.loads(p.read_text()) if p.exists() else {}


def object_segmenter(model_dir: Path) -> Callable[[Frame], NDArray[np.bool_]]:
    """The trained object segmenter of a model dir as ``frame -> bool mask`` (what the baselines use)."""
    from skilladapt.learning.segment.train import Segmenter

    model_dir = Path(model_dir)
    if is_cascade(model_dir):  # the inner (finishing) set's segmenter
        model_dir = model_dir / INNER
    b = read_bundle(model_dir)
    seg = Segmenter.load(
        bundle_member(model_dir, b.segmenter, "segmenter"), role="object", object_name=b.object, modality=b.modality
    )
    return seg.predict


def timings(model_dir: Path) -> dict[str, float]:
    p = Path(model_dir) / "timings.json"
    return json.loads(p.read_text()) if p.exists() else {}

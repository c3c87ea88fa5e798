"""Shared by the three experiments: the per-worker world and method context, and one alignment pair.

:func:`align_pair` is what every trial does with a method: align the skill grasp (the adapter's
``record_skill_grasp``), change to the deployment grasp (a callable: regrasp in the gripper, or the
protocol (a) lie), align it (``deploy``) and read ``C`` from :meth:`GraspAdapter.correction`. An
aligner that raises a :class:`~skilladapt.errors.SkillAdaptError` (servoing diverged, object lost,
too few depth points, unreachable pose) — or lets Open3D's ``RuntimeError`` ("no correspondences
found", coloured ICP on a sparse cloud) escape — is a failed alignment: the trial records it and falls back
to ``C = I`` (what a robot that refuses to adapt would execute), so failures count against a method
instead of disappearing from its statistics.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from typing import Any

from skilladapt.adaptation.adapter import GraspAdapter
from skilladapt.errors import SkillAdaptError
from skilladapt.geometry import se3
from skilladapt.geometry.grasp_family import PlanarGrasps
from skilladapt.sim.experiments.methods import CAMERA_MODALITY, LEARNED, MethodContext, build_aligner
from skilladapt.sim.experiments.runner import TrialSpec, worker_cache
from skilladapt.sim.proxies import protocol_rig
from skilladapt.types import F64

_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def method_context(spec: TrialSpec) -> MethodContext:
    cache = worker_cache()
    provider = spec.options.get("provider")
    mask_source = spec.options.get("mask_source", "learned")
    key = (repr(provider), mask_source)
    ctx = cache.contexts.get(key)
    if ctx is None:
        ctx = cache.contexts[key] = MethodContext(provider, mask_source)
    return ctx


def declared_grasp_families(spec: TrialSpec, world: Any) -> dict[str, PlanarGrasps | None]:
    """What the trial declares of the gripper and the tool (``--grasp-family``): with ``planar``, the
    Sawyer's parallel jaws (closing axis E y) on a handle that does not roll, for every object but
    those whose grasps may roll it visibly (a round handle that is not a symmetry axis). A roll about
    the tool's symmetry axis (the glass about its stem) leaves its grasps in the family up to that
    symmetry (docs/design.md, *Grasp families*), so the glass is declared, with the symmetry the user
    declares (:func:`~skilladapt.sim.learning.object_symmetry`, 3° off). Otherwise the object is
    declared to have none, so a family declared with the learned models (``grasp_family.json``)
    does not reach one method and not the others."""
    from skilladapt.sim.grasp import is_round_handle, is_symmetric_about_handle

    obj = world.obj
    if spec.options.get("grasp_family") != "planar":
        return {obj.name: None}
    if is_symmetric_about_handle(obj):
        from skilladapt.sim.learning import object_symmetry

        return {obj.name: PlanarGrasps("y", symmetry=object_symmetry(obj.name))}
    return {obj.name: None if is_round_handle(obj) else PlanarGrasps("y")}


def camera_for(world: Any, method: str, seed: list[int]) -> Any:
    from skilladapt.sim.camera import SimCamera

    # the sensor noise (depth and colour) of this trial, independent of the worker
    return SimCamera(world, CAMERA_MODALITY[method], seed=seed)


def sample_grasp(world: Any, around: F64, seed: list[int], attempts: int = 20, **limits: float) -> F64:
    """A valid grasp from :class:`~skilladapt.sim.grasp.GraspSampler` around ``around``, seeded by
    ``seed``; when its rejection sampling runs dry (a short handle, the peg's ±2.5 cm, against a ±10 cm
    slide range) it starts again from ``seed + [attempt]`` — deterministic, the same distribution."""
    from skilladapt.errors import InvalidInputError
    from skilladapt.sim.grasp import GraspSampler

    last: Exception | None = None
    for attempt in range(attempts):
        words = seed if attempt == 0 else [*seed, 1_000_003 + attempt]
        try:
            return GraspSampler(world, around, seed=words, **limits).sample()  # type: ignore[arg-type]
        except InvalidInputError as exc:
            last = exc
    raise InvalidInputError(f"no valid grasp of {world.obj.name!r} after {attempts} sampler restarts: {last}")


def align_pair(
    spec: TrialSpec,
    world: Any,
    robot: Any,
    camera: Any,
    to_deployment: Callable[[], None],
) -> dict[str, Any]:
    """Align the grasp held now as the skill grasp, call ``to_deployment()``, align again; ``C`` and timings."""
    ctx = method_context(spec)
    out: dict[str, Any] = {"aligned": True, "error": None}
    t_wall = time.perf_counter()
    try:
        aligner = build_aligner(spec.method, world, camera, ctx, seed=int(spec.rng_seed("aligner")[-1]))
        # every alignment is measured (its confidence recorded beside its error), none refused: the refusal
        # rule (GraspAdapter's default min_confidence) is studied on its own by skilladapt.sim.confidence
        # every alignment is measured: no confidence gate, no camera check (the emulated protocol moves
        # the arm away from the reference view on purpose; the check is scored apart: sim.rig_check)
        adapter = GraspAdapter(
            {world.obj.name: aligner},
            min_confidence=0.0,
            camera_check=False,
            grasp_families=declared_grasp_families(spec, world),
        )
        if spec.method in LEARNED:  # the learned method receives the Robot / Camera protocols only
            robot, camera = protocol_rig(robot, camera)
        t0 = robot.now()
        a_s = adapter.record_skill_grasp("skill", world.obj.name, robot, camera)
        out["skill_robot_s"] = robot.now() - t0
        out["skill_info"] = _small_info(a_s.info)
        to_deployment()
        t0 = robot.now()
        a_d = adapter.deploy(world.obj.name, robot, camera)
        out["deploy_robot_s"] = robot.now() - t0
        out["deploy_info"] = _small_info(a_d.info)
        corr = adapter.correction("skill")
        out["C_est"] = corr.C_eef
        out["confidence"] = corr.confidence
    except (SkillAdaptError, RuntimeError) as exc:  # RuntimeError: Open3D's "no correspondences" (coloured ICP)
        out.update(aligned=False, error=f"{type(exc).__name__}: {_ANSI.sub('', str(exc))[:300]}", C_est=se3.identity())
    out["align_wall_s"] = time.perf_counter() - t_wall
    return out


def _small_info(info: dict[str, Any]) -> dict[str, Any]:
    """The aligner's diagnostics without the bulky parts (servo history, matrices): its scalars, and
    the confidence's ``signals`` (name: value) and ``flags`` (the signals beyond their thresholds),
    so a gate can be studied from the trial records."""
    keep: dict[str, Any] = {}
    for k, v in info.items():
        if k in ("history", "X_pose"):
            continue
        if isinstance(v, str | int | float | bool | type(None)):
            keep[k] = v
        elif k == "signals" and isinstance(v, dict):
            keep[k] = {str(n): float(x) for n, x in v.items() if isinstance(x, int | float)}
        elif k == "flags" and isinstance(v, list | tuple):
            keep[k] = [str(f) for f in v]
    return keep


def deploy_lighting(world: Any, spec: TrialSpec) -> None:
    """Light ``world`` as trial ``spec`` deploys: a lighting draw other than the collection's
    (:func:`skilladapt.sim.scene.deployment_scene`), the same for every method of the trial; the
    collection's own lighting when the scene's ``lighting.change_at_deployment`` is off."""
    from skilladapt.sim.scene import apply_lighting, deployment_scene

    apply_lighting(world, deployment_scene(world.config, spec.lighting_seed()).lighting.resolve())


def trial_scene(spec: TrialSpec) -> Any:
    """The scene a trial deploys in: ``--deploy-scene``, else the one its models were collected in
    (``--scene``; default the default rig), with the user's tool files of the run registered in this
    worker (``--objects path/to/tool.toml``). The models come from the collection's scene either way
    (the run's provider)."""
    from skilladapt.sim.descriptions import resolve_object
    from skilladapt.sim.scene import SceneConfig

    for path in spec.options.get("tool_files", ()):
        resolve_object(path)
    return spec.options.get("deploy_scene") or spec.options.get("scene") or SceneConfig()

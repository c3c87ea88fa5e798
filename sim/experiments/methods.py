"""The methods compared in the experiments, each an :class:`skilladapt.adaptation.aligner.Aligner` for a GraspAdapter.

========================  ========================================================================
``rgb``, ``depth``,       the learned visual-servoing aligner (paper §IV) of that modality; it comes
``rgbd``                  from a *model provider* (below), its preset's servo budget (default: 2 s)
``icp``, ``colored_icp``  :class:`skilladapt.baselines.RegistrationAligner` (Open3D), servoed with
                          the same 5 s budget, RGB-D camera, calibration (``K``, ``T_world_cam``)
                          from the oracle as the paper gave its baselines calibration
``correspondence``        the same with SIFT matches lifted by depth, RANSAC + SVD (the stand-in for
                          the paper's DINO / AspanFormer rows)
``none``                  ``C = I`` (no adaptation: the floor)
``oracle``                the true ``C`` (the ceiling)
========================  ========================================================================

Segmentation of the baselines. The paper gave its baselines "the same segmentation method used for
our method": by default the baselines segment with the learned object segmenter the model provider
returns for ``(object, "rgb")``. ``mask_source="oracle"`` (CLI ``--oracle-masks``) gives them the
simulator's perfect masks instead — a diagnosis of the registration itself, labelled ``@oracle_masks``
in every table.

Model provider. ``provider(object_name, modality) -> (aligner, segment_fn)`` gives the learned
aligner of an object and a callable ``Frame -> bool mask`` (its object segmenter). The default,
:func:`learned_provider`, uses :mod:`skilladapt.sim.learning` (``ensure_models`` collects in the sim,
trains and caches; ``object_segmenter``). It must be picklable (a module-level function or a
:func:`functools.partial` of one): every worker process calls it.

Protocol (a) of the accuracy experiment — the paper's FK emulation — is :class:`DisplacedRobot`: the
robot's kinematics "lie" by an EEF-frame displacement ``M``. The wrapper reports ``T_world_eef · M⁻¹``
and executes a command ``T`` as ``T · M``. An aligner that believes the EEF is at ``T`` then sees the
object at the true pose ``T · M · S_eef_obj``, exactly what an honest robot at ``T`` holding the grasp
``D = M · S`` would show: the emulated deployment grasp is ``M · S`` and the true corrective transform
is ``C = S · D⁻¹ = S · S⁻¹ · M⁻¹ = M⁻¹`` (tested in ``tests/sim/test_experiments.py``). World-frame
motions commanded through the wrapper are the same as without it (``T V M = (T M) · (M⁻¹ V M)``; the
baselines' world-frame step ``W`` conjugated into the reported EEF frame lands as ``W`` on the true
EEF), so the calibrated baselines are not disadvantaged by the lie.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from skilladapt.adaptation.aligner import Aligner, Alignment, FixedAligner
from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.learning.emulate import DisplacedRobot  # re-exported: the experiments' protocol (a)
from skilladapt.protocols import Camera, Frame, Robot
from skilladapt.types import F64

SegmentFn = Callable[[Frame], NDArray[np.bool_]]
ModelProvider = Callable[[str, str], tuple[Aligner, SegmentFn]]

LEARNED = ("rgb", "depth", "rgbd")
BASELINES = ("icp", "colored_icp", "correspondence")
REFERENCE_METHODS = ("none", "oracle")
METHODS = (*LEARNED, *BASELINES, *REFERENCE_METHODS)
#: the camera modality each method observes with (none / oracle look at nothing)
CAMERA_MODALITY = {
    "rgb": "rgb",
    "depth": "depth",
    "rgbd": "rgbd",
    "icp": "rgbd",
    "colored_icp": "rgbd",
    "correspondence": "rgbd",
    "none": "rgb",
    "oracle": "rgb",
}
#: the servoing budget of every method, robot seconds (paper: 5 s of visual servoing)
BUDGET_S = 5.0


def check_methods(methods: list[str] | tuple[str, ...]) -> list[str]:
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise InvalidInputError(f"unknown method(s) {', '.join(bad)}; choose from {', '.join(METHODS)}")
    return list(dict.fromkeys(methods))


def method_label(method: str, mask_source: str = "learned") -> str:
    """The row label: baselines run on oracle masks carry ``@oracle_masks``."""
    return f"{method}@oracle_masks" if method in BASELINES and mask_source == "oracle" else method


# --------------------------------------------------------------------------------------------
# protocol (a): the robot's kinematics lie by M
# --------------------------------------------------------------------------------------------


def apparent_grasp(world: Any, robot: Any) -> F64:
    """The grasp an observer sees: the true ``T_eef_obj``, premultiplied by ``M`` under a DisplacedRobot."""
    from skilladapt.sim.grasp import get_grasp

    G = get_grasp(world)
    return robot.M @ G if isinstance(robot, DisplacedRobot) else G


class ApparentOracleAligner:
    """The "oracle C" ceiling that also knows protocol (a)'s lie: ``X = R_eef_obj · (M · T_eef_obj)⁻¹``."""

    def __init__(self, world: Any, R_eef_obj: F64 | None = None) -> None:
        self.world = world
        self.R_eef_obj = se3.identity() if R_eef_obj is None else se3.check_rigid(R_eef_obj, "R_eef_obj")

    def align(self, robot: Robot, camera: Camera) -> Alignment:
        X = self.R_eef_obj @ se3.inverse(apparent_grasp(self.world, robot))
        return Alignment(X, 1.0, {"aligner": "oracle", "confidence_model": "none (ground truth)"})


# --------------------------------------------------------------------------------------------
# model provider
# --------------------------------------------------------------------------------------------


def learned_provider(
    object_name: str,
    modality: str,
    *,
    preset: str = "default",
    root: str | Path | None = None,
    scene: Any = None,
    device: str | None = None,
) -> tuple[Aligner, SegmentFn]:
    """The learned aligner and object segmenter from :mod:`skilladapt.sim.learning` (trains and caches),
    trained on ``scene`` (a :class:`~skilladapt.sim.scene.SceneConfig`; default the default rig);
    ``device``: where the aligner's networks run (:func:`skilladapt.learning.device.resolve_device`;
    None: the CPU). Training stays on the CPU."""
    try:
        from skilladapt.sim import learning
    except ImportError as exc:
        raise InvalidInputError(
            f"the learned methods (rgb, depth, rgbd) and the baselines' learned segmenter need "
            f"skilladapt.sim.learning, which is not available ({exc}); run only "
            "--methods oracle none icp colored_icp correspondence --oracle-masks"
        ) from exc
    from skilladapt.learning.pipeline import load_aligner

    kw: dict[str, Any] = {"preset": preset, "scene": scene}
    if root is not None:
        kw["root"] = Path(root)
    model_dir = learning.ensure_models(object_name, modality, **kw)
    aligner = load_aligner(model_dir) if device is None else load_aligner(model_dir, device=device)
    return aligner, learning.object_segmenter(model_dir)


def make_provider(
    preset: str = "default", root: str | Path | None = None, scene: Any = None, device: str | None = None
) -> ModelProvider:
    kw: dict[str, Any] = {"preset": preset, "root": None if root is None else str(root), "scene": scene}
    if device is not None:
        kw["device"] = device
    return functools.partial(learned_provider, **kw)


# --------------------------------------------------------------------------------------------
# building the aligner of a method for one trial
# --------------------------------------------------------------------------------------------


@dataclass
class MethodContext:
    """What a trial needs to build a method's aligner (one per worker, models cached in it)."""

    provider: ModelProvider | None
    mask_source: str = "learned"  # or "oracle"
    _models: dict[tuple[str, str], tuple[Aligner, SegmentFn]] | None = None

    def models(self, object_name: str, modality: str) -> tuple[Aligner, SegmentFn]:
        if self._models is None:
            self._models = {}
        key = (object_name, modality)
        if key not in self._models:
            if self.provider is None:
                raise InvalidInputError(
                    f"no model provider: cannot build the learned {modality} aligner of {object_name!r}"
                )
            self._models[key] = self.provider(object_name, modality)
        return self._models[key]


def build_aligner(method: str, world: Any, camera: Any, ctx: MethodContext, *, seed: int = 0) -> Aligner:
    """A fresh aligner of ``method`` for one trial in ``world`` (baselines keep the first grasp they see
    as their reference, so each trial needs its own)."""
    obj = world.obj.name
    if method == "none":
        return FixedAligner(se3.identity())
    if method == "oracle":
        return ApparentOracleAligner(world)
    if method in LEARNED:
        return ctx.models(obj, method)[0]
    if method in BASELINES:
        from skilladapt.baselines import RegistrationAligner
        from skilladapt.baselines.aligners import Method as RegistrationMethod
        from skilladapt.sim.oracle import Oracle

        oracle = Oracle(world, camera)
        segment: SegmentFn
        if ctx.mask_source == "oracle":

            def segment(frame: Frame) -> NDArray[np.bool_]:
                return oracle.masks()["object"]
        else:
            segment = ctx.models(obj, "rgb")[1]
        return RegistrationAligner(
            cast(RegistrationMethod, method),
            K=oracle.K(),
            T_world_cam=oracle.T_world_cam(),
            segment=segment,
            R_world_eef=world.T_world_ref,
            budget_s=BUDGET_S,
            seed=seed,
        )
    raise InvalidInputError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")

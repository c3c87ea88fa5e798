"""The paper's baselines as :class:`skilladapt.adaptation.aligner.Aligner` s, with the same servoing budget.

A :class:`RegistrationAligner` keeps the first grasp it sees as its reference: at the reference
pose it stores that view (segmented RGB-D). Any later grasp is aligned by visual servoing on
registration: register the current segmented view onto the stored one (``P_ref ≈ T_cam · P_now``),
turn that camera-frame motion of the object into a world motion ``W = T_world_cam · T_cam ·
T_world_cam⁻¹`` (the calibration the paper gave its baselines), move the EEF by it, and repeat until
the step is small or the time budget is spent. ``X = R_world_eef⁻¹ · T_world_eef(final)`` then
aligns the grasp to the first one, so ``C = S_X⁻¹ · D_X`` holds as for the learned aligner.

As a user of ICP runs it: the segmented points are first cropped to the working volume (a box of
half-sizes ``working_volume_half_m`` around the reference EEF pose, in its axes: where the held
object can be) and cleaned by statistical outlier removal (``outlier_neighbors``,
``outlier_std_ratio``; Open3D's defaults of its tutorial, 20 and 2.0); the correspondence method
drops matches outside the same volume. Pass ``None`` to skip either step. Registration errors of
any kind (too few points, Open3D's or OpenCV's exceptions) are raised as
:class:`~skilladapt.errors.AlignmentError`, so the experiments score them like every other
method's failed alignment.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from skilladapt.adaptation.aligner import Alignment
from skilladapt.baselines.registration import (
    Cloud,
    WorkingVolume,
    check_intrinsics,
    colored_icp,
    correspondence_registration,
    crop,
    depth_to_cloud,
    icp,
    remove_statistical_outliers,
)
from skilladapt.errors import AlignmentError, InvalidInputError, SkillAdaptError
from skilladapt.geometry import se3
from skilladapt.protocols import Camera, Frame, Robot
from skilladapt.types import F64

log = logging.getLogger(__name__)
Method = Literal["icp", "colored_icp", "correspondence"]
Segmenter = Callable[[Frame], NDArray[np.bool_]]


class RegistrationAligner:
    """ICP, coloured ICP or feature correspondences, servoed (paper appendix II-B)."""

    def __init__(
        self,
        method: Method,
        *,
        K: F64,
        T_world_cam: F64,
        segment: Segmenter,
        R_world_eef: F64,
        budget_s: float = 5.0,
        max_steps: int = 20,
        stop_translation_m: float = 2e-4,
        stop_rotation_rad: float = np.radians(0.1),
        max_step_translation_m: float = 0.05,
        max_step_rotation_rad: float = np.radians(30),
        working_volume_half_m: tuple[float, float, float] | None = (0.3, 0.3, 0.3),
        outlier_neighbors: int | None = 20,
        outlier_std_ratio: float = 2.0,
        seed: int = 0,
    ) -> None:
        if method not in ("icp", "colored_icp", "correspondence"):
            raise InvalidInputError(f"method must be 'icp', 'colored_icp' or 'correspondence'; got {method!r}")
        self.method = method
        self.K = check_intrinsics(K)
        self.T_world_cam = se3.check_rigid(T_world_cam, "T_world_cam")
        self.segment = segment
        self.R_world_eef = se3.check_rigid(R_world_eef, "R_world_eef")
        self.budget_s = float(budget_s)
        self.max_steps = int(max_steps)
        self.stop_translation_m = stop_translation_m
        self.stop_rotation_rad = stop_rotation_rad
        self.max_step_translation_m = max_step_translation_m
        self.max_step_rotation_rad = max_step_rotation_rad
        self.rng = np.random.default_rng(seed)
        self.volume = (
            None
            if working_volume_half_m is None
            else WorkingVolume.around(self.R_world_eef, self.T_world_cam, working_volume_half_m)
        )
        if outlier_neighbors is not None and int(outlier_neighbors) < 1:
            raise InvalidInputError(f"outlier_neighbors must be >= 1 or None; got {outlier_neighbors!r}")
        self.outlier_neighbors = outlier_neighbors
        self.outlier_std_ratio = float(outlier_std_ratio)
        #: point counts of the last cloud: ``segmented``, ``in_volume``, ``kept`` (after outlier removal)
        self.last_cloud_sizes: dict[str, int] = {}
        self.reference: tuple[Frame, NDArray[np.bool_]] | None = None

    # ------------------------------------------------------------------ registration
    def _cloud(self, frame: Frame, mask: NDArray[np.bool_]) -> Cloud:
        if frame.depth is None:
            raise InvalidInputError(f"the {self.method} baseline needs depth; the camera gave none")
        cloud = depth_to_cloud(frame.depth, self.K, mask, frame.rgb)
        sizes = {"segmented": len(cloud)}
        if self.volume is not None:
            cloud = crop(cloud, self.volume)
            if len(cloud) == 0 and sizes["segmented"] > 0:
                raise AlignmentError(
                    f"none of the {sizes['segmented']} segmented points lies in the working volume "
                    f"(half-sizes {self.volume.half_extent_m} m around the reference EEF pose)"
                )
        sizes["in_volume"] = len(cloud)
        if self.outlier_neighbors is not None:
            cloud = remove_statistical_outliers(cloud, self.outlier_neighbors, self.outlier_std_ratio)
        sizes["kept"] = len(cloud)
        self.last_cloud_sizes = sizes
        return cloud

    def register(self, frame: Frame, mask: NDArray[np.bool_]) -> F64:
        """``T_cam`` moving the object as seen in ``frame`` onto the stored reference view."""
        if self.reference is None:
            raise AlignmentError("no reference view stored; align once at the reference grasp first")
        ref_frame, ref_mask = self.reference
        if self.method == "correspondence":
            if frame.rgb is None or ref_frame.rgb is None or frame.depth is None or ref_frame.depth is None:
                raise InvalidInputError("the correspondence baseline needs RGB and depth")
            T, _ = correspondence_registration(
                frame.rgb,
                frame.depth,
                mask,
                ref_frame.rgb,
                ref_frame.depth,
                ref_mask,
                self.K,
                rng=self.rng,
                volume=self.volume,
            )
            return T
        tgt = self._cloud(ref_frame, ref_mask)
        src = self._cloud(frame, mask)  # second, so last_cloud_sizes describes the current view
        # initialise with the centroid shift: ICP's basin is narrow for large grasp changes
        init = se3.make(np.eye(3), tgt.points.mean(axis=0) - src.points.mean(axis=0)) if len(src) and len(tgt) else None
        fn = icp if self.method == "icp" else colored_icp
        try:
            T, _ = fn(src, tgt, init=init)
        except (RuntimeError, ValueError, np.linalg.LinAlgError) as exc:
            if isinstance(exc, SkillAdaptError):
                raise
            raise AlignmentError(f"{self.method} failed: {type(exc).__name__}: {exc}"[:300]) from exc
        return T

    # ------------------------------------------------------------------ aligner
    def _clamp(self, V: F64) -> F64:
        xi = se3.log(V)
        t, w = float(np.linalg.norm(xi[:3])), float(np.linalg.norm(xi[3:]))
        s = min(1.0, self.max_step_translation_m / max(t, 1e-12), self.max_step_rotation_rad / max(w, 1e-12))
        return se3.exp(xi * s)

    def align(self, robot: Robot, camera: Camera) -> Alignment:
        robot.move_eef_to(self.R_world_eef)
        frame = camera.capture()
        mask = np.asarray(self.segment(frame), dtype=bool)
        if self.reference is None:
            self.reference = (frame, mask)
            return Alignment(np.eye(4), 1.0, {"aligner": self.method, "reference": "stored"})
        t0 = robot.now()
        steps = 0
        converged = False
        while steps < self.max_steps and robot.now() - t0 < self.budget_s:
            T_cam = self.register(frame, mask)
            W = self.T_world_cam @ T_cam @ se3.inverse(self.T_world_cam)
            T_world_eef = robot.eef_pose()
            V = self._clamp(se3.inverse(T_world_eef) @ W @ T_world_eef)  # EEF-frame step
            robot.move_eef_to(T_world_eef @ V)
            steps += 1
            xi = se3.log(V)
            if np.linalg.norm(xi[:3]) < self.stop_translation_m and np.linalg.norm(xi[3:]) < self.stop_rotation_rad:
                converged = True
                break
            frame = camera.capture()
            mask = np.asarray(self.segment(frame), dtype=bool)
        X = se3.inverse(self.R_world_eef) @ robot.eef_pose()
        info: dict[str, object] = {
            "aligner": self.method,
            "steps": steps,
            "converged": converged,
            "time_s": robot.now() - t0,
        }
        for k, v in self.last_cloud_sizes.items():  # the last registered cloud (ICP methods)
            info[f"points_{k}"] = v
        log.info("%s alignment: %s", self.method, info)
        return Alignment(X, 1.0, info)

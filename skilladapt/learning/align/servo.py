"""Visual servoing with the alignment networks (paper §I-E, eq. 9, Algorithms 2-3).

With the EEF at ``T_world_eef(t)`` let ``P_t = R_world_eef⁻¹ · T_world_eef(t)`` (pose relative to
the reference pose) and ``p_t`` the network's prediction on the live segmented image. The image at
time t equals an image at the reference pose with grasp ``P_t · D_eef_obj``, so
``p_t = R_eef_obj · D_eef_obj⁻¹ · P_t⁻¹`` and the goal is ``X = p_t · P_t``. Eq. 9 applies the
EEF-frame step ``V_t = P_t⁻¹ · p_t · P_t`` (the goal estimate ``p_t · P_t`` first clipped per axis
to ``clip_scale`` × the coarse range, where the true goal lies by assumption; damped by ``gain``,
clipped to ``max_step_*``); when the EEF reaches ``R · X``, ``p_t`` becomes the identity.

The coarse model f runs first, the fine model g once f's step is small (or after half the time
budget, measured on ``robot.now()``); it stops when g's step stays below the tolerances for
``converge_steps`` steps, or at the time budget. The result is ``X = R⁻¹ · T_world_eef(Λ)``
corrected by the mean of the last few steps' predictions (``final="estimate"``, default; it
removes what damping left) or the bare pose (``final="pose"``, the paper's).

Divergence — the goal estimate outside ``diverge_range_scale`` × the range for ``diverge_steps`` steps, the
step growing for ``diverge_steps`` steps in a row beyond the first one of the
phase times ``diverge_factor``, ``P_t`` leaving the workspace (``workspace_scale`` × the coarse
range, at least ``workspace_floor_*``), or the object lost (segmented area below
``min_area_frac`` of the reference's) — stops the robot (one hold
command at its current pose) and raises :class:`AlignmentError`. The servo also watches how far
the arm is from the pose it last commanded (``info["follow_mm"]`` / ``["follow_deg"]``, the most
over the servo); when the EEF leaves the workspace farther than ``follow_tol_*`` from it (``command="move"``), the
message says the arm did not follow (blocked, at a joint limit, or changing IK branch) rather than
blame the estimates.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, replace
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from skilladapt.adaptation.aligner import Alignment
from skilladapt.errors import AlignmentError, InvalidInputError, UnreachablePoseError
from skilladapt.geometry import se3
from skilladapt.learning.align.model import AlignmentModel
from skilladapt.learning.align.variants import ServoModels as ServoModels  # re-exported
from skilladapt.learning.align.variants import ServoVariant as ServoVariant  # re-exported
from skilladapt.learning.confidence import ConfidenceModel
from skilladapt.learning.ranges import Ranges
from skilladapt.learning.segment.train import Segmenter
from skilladapt.protocols import Camera, Frame, Robot
from skilladapt.types import F64


@dataclass
class ServoConfig:
    time_budget_s: float = 5.0
    coarse_fraction: float = 0.5  # of the budget, at most, for f
    gain: float = 0.6
    max_step_m: float = 0.02
    max_step_rad: float = float(np.deg2rad(8.0))
    switch_tol_m: float = 0.006  # f's step below this -> g
    switch_tol_rad: float = float(np.deg2rad(3.0))
    tol_m: float = 0.0015
    tol_rad: float = float(np.deg2rad(0.6))
    converge_steps: int = 3
    average_last: int = 4
    final: str = "estimate"  # or "pose"
    command: str = "move"  # "move": move_eef_to each step; "servo": one servo_eef cycle per step
    clip_scale: float = 1.1  # goal estimates are clipped to this x the coarse range
    diverge_range_scale: float = 1.6  # an estimate beyond this x the range counts towards divergence
    workspace_scale: float = 1.5  # x the coarse model's range, per axis ...
    workspace_floor_m: float = 0.02  # ... but at least this much
    workspace_floor_rad: float = float(np.deg2rad(10.0))
    min_area_frac: float = 0.25
    diverge_factor: float = 3.0
    diverge_steps: int = 6
    max_iterations: int = 500
    # a move settles within this of its target (measured on the simulated Sawyer: at most 6.4 mm /
    # 0.8° after a 0.25 s servo move); an arm farther from the last commanded pose was blocked (a
    # contact), stopped at a joint limit or changed IK branch, which a stop's message then names
    follow_tol_m: float = 0.015
    follow_tol_rad: float = float(np.deg2rad(3.0))
    # training always hides the object where the EEF is at the reference pose (augment step 1); while
    # servoing the EEF is elsewhere, so hide the same pixels in the live mask (no unseen pixels)
    mask_reference_eef: bool = False  # measured: helps the regrasp protocol, hurts the emulated one
    # test-time augmentation by motion: after the loop, g is applied at ``dither`` small known EEF
    # offsets (uniform in ±dither_m / ±dither_rad per axis, a fixed pattern) around the final pose;
    # X = p · P holds at every pose, so the estimates there are averaged with the last ones. Each
    # visit takes at most ``dither_step_s`` of robot time, reserved from the time budget.
    dither: int = 0
    dither_m: float = 0.003
    dither_rad: float = float(np.deg2rad(1.5))
    dither_step_s: float = 0.12


#: ``align``'s default ``grasp_family``: the aligner's own (``VisualServoAligner.grasp_family``)
DECLARED: Any = object()


def _step_size(V: F64) -> tuple[float, float]:
    return float(np.linalg.norm(V[:3, 3])), float(se3.geodesic_angle(V[:3, :3]))


def _damped(V: F64, gain: float, max_m: float, max_rad: float) -> F64:
    """``exp(s · log V)`` with ``s = gain``, reduced so the step respects the limits."""
    xi = se3.log(V)
    s = gain
    nv, nw = np.linalg.norm(xi[:3]) * s, np.linalg.norm(xi[3:]) * s
    if nv > max_m:
        s *= max_m / nv
    nw = np.linalg.norm(xi[3:]) * s
    if nw > max_rad:
        s *= max_rad / nw
    return se3.exp(xi * s)


def _mean_pose(Ts: list[F64]) -> F64:
    """Mean of nearby poses in the tangent space of the last one."""
    base = Ts[-1]
    xi = np.mean([se3.log(se3.inverse(base) @ T) for T in Ts], axis=0)
    return base @ se3.exp(xi)


def _grown(region: NDArray[np.bool_] | None, shape: tuple[int, ...]) -> NDArray[np.bool_]:
    """``region`` grown by 4 % of the image side (all False when None or of another shape)."""
    if region is None or region.shape != shape:
        return np.zeros(shape, bool)
    k = max(3, 2 * round(0.04 * max(shape)) + 1)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
    return cv2.dilate(region.astype(np.uint8), kernel).astype(bool)


def _mask_miss(ref: NDArray[np.bool_], mask: NDArray[np.bool_], keep: NDArray[np.bool_]) -> float:
    """1 − IoU of two masks within ``keep`` (0 when both are empty there)."""
    a, b = ref & keep, mask & keep
    union = int((a | b).sum())
    return 1.0 - (float((a & b).sum()) / union if union else 1.0)


class VisualServoAligner:
    """:class:`skilladapt.adaptation.aligner.Aligner` from a segmenter and the f / g alignment models.

    It has every optional capability of :mod:`skilladapt.adaptation.aligner`: ``R_world_eef``,
    ``correction_bounds``, ``camera_reference`` (set by ``load_aligner`` when the models carry a
    reference view), ``grasp_family`` (set by ``load_aligner`` when one is declared with the models)
    and ``align(..., start_offset=...)`` (``accepts_start_offset``)."""

    #: :class:`skilladapt.adaptation.aligner.RestartableAligner`: ``align`` takes ``start_offset``
    accepts_start_offset = True
    #: :class:`skilladapt.adaptation.aligner.FamilyAwareAligner`: ``align`` takes ``grasp_family``
    accepts_grasp_family = True

    def __init__(
        self,
        segmenter: Segmenter,
        coarse: AlignmentModel,
        fine: AlignmentModel | None = None,
        config: ServoConfig | None = None,
        reference_area_px: float | None = None,
        eef_reference_mask: NDArray[np.bool_] | None = None,
        object_reference_mask: NDArray[np.bool_] | None = None,
        confidence_model: ConfidenceModel | None = None,
        reference_depth_m: float | None = None,
        eef_segmenter: Segmenter | None = None,
    ) -> None:
        self.segmenter = segmenter
        self.eef_segmenter = eef_segmenter  # the live view's gripper, for ref_mask_miss
        self.reference_depth_m = None if reference_depth_m is None else float(reference_depth_m)
        self.object_reference_mask = None if object_reference_mask is None else np.asarray(object_reference_mask, bool)
        self.confidence_model = confidence_model or ConfidenceModel()
        self.eef_reference_mask = None if eef_reference_mask is None else np.asarray(eef_reference_mask, bool)
        self.coarse = coarse
        self.fine = fine
        self.config = config or ServoConfig()
        self.R_world_eef = coarse.R_world_eef.copy()
        self.reference_area_px = reference_area_px
        self.camera_reference: Any = None  # a CameraReference stored with the models (load_aligner)
        self.grasp_family: Any = None  # a PlanarGrasps declared with the models (load_aligner)
        ws = coarse.ranges.scaled(self.config.workspace_scale)
        fm, fr = self.config.workspace_floor_m, self.config.workspace_floor_rad
        self.workspace = Ranges(
            tuple(max(v, fm) for v in ws.translation_m),  # type: ignore[arg-type]
            tuple(max(v, fr) for v in ws.rotation_rad),  # type: ignore[arg-type]
        )

    @property
    def servo_models(self) -> ServoModels:
        """The models it servos with: f then g, or f alone."""
        return ServoModels.F_G if self.fine is not None else ServoModels.F

    @property
    def correction_bounds(self) -> Any:
        """The range of corrective transforms ``C = S_X⁻¹ · D_X`` this aligner can produce
        (:class:`skilladapt.safety.CorrectionBounds`): each of ``S_X`` and ``D_X`` is clipped to
        ``clip_scale`` × the coarse model's trained range, so per axis ``|t_i(C)| <= 2·‖t_max‖`` and
        ``|r_i(C)| <= 2·‖r_max‖`` (translation m, rotation-vector rad; a rotation moves a translation
        between axes, so the bound is on the norm)."""
        from skilladapt.safety import CorrectionBounds

        r = self.coarse.ranges
        s = 2.0 * self.config.clip_scale
        return CorrectionBounds(s * float(np.linalg.norm(r.translation_m)), s * float(np.linalg.norm(r.rotation_rad)))

    def with_time_budget(self, seconds: float) -> VisualServoAligner:
        """A copy that servos for ``seconds`` of robot time (the models are shared, not copied)."""
        if not (np.isfinite(seconds) and seconds > 0):
            raise InvalidInputError(f"a servo time budget must be > 0 s; got {seconds}")
        out = copy.copy(self)
        out.config = replace(self.config, time_budget_s=float(seconds))
        return out

    # ---------------------------------------------------------------------------------------
    def _clip_to_range(self, X: F64, prior: F64 | None = None) -> F64:
        """``X`` clipped per axis to ``clip_scale`` × the coarse range, centred on ``prior`` when
        given (the box holds ``X · prior⁻¹``: the object's apparent displacement at the prior)."""
        r = self.coarse.ranges
        lim = np.concatenate([r.translation_m, r.rotation_rad]) * self.config.clip_scale
        if prior is None:
            return se3.from_xyz_rotvec(np.clip(se3.to_xyz_rotvec(X), -lim, lim))
        v = se3.to_xyz_rotvec(X @ se3.inverse(prior))
        return se3.from_xyz_rotvec(np.clip(v, -lim, lim)) @ prior

    def _inside(self, X: F64, scale: float, prior: F64 | None = None) -> bool:
        N = X if prior is None else X @ se3.inverse(prior)
        return bool(self.coarse.ranges.contains(N[None], margin=scale)[0])

    def predict(self, frame: Frame, model: AlignmentModel) -> tuple[F64, float]:
        """(p_t, segmented object area in px) for one frame."""
        p, mask = self._predict_masked(frame, model)
        return p, float(mask.sum())

    def _predict_masked(self, frame: Frame, model: AlignmentModel) -> tuple[F64, NDArray[np.bool_]]:
        mask = self.segmenter.predict(frame)
        e = self.eef_reference_mask
        inp = mask & ~e if self.config.mask_reference_eef and e is not None and e.shape == mask.shape else mask
        return model.predict(frame, inp), mask

    def signals(
        self, robot: Robot, camera: Camera, X: F64, ref_area: float | None, prior: F64 | None = None
    ) -> dict[str, float]:
        """The confidence signals of an answer ``X`` with the EEF at its final pose
        (:mod:`skilladapt.learning.confidence`): one more frame, segmented, through f."""
        frame = camera.capture()
        P = se3.inverse(self.R_world_eef) @ robot.eef_pose()
        p_f, mask = self._predict_masked(frame, self.coarse)
        out: dict[str, float] = {}
        if self.fine is not None:
            E = se3.inverse(X) @ self._clip_to_range(p_f @ P, prior)
            out["fg_mm"] = float(np.linalg.norm(E[:3, 3]) * 1000)
            out["fg_deg"] = float(np.rad2deg(se3.geodesic_angle(E[:3, :3])))
        area = float(mask.sum())
        if ref_area:
            out["area_dev"] = float(abs(np.log(max(area, 1.0) / max(ref_area, 1.0))))
        ref = self.object_reference_mask
        if ref is not None and ref.shape == mask.shape:
            # the fingers hide other parts of the object under another grasp: compare away from the
            # gripper as each view shows it
            out["ref_mask_miss"] = _mask_miss(ref, mask, ~self._gripper_region(frame, mask))
        if frame.depth is not None and self.reference_depth_m is not None:
            # once aligned the object is as far from the camera as in the reference view: an error
            # along the line of sight, which barely changes the image, shows here (the median depth
            # of the segmented object, as pipeline.reference_depth measured the reference)
            d = np.asarray(frame.depth, np.float64)[mask]
            d = d[np.isfinite(d) & (d > 0)]
            out["depth_dev_mm"] = float(abs(np.median(d) - self.reference_depth_m) * 1000) if d.size else float("inf")
        return out

    def _gripper_region(self, frame: Frame, mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """Where the gripper shows, in the reference frame or in ``frame``, grown by 4 % of the image
        side: each view's EEF mask less its object mask (``mask``, the object in ``frame``). The EEF
        segmenter marks the tool it holds as well, so its mask alone would hide the object; the live
        view's needs ``eef_segmenter`` (without one only the reference view's is left out)."""
        shape = mask.shape
        region = np.zeros(shape, bool)
        e, ref = self.eef_reference_mask, self.object_reference_mask
        if e is not None and e.shape == shape:
            region |= e & ~ref if ref is not None and ref.shape == shape else e
        if self.eef_segmenter is not None:
            live = self.eef_segmenter.predict(frame)
            if live.shape == shape:
                region |= live & ~mask
        return _grown(region, shape)

    def _stop(self, robot: Robot, why: str, info: dict[str, Any]) -> AlignmentError:
        try:
            robot.servo_eef(robot.eef_pose())  # hold where it is
        except Exception as e:
            why += f" (and the hold command failed: {e})"
        info["failure"] = why
        return AlignmentError(f"visual servoing stopped: {why}")

    def _dither(
        self, robot: Robot, camera: Camera, T_end: F64, model: AlignmentModel, R_inv: F64, prior: F64 | None
    ) -> list[F64]:
        cfg = self.config
        rng = np.random.default_rng(12345)
        out: list[F64] = []
        for _ in range(cfg.dither):
            O = se3.random_uniform_box(rng, [cfg.dither_m] * 3, [cfg.dither_rad] * 3)
            try:
                robot.move_eef_to(T_end @ O, max_duration_s=max(robot.control_dt, cfg.dither_step_s))
            except UnreachablePoseError:
                continue
            p, _ = self.predict(camera.capture(), model)
            out.append(self._clip_to_range(p @ (R_inv @ robot.eef_pose()), prior))
        return out

    def align(
        self,
        robot: Robot,
        camera: Camera,
        *,
        start_offset: Any = None,
        prior: F64 | None = None,
        grasp_family: Any = DECLARED,
    ) -> Alignment:
        """Servo to the alignment; ``start_offset`` (x, y, z m, rotation vector rad in the EEF
        frame, or a 4x4) starts from another pose near the reference (asking again: the network
        sees other views).

        ``grasp_family`` (a :class:`~skilladapt.geometry.grasp_family.PlanarGrasps`, None, or by
        default the aligner's own ``grasp_family``): every goal estimate (and ``prior``) is
        projected onto it before the step, so the EEF moves only within the family and the answer
        is a member; without one the servo also chases what the family rules out (for RGB, the
        displacement along the line of sight, which it barely sees) and may leave its workspace.

        ``prior`` (4x4): an estimate of the goal ``X`` from another aligner (the coarse stage of a
        :class:`~skilladapt.learning.align.cascade.CascadeAligner`). The servo then starts at
        ``R · prior`` (times ``start_offset``), and the goal clip, the divergence test and the
        workspace are centred on it: these models need the object's apparent displacement, not
        ``X`` itself, inside their trained range."""
        cfg = self.config
        R = self.R_world_eef
        R_inv = se3.inverse(R)
        family = self.grasp_family if grasp_family is DECLARED else grasp_family

        def within(X: F64) -> F64:
            return X if family is None else family.project(X)

        if prior is not None:
            prior = within(se3.check_rigid(np.asarray(prior, dtype=np.float64), "prior"))
        start = R if prior is None else R @ prior
        if start_offset is None:
            robot.move_eef_to(start)
        else:
            O = np.asarray(start_offset, dtype=np.float64)
            O = se3.check_rigid(O, "start_offset") if O.shape == (4, 4) else se3.from_xyz_rotvec(O)
            robot.move_eef_to(start @ O)
        t0 = robot.now()
        wall0 = time.perf_counter()
        model = self.coarse
        phase = "coarse"
        phase_first: float | None = None
        growing = 0
        outside = 0
        last_size = np.inf
        converged_for = 0
        estimates: list[F64] = []
        history: list[dict[str, float]] = []
        info: dict[str, Any] = {"aligner": "visual-servo"}
        ref_area = self.reference_area_px
        it = 0
        converged = False
        dither_model = self.fine if self.fine is not None else self.coarse
        commanded: F64 | None = None  # the pose the last step asked for
        follow = (0.0, 0.0)  # the arm's distance from it (m, rad), at this step ...
        follow_most = (0.0, 0.0)  # ... and the most over the servo
        info.update(follow_mm=0.0, follow_deg=0.0)
        loop_budget = cfg.time_budget_s - (cfg.dither * cfg.dither_step_s if cfg.dither > 0 else 0.0)
        for it in range(cfg.max_iterations):  # noqa: B007 - reported below
            elapsed = robot.now() - t0
            if elapsed >= loop_budget:
                break
            if phase == "coarse" and self.fine is not None and elapsed >= cfg.coarse_fraction * cfg.time_budget_s:
                model, phase, phase_first, growing, last_size = self.fine, "fine", None, 0, np.inf
            T = robot.eef_pose()
            if commanded is not None:
                follow = se3.pose_distance(commanded, T)
                follow_most = (max(follow_most[0], follow[0]), max(follow_most[1], follow[1]))
                info.update(follow_mm=round(1e3 * follow_most[0], 3), follow_deg=round(np.rad2deg(follow_most[1]), 3))
            P = R_inv @ T
            if not self.workspace.contains((P if prior is None else P @ se3.inverse(prior))[None])[0]:
                why = f"the EEF left the servo workspace (P_t = {se3.to_xyz_rotvec(P).round(3)})"
                if cfg.command == "move" and (follow[0] > cfg.follow_tol_m or follow[1] > cfg.follow_tol_rad):
                    why += (
                        f": the arm did not follow the last servo command ({1e3 * follow[0]:.1f} mm / "
                        f"{np.rad2deg(follow[1]):.1f}° from the pose it was sent to; a move settles within "
                        f"{1e3 * cfg.follow_tol_m:.0f} mm / {np.rad2deg(cfg.follow_tol_rad):.0f}°): blocked by a "
                        "contact, stopped at a joint limit, or changing IK branch"
                    )
                raise self._stop(robot, why, info)
            frame = camera.capture()
            p, area = self.predict(frame, model)
            if ref_area is None:
                ref_area = area
            if area < cfg.min_area_frac * max(ref_area, 1.0):
                raise self._stop(
                    robot, f"the object was lost (segmented area {area:.0f} px, reference {ref_area:.0f} px)", info
                )
            # eq. 9: V = P⁻¹ · p · P = P⁻¹ · X_est. The goal X lies in the trained range by
            # assumption, so the estimate is clipped to it (per axis) before stepping.
            X_raw = p @ P
            X_est = within(self._clip_to_range(X_raw, prior))
            V = se3.inverse(P) @ X_est
            far = not self._inside(within(X_raw), cfg.diverge_range_scale, prior)  # off the family: not an answer
            outside = outside + 1 if far else 0
            if outside >= cfg.diverge_steps:
                raise self._stop(
                    robot,
                    f"the predicted goal stayed outside the trained range for {outside} steps "
                    f"({se3.to_xyz_rotvec(X_raw).round(3)})",
                    info,
                )
            estimates.append(X_est)
            dm, dr = _step_size(V)
            size = dm / cfg.tol_m + dr / cfg.tol_rad
            history.append(
                {
                    "t": round(elapsed, 4),
                    "phase": float(phase == "fine"),
                    "step_mm": dm * 1000,
                    "step_deg": float(np.rad2deg(dr)),
                }
            )
            if phase_first is None:
                phase_first = size
            growing = growing + 1 if size > last_size else 0
            last_size = size
            if growing >= cfg.diverge_steps and size > cfg.diverge_factor * max(phase_first, 1.0):
                raise self._stop(
                    robot, f"the predicted correction kept growing ({dm * 1000:.1f} mm, {np.rad2deg(dr):.1f}°)", info
                )
            if phase == "coarse" and self.fine is not None and dm < cfg.switch_tol_m and dr < cfg.switch_tol_rad:
                model, phase, phase_first, growing, last_size = self.fine, "fine", None, 0, np.inf
                continue
            if phase == "fine" or self.fine is None:
                converged_for = converged_for + 1 if (dm < cfg.tol_m and dr < cfg.tol_rad) else 0
                if converged_for >= cfg.converge_steps:
                    converged = True
                    break
            step = _damped(V, cfg.gain, cfg.max_step_m, cfg.max_step_rad)
            target = commanded = T @ step
            try:
                if cfg.command == "servo":
                    robot.servo_eef(target)
                else:
                    robot.move_eef_to(target, max_duration_s=max(robot.control_dt, 0.25))
            except UnreachablePoseError as e:
                raise self._stop(robot, f"the robot cannot reach the next servo pose: {e}", info) from e
        T_end = robot.eef_pose()
        X_pose = R_inv @ T_end
        recent = estimates[-cfg.average_last :] if estimates else [X_pose]
        if cfg.dither > 0 and estimates:
            recent = recent + self._dither(robot, camera, T_end, dither_model, R_inv, prior)
        X = within(X_pose if cfg.final == "pose" else se3.project_to_se3(_mean_pose(recent)))
        spread_m = float(np.mean([np.linalg.norm((se3.inverse(X) @ E)[:3, 3]) for E in recent]))
        spread_r = float(np.mean([se3.geodesic_angle((se3.inverse(X) @ E)[:3, :3]) for E in recent]))
        signals = {"spread_mm": spread_m * 1000, "spread_deg": float(np.rad2deg(spread_r))}
        signals.update(self.signals(robot, camera, X, ref_area, prior))
        conf, flags = self.confidence_model.score(signals)
        info.update(
            iterations=it + 1,
            converged=converged,
            phase=phase,
            robot_seconds=round(robot.now() - t0, 4),
            wall_seconds=round(time.perf_counter() - wall0, 4),
            residual_mm=round(spread_m * 1000, 3),
            residual_deg=round(float(np.rad2deg(spread_r)), 3),
            X_pose=X_pose.tolist(),
            history=history[-100:],
            signals={k: round(v, 4) for k, v in signals.items()},
            flags=flags,
            confidence_model=self.confidence_model.source,
        )
        return Alignment(X_eef=X, confidence=conf, info=info)

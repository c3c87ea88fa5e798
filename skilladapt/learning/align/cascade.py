"""A cascade over grasp ranges: a wide-range model brings the grasp into a narrow model's range.

Models trained over a wide range of grasp changes (``wide`` preset: up to 90°) cover every grasp a
skill may meet but are less precise than models trained over a narrow one (``default``: ±45°); the
narrow ones are precise but cannot start from a grasp outside their range. A
:class:`CascadeAligner` runs both, with nothing for the user to choose:

1. the *outer* (wide) aligner servos with its coarse model f alone, from the reference pose, until
   f's steps fall below its own switch tolerances (it has brought the grasp near the goal) or its
   share of the budget (``outer_budget_s``, robot seconds) is spent; its answer is the *prior*;
2. the *inner* (narrow) aligner servos from ``R · prior`` with its own models (f then g as
   calibrated), its goal clip, divergence test and workspace centred on the prior
   (:meth:`VisualServoAligner.align`'s ``prior``): its models need the object's apparent
   displacement at the current pose, not the grasp change itself, inside their trained range. It
   gets what is left of the total budget (``time_budget_s``), at most ``inner_budget_s`` (default:
   its own configured budget).

The answer is the inner aligner's, with its confidence, judged by the cascade's own calibration
when it has one (:func:`skilladapt.learning.calibration.calibrate_cascade`: the members' are
calibrated on grasps near the reference only). If the inner stage fails (an
:class:`~skilladapt.errors.AlignmentError`: object lost, divergence) the outer stage's answer is
returned, with the failure in ``info["inner_failure"]``; an outer failure is raised as it is.
"""

from __future__ import annotations

import copy
from dataclasses import replace
from typing import Any

import numpy as np

from skilladapt.adaptation.aligner import Alignment
from skilladapt.errors import AlignmentError, InvalidInputError
from skilladapt.learning.align.servo import DECLARED, VisualServoAligner
from skilladapt.learning.confidence import ConfidenceModel
from skilladapt.protocols import Camera, Robot


class CascadeAligner:
    """:class:`~skilladapt.adaptation.aligner.Aligner`: ``outer`` (wide range, f alone) then
    ``inner`` (narrow range, from the outer's estimate). Both must share the reference pose.

    Capabilities (:mod:`skilladapt.adaptation.aligner`): ``R_world_eef``, ``correction_bounds`` (the
    outer's: the cascade can answer anywhere in the outer's range), ``camera_reference`` (the
    inner's, else the outer's), ``grasp_family`` (the cascade directory's, set by ``load_aligner``),
    restartable (``start_offset`` starts the outer stage elsewhere), family-aware (``grasp_family``:
    both stages servo within it; by default the cascade's own)."""

    accepts_start_offset = True
    accepts_grasp_family = True

    def __init__(
        self,
        outer: VisualServoAligner,
        inner: VisualServoAligner,
        *,
        time_budget_s: float = 5.0,
        outer_budget_s: float = 2.0,
        inner_budget_s: float | None = None,
        confidence_model: ConfidenceModel | None = None,
    ) -> None:
        if not np.allclose(outer.R_world_eef, inner.R_world_eef, atol=1e-6):
            raise InvalidInputError(
                "a cascade's two model sets must share the reference pose R_world_eef; they differ "
                f"(outer {np.round(outer.R_world_eef[:3, 3], 4)}, inner {np.round(inner.R_world_eef[:3, 3], 4)})"
            )
        if not (np.isfinite(time_budget_s) and np.isfinite(outer_budget_s) and 0 < outer_budget_s < time_budget_s):
            raise InvalidInputError(
                f"a cascade needs 0 < outer_budget_s < time_budget_s; got {outer_budget_s} and {time_budget_s}"
            )
        oc = outer.config
        # f alone, done once its steps are as small as the point where it would hand over to g
        # (a shallow copy: the models, masks and camera reference are shared with ``outer``)
        self.outer = copy.copy(outer)
        self.outer.fine = None
        self.outer.config = replace(
            oc, time_budget_s=float(outer_budget_s), tol_m=oc.switch_tol_m, tol_rad=oc.switch_tol_rad, dither=0
        )
        self.inner = inner
        self.time_budget_s = float(time_budget_s)
        self.outer_budget_s = float(outer_budget_s)
        if inner_budget_s is not None and not (np.isfinite(inner_budget_s) and inner_budget_s > 0):
            raise InvalidInputError(f"a cascade's inner_budget_s must be > 0 (or None); got {inner_budget_s}")
        #: the inner stage's budget (default: its own configured one), cut to what the total leaves
        self.inner_budget_s = float(inner.config.time_budget_s if inner_budget_s is None else inner_budget_s)
        #: the cascade's own calibration (``calibrate_cascade``); None: the inner set's scores stand
        self.confidence_model = confidence_model
        self.R_world_eef = inner.R_world_eef.copy()
        self.camera_reference: Any = inner.camera_reference or outer.camera_reference
        self.grasp_family: Any = None  # a PlanarGrasps declared with the cascade (load_aligner)

    def with_time_budget(self, seconds: float) -> CascadeAligner:
        """A copy with a total budget of ``seconds``, each stage's share scaled alike."""
        if not (np.isfinite(seconds) and seconds > 0):
            raise InvalidInputError(f"a servo time budget must be > 0 s; got {seconds}")
        k = float(seconds) / self.time_budget_s
        out = copy.copy(self)
        out.time_budget_s, out.outer_budget_s, out.inner_budget_s = (
            float(seconds),
            self.outer_budget_s * k,
            self.inner_budget_s * k,
        )
        out.outer = self.outer.with_time_budget(self.outer_budget_s * k)
        return out

    @property
    def servo_models(self) -> str:
        """What it servos with, for reports: the wide set's f, then the inner set's models."""
        return f"wide f, then {self.inner.servo_models}"

    @property
    def correction_bounds(self) -> Any:
        return self.outer.correction_bounds

    def align(
        self, robot: Robot, camera: Camera, *, start_offset: Any = None, grasp_family: Any = DECLARED
    ) -> Alignment:
        family = self.grasp_family if grasp_family is DECLARED else grasp_family
        t0 = robot.now()
        first = self.outer.align(robot, camera, start_offset=start_offset, grasp_family=family)
        used = robot.now() - t0
        left = min(self.inner_budget_s, self.time_budget_s - used)
        info: dict[str, Any] = {
            "aligner": "cascade",
            "outer": {k: v for k, v in first.info.items() if k != "history"},
        }
        if left <= 0:
            info["inner_failure"] = "no time left after the outer stage"
            return Alignment(first.X_eef, first.confidence, {**first.info, **info})
        # a copy with the time left (the shared aligner is never mutated: thread-safe)
        try:
            second = self.inner.with_time_budget(float(left)).align(
                robot, camera, prior=first.X_eef, grasp_family=family
            )
        except AlignmentError as e:
            info["inner_failure"] = str(e)
            return Alignment(first.X_eef, first.confidence, {**first.info, **info})
        out = {**second.info, **info}
        out["robot_seconds"] = round(robot.now() - t0, 4)
        conf = second.confidence
        if self.confidence_model is not None:  # the same signals, judged by the cascade's calibration
            signals = second.info.get("signals", {})
            conf, out["flags"] = self.confidence_model.score(signals if isinstance(signals, dict) else {})
            out["confidence_model"] = self.confidence_model.source
        return Alignment(second.X_eef, conf, out)

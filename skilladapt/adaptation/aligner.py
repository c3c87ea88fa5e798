"""The Aligner protocol: what aligns the grasp the robot holds to the object's reference grasp.

An aligner looks at the grasped object through the external camera (moving the EEF as it needs)
and returns the EEF displacement ``X`` (EEF frame) that would bring the object, as grasped now,
to the pose it has under the reference grasp: ``X = R_eef_obj · current_eef_obj⁻¹``. The learned
visual-servoing aligner, the ICP and correspondence baselines and the simulator's evaluation
oracle are all aligners; :class:`skilladapt.adaptation.adapter.GraspAdapter` uses one per object.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from skilladapt.protocols import Camera, Robot


@dataclass(frozen=True)
class Alignment:
    """Result of one alignment.

    ``X_eef``: 4x4 EEF-frame displacement aligning the current grasp to the reference grasp.
    ``confidence``: in [0, 1], 1 = fully trusted (aligners without a confidence model report 1.0
    and say so in ``info``).
    ``info``: diagnostics (servo iterations, residuals, timings) — JSON-serialisable values.
    """

    X_eef: NDArray[np.float64]
    confidence: float = 1.0
    info: dict[str, object] = field(default_factory=dict)


@runtime_checkable
class Aligner(Protocol):
    """Computes the alignment of the currently held grasp to the reference grasp.

    Optional attributes the adapter and the motion-safety routes read when present:

    ``correction_bounds`` (:class:`skilladapt.safety.CorrectionBounds`)
        the range of corrective transforms ``C = S_X⁻¹ · D_X`` its models can produce from alignments
        inside their trained range: a ``C`` outside it is refused before use (the learned
        :class:`skilladapt.learning.align.servo.VisualServoAligner` exposes it).
    ``camera_reference`` (:class:`skilladapt.adaptation.camera_check.CameraReference`)
        the view its models were trained from: when present the adapter checks the camera has not
        moved before every alignment.
    """

    def align(self, robot: Robot, camera: Camera) -> Alignment:
        """Align the grasp the robot holds now. May move the robot; leaves it wherever it ends."""
        ...


class FixedAligner:
    """An aligner that returns a given displacement (tests, and rigs with an external tracker)."""

    def __init__(self, X_eef: NDArray[np.float64], confidence: float = 1.0) -> None:
        from skilladapt.geometry import se3

        self.X_eef = se3.check_rigid(X_eef, "X_eef")
        self.confidence = float(confidence)

    def align(self, robot: Robot, camera: Camera) -> Alignment:
        return Alignment(self.X_eef.copy(), self.confidence, {"aligner": "fixed"})

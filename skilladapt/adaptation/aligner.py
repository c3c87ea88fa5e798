"""The Aligner protocol: what aligns the grasp the robot holds to the object's reference grasp.

An aligner looks at the grasped object through the external camera (moving the EEF as it needs)
and returns the EEF displacement ``X`` (EEF frame) that would bring the object, as grasped now,
to the pose it has under the reference grasp: ``X = R_eef_obj · current_eef_obj⁻¹``. The learned
visual-servoing aligner, the ICP and correspondence baselines and the simulator's evaluation
oracle are all aligners; :class:`skilladapt.adaptation.adapter.GraspAdapter` uses one per object.

Besides ``align`` an aligner may offer optional capabilities, each declared by a runtime-checkable
protocol below (an attribute of that name) and read through :func:`capabilities`, never probed:

* :class:`HasReferencePose` — ``R_world_eef``, the EEF pose its models were collected at (the
  camera check views the scene from there);
* :class:`HasCorrectionBounds` — ``correction_bounds``, the range of corrections it can produce;
* :class:`HasCameraReference` — ``camera_reference``, the camera's view at collection;
* :class:`HasGraspFamily` — ``grasp_family``, the grasp family declared with its models;
* :class:`RestartableAligner` — ``accepts_start_offset = True`` and
  ``align(robot, camera, *, start_offset=None)``: it can be asked again from another EEF start pose
  (the adapter's ``realign_attempts``). An aligner whose ``align`` takes ``start_offset`` but does
  not declare the flag is not asked again;
* :class:`FamilyAwareAligner` — ``accepts_grasp_family = True`` and
  ``align(robot, camera, *, grasp_family=...)``: it searches within the grasp family it is given
  (None: no family), the one the adapter applies to the object, whatever its own ``grasp_family``
  says (the learned servo then moves the EEF only within the family).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from skilladapt.protocols import Camera, Robot

if TYPE_CHECKING:
    from skilladapt.safety import CorrectionBounds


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

    Optional capabilities the adapter and the motion-safety routes use when an aligner has them:
    :class:`HasReferencePose`, :class:`HasCorrectionBounds`, :class:`HasCameraReference`,
    :class:`HasGraspFamily`, :class:`RestartableAligner`, :class:`FamilyAwareAligner` (read with
    :func:`capabilities`).
    """

    def align(self, robot: Robot, camera: Camera) -> Alignment:
        """Align the grasp the robot holds now. May move the robot; leaves it wherever it ends."""
        ...


@runtime_checkable
class HasReferencePose(Protocol):
    """``R_world_eef`` (4x4): the EEF pose the aligner's models were collected at. Before the camera
    check the adapter moves the robot there, so the live view is taken as the reference view was."""

    R_world_eef: NDArray[np.float64]


@runtime_checkable
class HasCorrectionBounds(Protocol):
    """``correction_bounds`` (:class:`skilladapt.safety.CorrectionBounds`, or None): the range of
    corrective transforms ``C = S_X⁻¹ · D_X`` its models can produce from alignments inside their
    trained range; a ``C`` outside it is refused before use (the learned
    :class:`skilladapt.learning.align.servo.VisualServoAligner` exposes it)."""

    @property
    def correction_bounds(self) -> CorrectionBounds | None: ...


@runtime_checkable
class HasCameraReference(Protocol):
    """``camera_reference`` (:class:`skilladapt.adaptation.camera_check.CameraReference`, or None):
    the view its models were trained from; when set, the adapter checks the camera has not moved
    before every alignment."""

    camera_reference: Any


@runtime_checkable
class HasGraspFamily(Protocol):
    """``grasp_family`` (:class:`skilladapt.geometry.grasp_family.PlanarGrasps`, or None): the grasp
    family declared with its models (``grasp_family.json``); the adapter projects the object's
    alignments onto it unless the adapter is told otherwise for that object."""

    grasp_family: Any


@runtime_checkable
class RestartableAligner(Protocol):
    """An aligner that can start again from another EEF pose: ``accepts_start_offset`` is True and
    ``align`` takes ``start_offset`` (x, y, z m, rotation vector rad in the EEF frame, or a 4x4)."""

    accepts_start_offset: bool

    def align(self, robot: Robot, camera: Camera, *, start_offset: Any = None) -> Alignment: ...


@runtime_checkable
class FamilyAwareAligner(Protocol):
    """An aligner that aligns within a grasp family it is given: ``accepts_grasp_family`` is True and
    ``align`` takes ``grasp_family`` (a :class:`~skilladapt.geometry.grasp_family.PlanarGrasps` or
    None). The adapter passes the family it applies to the object, so the aligner's search and the
    adapter's projection agree (an explicit None included)."""

    accepts_grasp_family: bool

    def align(self, robot: Robot, camera: Camera, *, grasp_family: Any = None) -> Alignment: ...


@dataclass(frozen=True)
class AlignerCapabilities:
    """What an aligner offers beyond ``align`` (:func:`capabilities`); None / False where it does not."""

    reference_pose: NDArray[np.float64] | None = None
    correction_bounds: Any = None
    camera_reference: Any = None
    grasp_family: Any = None
    restartable: bool = False
    family_aware: bool = False

    def within(self, grasp_family: Any) -> dict[str, Any]:
        """The keyword arguments that have ``align`` search within ``grasp_family`` (None included):
        ``{"grasp_family": grasp_family}`` for a family-aware aligner, none for another."""
        return {"grasp_family": grasp_family} if self.family_aware else {}


def capabilities(aligner: object) -> AlignerCapabilities:
    """The optional capabilities ``aligner`` declares (the protocols above), read as they are now."""
    R = aligner.R_world_eef if isinstance(aligner, HasReferencePose) else None
    return AlignerCapabilities(
        reference_pose=None if R is None else np.asarray(R, dtype=np.float64),
        correction_bounds=aligner.correction_bounds if isinstance(aligner, HasCorrectionBounds) else None,
        camera_reference=aligner.camera_reference if isinstance(aligner, HasCameraReference) else None,
        grasp_family=aligner.grasp_family if isinstance(aligner, HasGraspFamily) else None,
        restartable=isinstance(aligner, RestartableAligner) and aligner.accepts_start_offset is True,
        family_aware=isinstance(aligner, FamilyAwareAligner) and aligner.accepts_grasp_family is True,
    )


class FixedAligner:
    """An aligner that returns a given displacement (tests, and rigs with an external tracker)."""

    def __init__(self, X_eef: NDArray[np.float64], confidence: float = 1.0) -> None:
        from skilladapt.geometry import se3

        self.X_eef = se3.check_rigid(X_eef, "X_eef")
        self.confidence = float(confidence)

    def align(self, robot: Robot, camera: Camera) -> Alignment:
        return Alignment(self.X_eef.copy(), self.confidence, {"aligner": "fixed"})

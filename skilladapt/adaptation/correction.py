"""The corrective transform of one skill for the grasp held now (:class:`Correction`).

:class:`skilladapt.adaptation.adapter.GraspAdapter` makes one per skill (``C = S_X⁻¹ · D_X``,
:func:`skilladapt.geometry.correction.corrective_transform`); :meth:`Correction.check` is the gate every
use goes through. Also importable from :mod:`skilladapt.adaptation.adapter`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.safety import CorrectionBounds, CorrectionStamp, SafetyLimits, validate_correction
from skilladapt.types import F64

#: How old a correction may be (s of robot time) before adapt() / the routes refuse it.
DEFAULT_MAX_CORRECTION_AGE_S = SafetyLimits().max_correction_age_s


@dataclass(frozen=True)
class Correction:
    """The corrective transform of one skill for the grasp held now.

    ``C_eef`` rewrites EEF commands (``T · C``); ``S_X`` and ``D_X`` are the alignments it came
    from; ``grasp_id`` counts deployments of the object so a correction for an earlier grasp can
    be told apart; ``created_at`` is robot time (s, :meth:`skilladapt.protocols.Robot.now` of the robot
    that aligned the deployment grasp, or the adapter's ``clock``). :meth:`check` refuses it (typed
    :class:`~skilladapt.errors.UnsafeCommandError`) when its confidence is not finite or below
    ``min_confidence``, when it is older than ``max_age_s`` or outside ``bounds`` (the trained range the
    object's aligner exposes as ``correction_bounds``).
    """

    skill: str
    object: str
    C_eef: F64
    S_X: F64
    D_X: F64
    grasp_id: int
    confidence: float
    created_at: float
    min_confidence: float = 0.0
    bounds: CorrectionBounds | None = None
    max_age_s: float = DEFAULT_MAX_CORRECTION_AGE_S
    clock: Callable[[], float] | None = field(default=None, repr=False, compare=False)

    @property
    def translation_m(self) -> float:
        return float(np.linalg.norm(self.C_eef[:3, 3]))

    @property
    def rotation_rad(self) -> float:
        return float(se3.geodesic_angle(self.C_eef))

    def stamp(self) -> CorrectionStamp:
        """This correction as a :class:`skilladapt.safety.CorrectionStamp` (grasp id as a string)."""
        return CorrectionStamp(self.C_eef, self.object, str(self.grasp_id), self.created_at, self.confidence)

    def check(self, now: float | None = None) -> F64:
        """``C_eef`` if it may be applied at robot time ``now`` (default: its adapter's clock), else raise."""
        if now is None:
            if self.clock is None:
                raise InvalidInputError("Correction.check needs now= (robot time): this correction has no clock")
            now = self.clock()
        return validate_correction(
            self.stamp(),
            expected_object=self.object,
            expected_grasp_id=str(self.grasp_id),
            now=now,
            max_age_s=self.max_age_s,
            bounds=self.bounds,
            min_confidence=self.min_confidence,
        )

"""skilladapt: adapt robot skills to novel grasps with a self-supervised, calibration-free alignment.

The public API in a few names::

    from skilladapt import GraspAdapter, PoseTrajectory, TwistSequence, DomeSkill, adapt

    from skilladapt.geometry import se3

See README.md for the method and :mod:`skilladapt.geometry.correction` for the algebra.
"""

from __future__ import annotations

__version__ = "0.1.0"

from skilladapt.adaptation.adapter import AdaptedPolicy, GraspAdapter
from skilladapt.adaptation.aligner import Aligner, Alignment, FixedAligner
from skilladapt.adaptation.correction import Correction
from skilladapt.adaptation.saved_correction import SavedCorrection
from skilladapt.adaptation.skills import DomeSkill, PoseTrajectory, TwistSequence, adapt, load_skill, save_skill
from skilladapt.errors import SkillAdaptError
from skilladapt.geometry import se3
from skilladapt.geometry.correction import corrective_from_grasps, corrective_transform
from skilladapt.protocols import Camera, Frame, Robot

__all__ = [
    "AdaptedPolicy",
    "Aligner",
    "Alignment",
    "Camera",
    "Correction",
    "DomeSkill",
    "FixedAligner",
    "Frame",
    "GraspAdapter",
    "PoseTrajectory",
    "Robot",
    "SavedCorrection",
    "SkillAdaptError",
    "TwistSequence",
    "__version__",
    "adapt",
    "corrective_from_grasps",
    "corrective_transform",
    "load_skill",
    "save_skill",
    "se3",
]

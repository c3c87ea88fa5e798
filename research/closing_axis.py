"""A parallel-jaw gripper centres what it holds: the alignment's translation along the closing axis set to zero.

A study, not shipped (research/README.md). The learned RGB models' largest error is along E y, the
gripper's closing axis, which at the reference pose lies near the camera's line of sight: on the
wrench (emulated protocol) the RGB models' error there is 5.45 mm, no correction's 4.91 mm; in a
true regrasp, where the fingers centre the object and the true displacement along E y is zero,
RGB still errs by 3.40 mm. A parallel-jaw grasp of a rigid object fixes that DoF physically: the
grasped section sits midway between the pads. This study replaces the alignment's E y translation
by that prior (zero), leaving the other five DoF to the models: with ``X = R_eef_obj · grasp⁻¹``
and both grasps centred, X's translation along E y is zero when the grasps differ by a slide, a
depth change or a turn about E y (the grasps the benchmarks draw); a roll of a round handle moves
it little.

Bench providers (``--provider research.closing_axis:NAME``), each into its own ``--out``; the
baselines are ``research.range_cascade:default`` / ``:cascade2`` (same method label: the same
grasps, lighting and noise draws)::

    skilladapt bench peg --methods rgb --tasks peg_2mm peg_4mm peg_8mm peg_12mm --trials 20 \\
        --split tune --seed 0 --workers 2 --provider research.closing_axis:cascade_centred \\
        --out out/closing_axis/cascade_centred

* ``default_centred``: the default set, its E y translation set to zero;
* ``cascade_centred``: the shipped range cascade (wide f, then the default set), the same;
* ``default_planar``, ``cascade_planar``: the whole parallel-jaw prior for a handle that does not
  roll in the fingers (every object but the glass): the pads fix the handle's plane, so grasps
  differ only by a translation in the E x-z plane and a turn about E y. X is projected onto that
  family (E y translation zero; the rotation replaced by the turn about E y nearest to it), with
  the product's ``PlanarGrasps("y")``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from skilladapt.adaptation.aligner import Alignment
from skilladapt.geometry.grasp_family import PlanarGrasps
from skilladapt.protocols import Camera, Robot
from skilladapt.sim.experiments.methods import learned_provider

#: the gripper's closing axis in the EEF frame (the Sawyer's fingers close along E y)
CLOSING_AXIS = 1


class CentredAligner:
    """Any aligner, with the translation of its ``X`` along the closing axis set to zero."""

    def __init__(self, aligner: Any, axis: int = CLOSING_AXIS) -> None:
        self.aligner = aligner
        self.axis = axis

    def align(self, robot: Robot, camera: Camera) -> Alignment:
        a = self.aligner.align(robot, camera)
        X = a.X_eef.copy()
        info = dict(a.info)
        info["closing_axis_offset_mm"] = round(float(X[self.axis, 3]) * 1000.0, 3)  # what was dropped
        X[self.axis, 3] = 0.0
        return Alignment(X, a.confidence, info)

    def __getattr__(self, name: str) -> Any:  # everything else is the wrapped aligner's
        return getattr(self.aligner, name)


class PlanarAligner:
    """Any aligner, its ``X`` projected onto the parallel-jaw family (the product's
    :class:`skilladapt.geometry.grasp_family.PlanarGrasps`; ``GraspAdapter(grasp_families=...)`` does the
    same to every alignment it records)."""

    def __init__(self, aligner: Any, family: PlanarGrasps | None = None) -> None:
        self.aligner = aligner
        self.family = family or PlanarGrasps("y")

    def align(self, robot: Robot, camera: Camera) -> Alignment:
        a = self.aligner.align(robot, camera)
        X, dm, dr = self.family.split(a.X_eef)
        info = dict(a.info) | {"dropped_mm": round(dm * 1000.0, 3), "dropped_deg": round(float(np.degrees(dr)), 3)}
        return Alignment(X, a.confidence, info)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.aligner, name)


def default_centred(object_name: str, modality: str) -> Any:
    aligner, segment = learned_provider(object_name, modality, preset="default")
    return CentredAligner(aligner), segment


def default_planar(object_name: str, modality: str) -> Any:
    aligner, segment = learned_provider(object_name, modality, preset="default")
    return PlanarAligner(aligner), segment


def cascade_planar(object_name: str, modality: str) -> Any:
    from research.range_cascade import cascade2

    aligner, segment = cascade2(object_name, modality)
    return PlanarAligner(aligner), segment


def cascade_centred(object_name: str, modality: str) -> Any:
    from research.range_cascade import cascade2

    aligner, segment = cascade2(object_name, modality)
    return CentredAligner(aligner), segment

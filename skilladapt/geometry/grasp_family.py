"""Grasp families: what a gripper lets differ between two grasps of the same tool.

A parallel-jaw gripper that closes on a handle which cannot roll between its pads fixes three of
the six DoF of the grasp: the handle lies in the pads' plane and is centred between them. Two such
grasps of one tool differ only by a translation in the plane normal to the closing axis (a slide
along the handle, a deeper or shallower grip) and a turn about the closing axis: the group SE(2) of
that plane. Since ``X = R_eef_obj · grasp⁻¹`` of a grasp in the family is in it, and so is
``C = S_X⁻¹ · D_X`` (a subgroup), an alignment estimated with noise in the three fixed DoF can be
projected onto the family: this is a declaration about the gripper and the tool, like a symmetry,
not something learned. It does not hold for a handle that rolls in the fingers (a round handle
under little grip force), for a suction cup, or for a tool held off-centre; declare nothing there.
One roll is harmless: about a handle that is also the tool's symmetry axis (a wine glass held by its
stem). That turn is one no image can observe and no task feels, and an alignment's canonical
equivalent (:meth:`~skilladapt.geometry.symmetry.Symmetry.canonical`: the smallest rotation among
those that look the same) is in the family, so the family holds up to the symmetry
(``tests/test_grasp_family.py`` property-tests it). Declare it with the symmetry,
``PlanarGrasps("y", symmetry=...)``: ``project`` then takes the canonical equivalent first. The
learned networks already answer it (they are trained on canonical labels), but an estimator that
answers the raw rotation (the oracle, a registration baseline) needs it: projecting a rolled
alignment directly turns its translation with the roll and keeps only part of it.

:class:`PlanarGrasps` ``project`` is the nearest member of the family: the translation along the
closing axis dropped, the rotation replaced by the turn about the closing axis nearest to it in the
Frobenius norm. Frames: everything here is in the EEF frame E; ``closing_axis`` names the E axis the
fingers close along (the Sawyer's: ``"y"``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.geometry.symmetry import Symmetry
from skilladapt.types import F64

_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class PlanarGrasps:
    """The grasps of a parallel-jaw gripper on a handle that does not roll: SE(2) normal to ``closing_axis``.

    ``symmetry``: the tool's declared symmetry when its grasps may roll it about it (the handle is
    its symmetry axis); the family then holds up to that turn and :meth:`project` takes each
    alignment's canonical equivalent first."""

    closing_axis: str = "y"
    symmetry: Symmetry | None = None

    def __post_init__(self) -> None:
        if self.closing_axis not in _AXES:
            raise InvalidInputError(
                f"closing_axis must be one of 'x', 'y', 'z' (an EEF axis); got {self.closing_axis!r}"
            )
        if self.symmetry is not None and not isinstance(self.symmetry, Symmetry):
            raise InvalidInputError(
                f"a grasp family's symmetry must be a Symmetry or None; got {type(self.symmetry).__name__}"
            )

    @property
    def _k(self) -> int:
        return _AXES[self.closing_axis]

    def project(self, X_eef: ArrayLike) -> F64:
        """The member of the family nearest to ``X_eef`` (4x4): no translation along the closing axis,
        the rotation the turn about it nearest to ``X_eef``'s rotation (of its canonical equivalent,
        with a ``symmetry``)."""
        X = se3.check_rigid(X_eef, "X_eef (an alignment or a corrective transform)")
        return self._nearest_member(self._canonical(X))

    def _nearest_member(self, X_in: F64) -> F64:
        """:meth:`project` of an already checked (and canonical) ``X_in``."""
        X = X_in.copy()
        k = self._k
        i, j = (k + 1) % 3, (k + 2) % 3  # (i, j, k) a cyclic order: the turn about k maps i to j
        R = X[:3, :3]
        # argmax_θ trace(R_k(θ)ᵀ R) for a turn R_k(θ) about axis k: tan θ = (R_ji − R_ij) / (R_ii + R_jj)
        th = float(np.arctan2(R[j, i] - R[i, j], R[i, i] + R[j, j]))
        w = np.zeros(3)
        w[k] = th
        X[:3, :3] = se3.so3_exp(w)
        X[k, 3] = 0.0
        return X

    def _canonical(self, X: F64) -> F64:
        return X if self.symmetry is None else self.symmetry.canonical(X)

    def split(self, X_eef: ArrayLike) -> tuple[F64, float, float]:
        """:meth:`project` and what it drops, in one pass: (member, translation in m, rotation in rad).
        With a ``symmetry``, what it drops beyond the turn about the symmetry axis."""
        X = self._canonical(se3.check_rigid(X_eef, "X_eef"))
        P = self._nearest_member(X)
        E = se3.inverse(P) @ X
        return P, float(np.linalg.norm(E[:3, 3])), float(se3.geodesic_angle(E[:3, :3]))

    def deviation(self, X_eef: ArrayLike) -> tuple[float, float]:
        """How far ``X_eef`` is from the family: (translation in m, rotation in rad) that
        :meth:`project` drops."""
        _, dropped_m, dropped_rad = self.split(X_eef)
        return dropped_m, dropped_rad

    def describe(self) -> str:
        base = f"planar, closing axis E {self.closing_axis}"
        if self.symmetry is None:
            return base
        return base + ", up to a turn about E (" + ", ".join(f"{v:.3f}" for v in self.symmetry.axis_eef) + ")"

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {"family": "planar", "closing_axis": self.closing_axis}
        if self.symmetry is not None:
            d["symmetry"] = self.symmetry.to_json()
        return d

    @staticmethod
    def from_json(d: Any) -> PlanarGrasps:
        if not isinstance(d, dict) or d.get("family") != "planar":
            raise InvalidInputError(f"a grasp family must be {{'family': 'planar', 'closing_axis': ...}}; got {d!r}")
        return PlanarGrasps(str(d.get("closing_axis", "y")), Symmetry.from_json(d.get("symmetry")))


#: the names a user gives a grasp family by (``skilladapt train --grasp-family``): none, or planar
GRASP_FAMILY_NAMES = ("none", "planar")


def grasp_family_named(name: str, closing_axis: str = "y") -> PlanarGrasps | None:
    """The grasp family of a name in :data:`GRASP_FAMILY_NAMES` (``"none"``: None)."""
    if name == "none":
        return None
    if name == "planar":
        return PlanarGrasps(closing_axis)
    raise InvalidInputError(f"a grasp family is one of {', '.join(GRASP_FAMILY_NAMES)}; got {name!r}")


def project_with_info(
    family: PlanarGrasps | None, X_eef: ArrayLike, info: Mapping[str, Any] | None = None
) -> tuple[F64, dict[str, Any]]:
    """``X_eef`` projected onto ``family`` (None: unchanged) and a copy of ``info`` saying what went:
    ``grasp_family`` (its description), ``grasp_family_dropped_mm`` / ``_deg`` (flat scalars, so
    trial records and JSON keep them)."""
    out = dict(info or {})
    if family is None:
        return se3.check_rigid(X_eef, "X_eef"), out
    X, dropped_m, dropped_rad = family.split(X_eef)
    out["grasp_family"] = family.describe()
    out["grasp_family_dropped_mm"] = round(dropped_m * 1000.0, 3)
    out["grasp_family_dropped_deg"] = round(math.degrees(dropped_rad), 3)
    return X, out


def describe_grasp_family(family: PlanarGrasps | None) -> str:
    """One line for a declared grasp family, or for none."""
    if family is None:
        return "none declared (alignments keep all six DoF)"
    return f"{family.describe()} (alignments projected onto it)"


def check_grasp_family(family: Any, what: str) -> PlanarGrasps | None:
    """``family`` if it is a grasp family (or None), else a typed error naming ``what``."""
    if family is None or isinstance(family, PlanarGrasps):
        return family
    raise InvalidInputError(f"{what}: a grasp family must be PlanarGrasps or None; got {type(family).__name__}")

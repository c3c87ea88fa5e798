"""Objects with a rotation no image can observe (a wine glass, a round peg about its axis).

An object symmetric about a line looks the same under every rotation about that line, so the
alignment ``X`` is only defined up to it: ``X`` and ``Sym(φ) · X`` (``Sym`` the rotation by ``φ``
about the line, expressed in the EEF frame at the reference grasp) are equally right, and the
corrective transforms they give move the tool to poses that differ only by that rotation.

A :class:`Symmetry` is declared in the EEF frame of the reference grasp (where the user held the
object during collection: e.g. "the glass's stem runs along the EEF's approach axis through the
point 9 cm ahead of the fingers"), since the method knows nothing of the object's own frame.
Training uses :meth:`Symmetry.canonical` on every label: among the equivalent labels the one with
the smallest rotation, so the network learns a function of the image and is never punished for
the rotation it cannot see. Errors are reported with :func:`skilladapt.geometry.metrics.symmetric_pose_errors`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.types import F64


@dataclass(frozen=True)
class Symmetry:
    """Continuous rotational symmetry about the line through ``point_eef_m`` along ``axis_eef``
    (EEF frame at the reference grasp)."""

    axis_eef: tuple[float, float, float]
    point_eef_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        a = np.asarray(self.axis_eef, dtype=np.float64).reshape(-1)
        p = np.asarray(self.point_eef_m, dtype=np.float64).reshape(-1)
        if a.shape != (3,) or p.shape != (3,) or not (np.isfinite(a).all() and np.isfinite(p).all()):
            raise InvalidInputError(
                f"a symmetry needs a finite 3-vector axis and point; got {self.axis_eef}, {self.point_eef_m}"
            )
        n = float(np.linalg.norm(a))
        if n < 1e-9:
            raise InvalidInputError("the symmetry axis must not be the zero vector")
        if abs(n - 1.0) > 1e-12:  # normalise, but leave a unit axis bit-identical (JSON round trip)
            a = a / n
        object.__setattr__(self, "axis_eef", tuple(float(v) for v in a))
        object.__setattr__(self, "point_eef_m", tuple(float(v) for v in p))

    @staticmethod
    def from_object(axis_obj: ArrayLike, T_eef_obj: ArrayLike, point_obj: ArrayLike = (0, 0, 0)) -> Symmetry:
        """The declaration for an object symmetric about ``axis_obj`` through ``point_obj`` (object
        frame), held at the reference grasp ``T_eef_obj``."""
        T = se3.check_rigid(T_eef_obj, "T_eef_obj")
        a = T[:3, :3] @ np.asarray(axis_obj, dtype=np.float64)
        p = T[:3, :3] @ np.asarray(point_obj, dtype=np.float64) + T[:3, 3]
        return Symmetry((float(a[0]), float(a[1]), float(a[2])), (float(p[0]), float(p[1]), float(p[2])))

    def rotation(self, phi: float) -> F64:
        """``Sym(φ)``: the rotation by ``phi`` about the line, as a 4x4 EEF-frame transform."""
        u, p = np.asarray(self.axis_eef), np.asarray(self.point_eef_m)
        R = se3.so3_exp(u * float(phi))
        return se3.make(R, p - R @ p)

    def canonical_angle(self, X: ArrayLike) -> F64:
        """``φ`` that minimises the rotation angle of ``Sym(φ) · X`` (batched over a leading axis).

        ``tr(Rot_u(φ) M) = cos φ (tr M − uᵀMu) − sin φ (u · vee(M)) + uᵀMu`` with
        ``vee(M) = (M32 − M23, M13 − M31, M21 − M12)``: largest at ``φ = atan2(−u·vee, tr M − uᵀMu)``."""
        Xs = np.asarray(X, dtype=np.float64).reshape(-1, 4, 4)
        u = np.asarray(self.axis_eef)
        M = Xs[:, :3, :3]
        uMu = np.einsum("i,nij,j->n", u, M, u)
        a = np.trace(M, axis1=1, axis2=2) - uMu
        vee = np.stack([M[:, 2, 1] - M[:, 1, 2], M[:, 0, 2] - M[:, 2, 0], M[:, 1, 0] - M[:, 0, 1]], axis=1)
        return np.asarray(np.arctan2(-(vee @ u), a), dtype=np.float64)

    def canonical(self, X: ArrayLike) -> F64:
        """The equivalent of ``X`` (or of each of a batch) with the smallest rotation."""
        Xs = np.asarray(X, dtype=np.float64)
        flat = Xs.reshape(-1, 4, 4)
        phis = self.canonical_angle(flat)
        out = np.stack([self.rotation(float(phi)) @ T for phi, T in zip(phis, flat, strict=True)])
        return out.reshape(Xs.shape)

    def to_json(self) -> dict[str, Any]:
        return {"axis_eef": list(self.axis_eef), "point_eef_m": list(self.point_eef_m)}

    @staticmethod
    def from_json(d: Mapping[str, Any] | None) -> Symmetry | None:
        if not d:
            return None
        return Symmetry(tuple(d["axis_eef"]), tuple(d.get("point_eef_m", (0.0, 0.0, 0.0))))

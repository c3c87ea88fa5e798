"""Pose-error metrics, as the paper reports them and beyond.

* the paper's per-DoF mean absolute error: millimetres on x, y, z and degrees on the three
  rotation axes of the error transform;
* translation norm (mm) and geodesic angle (deg) — one number each, frame-independent;
* a symmetry-aware error for objects with a rotation no image can observe (a wine glass about its
  stem): the unobservable rotation is factored out before the error is measured.

All errors compare an estimated transform with the true one, ``E = T_true⁻¹ · T_est`` (expressed
in the frame the transforms act in — the EEF frame for corrective transforms).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from skilladapt.geometry import se3
from skilladapt.types import F64

if TYPE_CHECKING:
    from skilladapt.geometry.symmetry import Symmetry


DOF_NAMES = ("x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg")


@dataclass(frozen=True)
class PoseErrors:
    """Errors of a batch of estimates (each array has one entry per estimate)."""

    per_dof: F64  # (N, 6): |dx|, |dy|, |dz| in mm and |rx|, |ry|, |rz| in degrees
    translation_mm: F64  # (N,)
    angle_deg: F64  # (N,)

    def __len__(self) -> int:
        return len(self.translation_mm)

    def summary(self) -> dict[str, float]:
        """Mean and std of every metric, plus the paper's two averages (position, orientation)."""
        out: dict[str, float] = {"n": float(len(self))}
        for i, name in enumerate(DOF_NAMES):
            out[f"{name}_mean"] = float(self.per_dof[:, i].mean())
            out[f"{name}_std"] = float(self.per_dof[:, i].std())
        out["position_mm_mean"] = float(self.per_dof[:, :3].mean())
        out["position_mm_std"] = float(self.per_dof[:, :3].mean(axis=1).std())
        out["orientation_deg_mean"] = float(self.per_dof[:, 3:].mean())
        out["orientation_deg_std"] = float(self.per_dof[:, 3:].mean(axis=1).std())
        out["translation_norm_mm_mean"] = float(self.translation_mm.mean())
        out["translation_norm_mm_std"] = float(self.translation_mm.std())
        out["geodesic_deg_mean"] = float(self.angle_deg.mean())
        out["geodesic_deg_std"] = float(self.angle_deg.std())
        return out

    @staticmethod
    def concat(parts: Iterable[PoseErrors]) -> PoseErrors:
        parts = list(parts)
        return PoseErrors(
            np.concatenate([p.per_dof for p in parts]),
            np.concatenate([p.translation_mm for p in parts]),
            np.concatenate([p.angle_deg for p in parts]),
        )


def pose_errors(T_est: ArrayLike, T_true: ArrayLike) -> PoseErrors:
    """Errors of estimates ``(N, 4, 4)`` (or one ``(4, 4)``) against the true transforms."""
    est = np.asarray(T_est, dtype=np.float64).reshape(-1, 4, 4)
    true = np.asarray(T_true, dtype=np.float64).reshape(-1, 4, 4)
    E = se3.inverse(true) @ est
    dt_mm = (est[:, :3, 3] - true[:, :3, 3]) * 1000.0
    rv_deg = np.degrees(se3.so3_log(E[:, :3, :3]))
    return PoseErrors(
        per_dof=np.concatenate([np.abs(dt_mm), np.abs(rv_deg)], axis=1),
        translation_mm=np.linalg.norm(dt_mm, axis=1),
        angle_deg=np.linalg.norm(rv_deg, axis=1),
    )


def transform_error(T_est: ArrayLike, T_true: ArrayLike, symmetry: Symmetry | None = None) -> tuple[float, float]:
    """One estimate's error against the truth: translation norm (mm) and geodesic angle (deg) of
    ``E = T_true⁻¹ · T_est``. With a ``symmetry`` (declared in the frame the transforms act in), the
    answers equivalent to ``T_true`` are ``Sym(φ) · T_true``, so the error is that of
    ``canonical(T_est · T_true⁻¹)``: the unobservable rotation factored out."""
    est, true = np.asarray(T_est, dtype=np.float64), np.asarray(T_true, dtype=np.float64)
    E = se3.inverse(true) @ est if symmetry is None else symmetry.canonical(est @ se3.inverse(true))
    return float(np.linalg.norm(E[:3, 3]) * 1000), float(np.rad2deg(se3.geodesic_angle(E[:3, :3])))


def _axis_rotation(axis: F64, point: F64, phi: float) -> F64:
    """Rotation by ``phi`` about the line through ``point`` along unit ``axis``."""
    R = se3.so3_exp(axis * phi)
    return se3.make(R, point - R @ point)


def closest_symmetric(
    C_est: ArrayLike, C_true: ArrayLike, D_eef_obj: ArrayLike, axis_obj: ArrayLike, point_obj: ArrayLike = (0, 0, 0)
) -> F64:
    """The transform among the true one's symmetric equivalents nearest (in rotation) to ``C_est``.

    For an object symmetric about the line through ``point_obj`` along ``axis_obj`` (object
    frame), the grasps ``D`` and ``D · Rot(φ)`` look the same, so every
    ``C_true · D · Rot(φ) · D⁻¹`` is as correct as ``C_true``. ``φ`` minimising the geodesic angle
    to ``C_est`` has a closed form: with ``M = R0ᵀ R_est`` and unit axis ``u``,
    ``tr(Rot(φ)ᵀ M) = a cos φ + b sin φ + c`` is maximal at ``φ = atan2(b, a)``.
    """
    C_est = se3.check_rigid(C_est, "C_est")
    C_true = se3.check_rigid(C_true, "C_true")
    D = se3.check_rigid(D_eef_obj, "D_eef_obj")
    a_obj = np.asarray(axis_obj, dtype=np.float64)
    a_obj = a_obj / np.linalg.norm(a_obj)
    # the symmetry line in the EEF frame
    u = D[:3, :3] @ a_obj
    p = D[:3, :3] @ np.asarray(point_obj, dtype=np.float64) + D[:3, 3]
    # C_true · Rot_line(φ); rotation part R0 · Rot_u(φ)
    R0 = C_true[:3, :3]
    M = R0.T @ C_est[:3, :3]
    uMu = float(u @ M @ u)
    a = float(np.trace(M)) - uMu
    vee = np.array([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]])
    b = float(vee @ u)
    phi = float(np.arctan2(b, a))
    return C_true @ _axis_rotation(u, p, phi)


def symmetric_pose_errors(
    C_est: ArrayLike,
    C_true: ArrayLike,
    D_eef_obj: ArrayLike,
    axis_obj: ArrayLike | None,
    point_obj: ArrayLike = (0, 0, 0),
) -> PoseErrors:
    """:func:`pose_errors` with the unobservable rotation about the symmetry axis factored out.

    ``axis_obj=None`` (an object without symmetry) gives exactly :func:`pose_errors`. Batched over
    a leading dimension of ``C_est``, ``C_true`` and ``D_eef_obj``.
    """
    est = np.asarray(C_est, dtype=np.float64).reshape(-1, 4, 4)
    true = np.asarray(C_true, dtype=np.float64).reshape(-1, 4, 4)
    if axis_obj is None:
        return pose_errors(est, true)
    D = np.broadcast_to(np.asarray(D_eef_obj, dtype=np.float64).reshape(-1, 4, 4), true.shape)
    nearest = np.stack([closest_symmetric(e, t, d, axis_obj, point_obj) for e, t, d in zip(est, true, D, strict=True)])
    return pose_errors(est, nearest)


def format_summary_table(rows: Mapping[str, PoseErrors]) -> str:
    """A plain-text table: per-DoF mean ± std, then the position / orientation averages."""
    head = f"{'':14s}" + "".join(f"{n:>14s}" for n in DOF_NAMES) + f"{'pos mm':>14s}{'rot deg':>14s}"
    lines = [head]
    for name, err in rows.items():
        s = err.summary()
        cells = "".join(f"{s[f'{n}_mean']:7.2f}±{s[f'{n}_std']:<6.2f}" for n in DOF_NAMES)
        lines.append(
            f"{name:14s}{cells}{s['position_mm_mean']:7.2f}±{s['position_mm_std']:<6.2f}"
            f"{s['orientation_deg_mean']:7.2f}±{s['orientation_deg_std']:<6.2f}"
        )
    return "\n".join(lines)

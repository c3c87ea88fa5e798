"""SO(3) in numpy: rotation vectors, rotation matrices, quaternions, Euler angles; batched over any
leading dimensions, float64, with plain-float single-rotation fast paths (``*_one``) for the guard's
per-cycle checks. :mod:`skilladapt.geometry.se3` re-exports every public name here (``se3.so3_exp`` …),
so callers keep one namespace; conventions as there (quaternions ``(w, x, y, z)``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from skilladapt.types import F64

_SMALL = 1e-6  # below this angle (rad) the Taylor branches are used
_SERIES = 0.1  # below this angle the cancelling coefficients use their Taylor series


def _as_f64(x: ArrayLike) -> F64:
    return np.asarray(x, dtype=np.float64)


def skew(w: ArrayLike) -> F64:
    """``[w]_x`` such that ``skew(w) @ v == cross(w, v)``; ``(..., 3) -> (..., 3, 3)``."""
    w = _as_f64(w)
    z = np.zeros(w.shape[:-1])
    return np.stack(
        [
            np.stack([z, -w[..., 2], w[..., 1]], axis=-1),
            np.stack([w[..., 2], z, -w[..., 0]], axis=-1),
            np.stack([-w[..., 1], w[..., 0], z], axis=-1),
        ],
        axis=-2,
    )



def _V_coeffs(theta: F64) -> tuple[F64, F64, F64]:
    """``a = sin θ / θ``, ``b = (1 - cos θ) / θ²``, ``c = (θ - sin θ) / θ³``, free of cancellation.

    ``b`` uses the half-angle form ``2 sin²(θ/2) / θ²``; ``c`` its Taylor series below
    :data:`_SERIES` (truncation error < 1e-19 there).
    """
    theta = _as_f64(theta)
    t2 = theta * theta
    tiny = theta < _SMALL
    safe = np.where(tiny, 1.0, theta)
    a = np.where(tiny, 1.0 - t2 / 6.0, np.sin(safe) / safe)
    half = np.sin(0.5 * safe) / (0.5 * safe)
    b = np.where(tiny, 0.5 - t2 / 24.0, 0.5 * half * half)
    series = theta < _SERIES
    safe_c = np.where(series, 1.0, theta)
    c_series = 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0 - t2**3 / 362880.0 + t2**4 / 39916800.0
    c = np.where(series, c_series, (safe_c - np.sin(safe_c)) / safe_c**3)
    return a, b, c



def so3_exp(rotvec: ArrayLike) -> F64:
    """Rotation matrix of a rotation vector (axis * angle, radians); ``(..., 3) -> (..., 3, 3)``."""
    w = _as_f64(rotvec)
    theta = np.linalg.norm(w, axis=-1)
    a, b, _ = _V_coeffs(theta)
    K = skew(w)
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


def matrix_to_quat(R: ArrayLike) -> F64:
    """Unit quaternion ``(w, x, y, z)`` with ``w >= 0`` of rotation matrices (Shepperd's method)."""
    R = _as_f64(R)
    m = R
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    cands = np.stack(
        [
            np.stack(
                [1.0 + tr, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1
            ),
            np.stack(
                [
                    m[..., 2, 1] - m[..., 1, 2],
                    1.0 + 2 * m[..., 0, 0] - tr,
                    m[..., 0, 1] + m[..., 1, 0],
                    m[..., 0, 2] + m[..., 2, 0],
                ],
                -1,
            ),
            np.stack(
                [
                    m[..., 0, 2] - m[..., 2, 0],
                    m[..., 0, 1] + m[..., 1, 0],
                    1.0 + 2 * m[..., 1, 1] - tr,
                    m[..., 1, 2] + m[..., 2, 1],
                ],
                -1,
            ),
            np.stack(
                [
                    m[..., 1, 0] - m[..., 0, 1],
                    m[..., 0, 2] + m[..., 2, 0],
                    m[..., 1, 2] + m[..., 2, 1],
                    1.0 + 2 * m[..., 2, 2] - tr,
                ],
                -1,
            ),
        ],
        axis=-2,
    )  # (..., 4 candidates, 4); candidate k has component k = 4 q_k^2, the others 4 q_k q_j
    diag = np.stack(
        [1.0 + tr, 1.0 + 2 * m[..., 0, 0] - tr, 1.0 + 2 * m[..., 1, 1] - tr, 1.0 + 2 * m[..., 2, 2] - tr], -1
    )
    k = np.argmax(diag, axis=-1)
    q = np.take_along_axis(cands, k[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def quat_to_matrix(q: ArrayLike) -> F64:
    """Rotation matrix of quaternion(s) ``(w, x, y, z)`` (normalised first)."""
    q = _as_f64(q)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def so3_log(R: ArrayLike) -> F64:
    """Rotation vector of rotation matrices, angle in ``[0, pi]``; robust near 0 and near pi."""
    q = matrix_to_quat(R)
    w = q[..., 0]
    v = q[..., 1:]
    n = np.linalg.norm(v, axis=-1)
    small = n < _SMALL
    safe_n = np.where(small, 1.0, n)
    safe_w = np.where(small, 1.0, w)
    angle = 2.0 * np.arctan2(n, w)
    # small angle: 2 atan(n/w)/n ~ 2/w (1 - n^2 / (3 w^2))
    scale = np.where(small, 2.0 / safe_w * (1.0 - n * n / (3.0 * safe_w * safe_w)), angle / safe_n)
    return scale[..., None] * v


def geodesic_angle(R: ArrayLike) -> F64:
    """Rotation angle in radians, ``[0, pi]``, of rotation matrices (or of transforms' rotations)."""
    R = _as_f64(R)
    if R.shape[-2:] == (4, 4):
        R = R[..., :3, :3]
    return np.linalg.norm(so3_log(R), axis=-1)


def so3_exp_one(rotvec: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`so3_exp` of one rotation vector ``(3,)``, in plain Python floats (Rodrigues, with the
    same Taylor branch below ``1e-6`` rad): the motion-safety guard's per-cycle fast path."""
    x, y, z = (float(v) for v in rotvec)
    th2 = x * x + y * y + z * z
    th = math.sqrt(th2)
    if th < _SMALL:
        a, b = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
    else:
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th2
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
    return np.array(
        [
            [1.0 - b * (yy + zz), -a * z + b * xy, a * y + b * xz],
            [a * z + b * xy, 1.0 - b * (xx + zz), -a * x + b * yz],
            [-a * y + b * xz, a * x + b * yz, 1.0 - b * (xx + yy)],
        ]
    )


def so3_log_one(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`so3_log` of one rotation ``(3, 3)``: plain floats (``atan2`` of the skew part and the
    trace) away from π, :func:`so3_log` itself within 1e-3 rad of π where the axis is ill-conditioned."""
    m = R.tolist()
    sx, sy, sz = m[2][1] - m[1][2], m[0][2] - m[2][0], m[1][0] - m[0][1]
    s = 0.5 * math.sqrt(sx * sx + sy * sy + sz * sz)
    c = 0.5 * (m[0][0] + m[1][1] + m[2][2] - 1.0)
    theta = math.atan2(s, c)
    if theta > math.pi - 1e-3:
        return so3_log(R)
    k = 0.5 * (theta / math.sin(theta) if theta > 1e-8 else 1.0)
    return np.array([k * sx, k * sy, k * sz])


def matrix_to_euler_xyz(R: ArrayLike) -> F64:
    """Extrinsic x-y-z (roll, pitch, yaw) angles in radians, ``R = Rz(yaw) Ry(pitch) Rx(roll)``.

    For reporting only; singular at pitch = ±90°.
    """
    R = _as_f64(R)
    if R.shape[-2:] == (4, 4):
        R = R[..., :3, :3]
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    pitch = np.arcsin(np.clip(-R[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)


def euler_xyz_to_matrix(rpy: ArrayLike) -> F64:
    """Inverse of :func:`matrix_to_euler_xyz`: ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    rpy = _as_f64(rpy)
    cr, sr = np.cos(rpy[..., 0]), np.sin(rpy[..., 0])
    cp, sp = np.cos(rpy[..., 1]), np.sin(rpy[..., 1])
    cy, sy = np.cos(rpy[..., 2]), np.sin(rpy[..., 2])
    return np.stack(
        [
            np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], -1),
            np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], -1),
            np.stack([-sp, cp * sr, cp * cr], -1),
        ],
        axis=-2,
    )


def random_rotation(rng: np.random.Generator, size: int | None = None) -> F64:
    """Uniformly distributed rotation matrices (Haar measure) from random unit quaternions."""
    shape = () if size is None else (size,)
    q = rng.normal(size=(*shape, 4))
    return quat_to_matrix(q)

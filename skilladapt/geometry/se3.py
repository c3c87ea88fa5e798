"""SE(3) algebra in numpy: homogeneous 4x4 transforms, batched over any leading dimensions.

Conventions (used everywhere in skilladapt):

* ``T_a_b`` is the pose of frame b in frame a; poses compose by matrix product,
  ``T_a_c = T_a_b @ T_b_c``.
* Twists and tangent vectors are ordered ``(v, w)``: linear part first, then angular
  (``[vx, vy, vz, wx, wy, wz]``), as LeRobot's ``ee.x … ee.wz`` keys.
* ``exp``/``log`` are the group exponential and logarithm, so a body-frame twist ``xi`` applied
  for ``dt`` seconds moves ``T_world_eef`` to ``T_world_eef @ exp(xi * dt)``.
* Quaternions are ``(w, x, y, z)``.

Every function accepts arrays with leading batch dimensions (``(..., 4, 4)``, ``(..., 6)``) and
returns float64. Near the identity the small-angle branches use Taylor series, so
``exp(log(T)) == T`` to machine precision there too (the tests check this, as jaxlie does).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from skilladapt.errors import InvalidTransformError, ShapeError
from skilladapt.types import F64

#: Tolerance on orthonormality / last row used by :func:`check_rigid` by default.
RIGID_ATOL = 1e-5

_SMALL = 1e-6  # below this angle (rad) the Taylor branches are used


# --------------------------------------------------------------------------------------------
# construction and validation
# --------------------------------------------------------------------------------------------


def _as_f64(x: ArrayLike) -> F64:
    return np.asarray(x, dtype=np.float64)


def identity(batch_shape: tuple[int, ...] = ()) -> F64:
    """Identity transform(s) of shape ``batch_shape + (4, 4)``."""
    return np.broadcast_to(np.eye(4), (*batch_shape, 4, 4)).copy()


def make(R: ArrayLike, t: ArrayLike) -> F64:
    """Build ``T`` from a rotation ``(..., 3, 3)`` and a translation ``(..., 3)``."""
    R = _as_f64(R)
    t = _as_f64(t)
    if R.shape[-2:] != (3, 3) or t.shape[-1:] != (3,):
        raise ShapeError(f"make(R, t) expects R (..., 3, 3) and t (..., 3); got {R.shape} and {t.shape}")
    batch = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    T = identity(batch)
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    return T


def rotation(T: ArrayLike) -> F64:
    """Rotation block ``(..., 3, 3)`` (a view where possible)."""
    return _as_f64(T)[..., :3, :3]


def translation(T: ArrayLike) -> F64:
    """Translation ``(..., 3)`` (a view where possible)."""
    return _as_f64(T)[..., :3, 3]


def rigidity_residual(T: ArrayLike) -> F64:
    """Largest deviation of ``T`` from a rigid transform, per matrix (``(...)``).

    The maximum of: ``|R^T R - I|`` entries, ``|det R - 1|`` and the last-row error. NaN or inf
    entries give ``inf``.
    """
    T = _as_f64(T)
    R = T[..., :3, :3]
    ortho = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-1, -2))
    det = np.abs(np.linalg.det(R) - 1.0)
    last = np.abs(T[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=-1)
    res = np.maximum(np.maximum(ortho, det), last)
    finite = np.isfinite(T).all(axis=(-1, -2))
    return np.where(finite, res, np.inf)


def rigidity_residual_one(T: NDArray[np.float64]) -> float:
    """:func:`rigidity_residual` of one finite ``(4, 4)`` float64 matrix, in plain Python floats
    (about 10x faster than the batched version; the same rule and the same numbers to rounding)."""
    m = T.tolist()
    if not all(math.isfinite(x) for row in m for x in row):
        return math.inf  # (max() skips NaN: a non-finite matrix must never read as rigid)
    c = [(m[0][j], m[1][j], m[2][j]) for j in range(3)]
    worst = 0.0
    for i in range(3):
        for j in range(i, 3):
            g = c[i][0] * c[j][0] + c[i][1] * c[j][1] + c[i][2] * c[j][2]
            worst = max(worst, abs(g - (1.0 if i == j else 0.0)))
    r = m[0][:3], m[1][:3], m[2][:3]
    det = (
        r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
        - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
        + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0])
    )
    last = m[3]
    return max(worst, abs(det - 1.0), abs(last[0]), abs(last[1]), abs(last[2]), abs(last[3] - 1.0))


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


def is_rigid(T: ArrayLike, atol: float = RIGID_ATOL) -> NDArray[np.bool_]:
    """True where ``T`` is a finite rigid transform within ``atol``."""
    return rigidity_residual(T) <= atol


def check_rigid(T: ArrayLike, name: str = "T", atol: float = RIGID_ATOL, batch: bool = False) -> F64:
    """Validate and return ``T`` as float64.

    Raises :class:`ShapeError` unless the shape is ``(4, 4)`` (or ``(..., 4, 4)`` with
    ``batch=True``), and :class:`InvalidTransformError` if any entry is NaN/inf, the last row is
    not ``[0, 0, 0, 1]``, or the rotation is not orthonormal with determinant +1 within ``atol``.
    """
    try:
        arr = np.asarray(T, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a numeric 4x4 array; got {type(T).__name__}: {exc}") from exc
    if arr.ndim < 2 or arr.shape[-2:] != (4, 4) or (not batch and arr.ndim != 2):
        want = "(..., 4, 4)" if batch else "(4, 4)"
        raise ShapeError(f"{name} must have shape {want}; got {arr.shape}")
    if not np.isfinite(arr).all():
        raise InvalidTransformError(f"{name} contains NaN or inf; expected a finite rigid transform")
    res = rigidity_residual(arr)
    if np.any(res > atol):
        worst = float(np.max(res))
        raise InvalidTransformError(
            f"{name} is not a rigid transform: deviation {worst:.3g} from an orthonormal rotation with "
            f"det +1 and last row [0, 0, 0, 1] exceeds the tolerance {atol:g}"
        )
    return arr


def check_vector(x: ArrayLike, n: int, name: str = "x", batch: bool = False) -> F64:
    """Validate a finite vector of length ``n`` (or ``(..., n)`` with ``batch=True``)."""
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a numeric vector of length {n}; got {type(x).__name__}") from exc
    if arr.ndim < 1 or arr.shape[-1] != n or (not batch and arr.ndim != 1):
        want = f"(..., {n})" if batch else f"({n},)"
        raise ShapeError(f"{name} must have shape {want}; got {arr.shape}")
    if not np.isfinite(arr).all():
        raise InvalidTransformError(f"{name} contains NaN or inf; expected finite values")
    return arr


def project_to_se3(T: ArrayLike) -> F64:
    """Nearest rigid transform (SVD re-orthonormalisation of the rotation, exact last row)."""
    T = _as_f64(T)
    U, _, Vt = np.linalg.svd(T[..., :3, :3])
    d = np.sign(np.linalg.det(U @ Vt))
    U = U.copy()
    U[..., :, 2] *= d[..., None]
    return make(U @ Vt, T[..., :3, 3])


# --------------------------------------------------------------------------------------------
# group operations
# --------------------------------------------------------------------------------------------


def compose(*Ts: ArrayLike) -> F64:
    """Product ``Ts[0] @ Ts[1] @ …`` (broadcast over batch dimensions)."""
    if not Ts:
        return identity()
    out = _as_f64(Ts[0])
    for T in Ts[1:]:
        out = out @ _as_f64(T)
    return out


def inverse(T: ArrayLike) -> F64:
    """Inverse of rigid transform(s), using ``R^T`` (exact for rigid input)."""
    T = _as_f64(T)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out = np.empty_like(T)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -(Rt @ T[..., :3, 3, None])[..., 0]
    out[..., 3, :] = (0.0, 0.0, 0.0, 1.0)
    return out


def transform_points(T: ArrayLike, p: ArrayLike) -> F64:
    """Apply ``T`` (``(4, 4)`` or ``(..., 4, 4)``) to points ``(3,)`` or ``(..., N, 3)``."""
    T = _as_f64(T)
    p = _as_f64(p)
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    if p.ndim == 1:
        return R @ p + t
    return p @ np.swapaxes(R, -1, -2) + t[..., None, :]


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


def adjoint(T: ArrayLike) -> F64:
    """Adjoint ``Ad_T`` (``(..., 6, 6)``) for ``(v, w)`` twists: ``T exp(xi) T^-1 = exp(Ad_T xi)``."""
    T = _as_f64(T)
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    Ad = np.zeros((*T.shape[:-2], 6, 6))
    Ad[..., :3, :3] = R
    Ad[..., 3:, 3:] = R
    Ad[..., :3, 3:] = skew(t) @ R
    return Ad


# --------------------------------------------------------------------------------------------
# SO(3) exp / log, quaternions
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# SE(3) exp / log
# --------------------------------------------------------------------------------------------


_SERIES = 0.1  # below this angle the cancelling coefficients use their Taylor series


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


def _Vinv_coeff(theta: F64) -> F64:
    """``d = (1 - (θ/2) cot(θ/2)) / θ²`` of ``V⁻¹ = I - K/2 + d K²`` (Taylor series below 0.1)."""
    t2 = theta * theta
    series = theta < _SERIES
    safe = np.where(series, 1.0, theta)
    half = 0.5 * safe
    direct = (1.0 - half * np.cos(half) / np.sin(half)) / (safe * safe)
    d_series = 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0 + t2**3 / 1209600.0
    return np.where(series, d_series, direct)


def exp(xi: ArrayLike) -> F64:
    """Group exponential of twists ``(..., 6)`` ordered ``(v, w)``; returns ``(..., 4, 4)``."""
    xi = _as_f64(xi)
    if xi.shape[-1:] != (6,):
        raise ShapeError(f"exp expects twists of shape (..., 6); got {xi.shape}")
    v = xi[..., :3]
    w = xi[..., 3:]
    theta = np.linalg.norm(w, axis=-1)
    a, b, c = _V_coeffs(theta)
    K = skew(w)
    K2 = K @ K
    R = np.eye(3) + a[..., None, None] * K + b[..., None, None] * K2
    V = np.eye(3) + b[..., None, None] * K + c[..., None, None] * K2
    return make(R, (V @ v[..., None])[..., 0])


def log(T: ArrayLike) -> F64:
    """Group logarithm ``(..., 4, 4) -> (..., 6)`` twists ``(v, w)``; inverse of :func:`exp`."""
    T = _as_f64(T)
    w = so3_log(T[..., :3, :3])
    d = _Vinv_coeff(np.linalg.norm(w, axis=-1))
    K = skew(w)
    Vinv = np.eye(3) - 0.5 * K + d[..., None, None] * (K @ K)
    v = (Vinv @ T[..., :3, 3, None])[..., 0]
    return np.concatenate([v, w], axis=-1)


# --------------------------------------------------------------------------------------------
# conversions
# --------------------------------------------------------------------------------------------


def from_xyz_rotvec(vec6: ArrayLike) -> F64:
    """``[x, y, z, rx, ry, rz]`` (translation, rotation vector) -> ``T``.

    Unlike :func:`exp`, the translation is taken as is (not through the left Jacobian):
    this is the layout of LeRobot's ``ee.x … ee.wz`` actions and of the network labels.
    """
    vec6 = _as_f64(vec6)
    if vec6.shape[-1:] != (6,):
        raise ShapeError(f"from_xyz_rotvec expects (..., 6); got {vec6.shape}")
    return make(so3_exp(vec6[..., 3:]), vec6[..., :3])


def to_xyz_rotvec(T: ArrayLike) -> F64:
    """``T`` -> ``[x, y, z, rx, ry, rz]``; inverse of :func:`from_xyz_rotvec`."""
    T = _as_f64(T)
    return np.concatenate([T[..., :3, 3], so3_log(T[..., :3, :3])], axis=-1)


def from_quat_xyz(quat_wxyz: ArrayLike, xyz: ArrayLike) -> F64:
    """``T`` from a quaternion ``(w, x, y, z)`` and a translation."""
    return make(quat_to_matrix(quat_wxyz), xyz)


def to_quat_xyz(T: ArrayLike) -> tuple[F64, F64]:
    """``(quat_wxyz, xyz)`` of ``T``."""
    T = _as_f64(T)
    return matrix_to_quat(T[..., :3, :3]), T[..., :3, 3].copy()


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


# --------------------------------------------------------------------------------------------
# sampling and interpolation
# --------------------------------------------------------------------------------------------


def random_uniform_box(
    rng: np.random.Generator,
    max_translation: ArrayLike,
    max_rotation: ArrayLike,
    size: int | tuple[int, ...] | None = None,
) -> F64:
    """Random displacement(s): translation uniform in ``±max_translation`` (m, per axis) and a
    rotation vector uniform in ``±max_rotation`` (rad, per axis). Rotations compose as
    ``so3_exp(rotvec)``, the label layout of :func:`to_xyz_rotvec`."""
    shape: tuple[int, ...] = () if size is None else ((size,) if isinstance(size, int) else tuple(size))
    mt = np.broadcast_to(_as_f64(max_translation), (3,))
    mr = np.broadcast_to(_as_f64(max_rotation), (3,))
    t = rng.uniform(-1.0, 1.0, (*shape, 3)) * mt
    r = rng.uniform(-1.0, 1.0, (*shape, 3)) * mr
    return from_xyz_rotvec(np.concatenate([t, r], axis=-1))


def random_rotation(rng: np.random.Generator, size: int | None = None) -> F64:
    """Uniformly distributed rotation matrices (Haar measure) from random unit quaternions."""
    shape = () if size is None else (size,)
    q = rng.normal(size=(*shape, 4))
    return quat_to_matrix(q)


def interpolate(T0: ArrayLike, T1: ArrayLike, s: ArrayLike) -> F64:
    """Pose a fraction ``s`` of the way from ``T0`` to ``T1``: translation linear, rotation along the
    geodesic (screw-free "decoupled" interpolation, what a Cartesian controller tracks)."""
    T0 = _as_f64(T0)
    T1 = _as_f64(T1)
    s = _as_f64(s)
    R0 = T0[..., :3, :3]
    dR = np.swapaxes(R0, -1, -2) @ T1[..., :3, :3]
    rv = so3_log(dR)
    R = R0 @ so3_exp(s[..., None] * rv)
    t = (1.0 - s[..., None]) * T0[..., :3, 3] + s[..., None] * T1[..., :3, 3]
    return make(R, t)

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
returns float64, except the plain-float single-pose fast paths the guard runs every cycle
(``rigidity_residual_one``, ``pose_distance``, ``so3_exp_one``, ``so3_log_one``: the same rule and the
same numbers to rounding). Near the identity the small-angle branches use Taylor series, so
``exp(log(T)) == T`` to machine precision there too (the tests check this, as jaxlie does).

SO(3) (rotation vectors, quaternions, Euler angles) lives in :mod:`skilladapt.geometry.so3`; every
name of it is importable from here too (``se3.so3_exp``). :data:`RIGID_ATOL` is the one rigidity tolerance.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from skilladapt.errors import InvalidTransformError, ShapeError

# SO(3) lives in its own module; its names are part of this one's API (se3.so3_exp, se3.skew, …)
from skilladapt.geometry.so3 import _SERIES, _SMALL, _as_f64, _V_coeffs  # noqa: F401 (se3._SMALL …)
from skilladapt.geometry.so3 import euler_xyz_to_matrix as euler_xyz_to_matrix
from skilladapt.geometry.so3 import geodesic_angle as geodesic_angle
from skilladapt.geometry.so3 import matrix_to_euler_xyz as matrix_to_euler_xyz
from skilladapt.geometry.so3 import matrix_to_quat as matrix_to_quat
from skilladapt.geometry.so3 import quat_to_matrix as quat_to_matrix
from skilladapt.geometry.so3 import random_rotation as random_rotation
from skilladapt.geometry.so3 import skew as skew
from skilladapt.geometry.so3 import so3_exp as so3_exp
from skilladapt.geometry.so3 import so3_exp_one as so3_exp_one
from skilladapt.geometry.so3 import so3_log as so3_log
from skilladapt.geometry.so3 import so3_log_one as so3_log_one
from skilladapt.types import F64

__all__ = [
    "RIGID_ATOL", "adjoint", "check_rigid", "check_vector", "compose", "euler_xyz_to_matrix", "exp",
    "from_quat_xyz", "from_xyz_rotvec", "geodesic_angle", "identity", "interpolate", "inverse", "is_rigid",
    "log", "make", "matrix_to_euler_xyz", "matrix_to_quat", "pose_distance", "project_to_se3", "quat_to_matrix",
    "random_rotation", "random_uniform_box", "rigidity_residual", "rigidity_residual_one", "rotation", "skew",
    "so3_exp", "so3_exp_one", "so3_log", "so3_log_one", "to_quat_xyz", "to_xyz_rotvec", "transform_points",
    "translation",
]  # fmt: skip

#: The package's one rigidity tolerance: orthonormality, determinant and last row (:func:`check_rigid`,
#: :func:`skilladapt.safety.validate_command`).
RIGID_ATOL = 1e-5

# --------------------------------------------------------------------------------------------
# construction and validation
# --------------------------------------------------------------------------------------------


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


def pose_distance(T_a: F64, T_b: F64) -> tuple[float, float]:
    """(translation in m, geodesic rotation angle in rad) between two single poses, in plain Python
    floats (the motion-safety guard runs this every cycle).

    The angle uses ``atan2(|vee(M - Mᵀ)|/2, (tr M - 1)/2)`` with ``M = R_aᵀ R_b``, accurate from 0 to π.
    """
    d = T_b[:3, 3] - T_a[:3, 3]
    dp = math.sqrt(float(d @ d))
    M = (T_a[:3, :3].T @ T_b[:3, :3]).tolist()
    sx, sy, sz = M[2][1] - M[1][2], M[0][2] - M[2][0], M[1][0] - M[0][1]
    s = 0.5 * math.sqrt(sx * sx + sy * sy + sz * sz)
    c = 0.5 * (M[0][0] + M[1][1] + M[2][2] - 1.0)
    return dp, math.atan2(s, c)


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
# SE(3) exp / log
# --------------------------------------------------------------------------------------------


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

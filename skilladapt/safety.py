"""Motion safety of rewritten end-effector commands (issue 7).

Rewriting a skill with a corrective transform ``C`` changes every EEF target the robot receives, so
this module sits between whatever produces commands (a recorded skill, a policy, the adapter) and
the robot, and decides, every cycle, whether a command may be sent, must be reduced, or must not be
sent at all. It is numpy only, float64 throughout, and imports neither ``sim`` nor ``integrations``.

What it enforces, and where the numbers come from:

* **Validation** (:func:`validate_command`, :func:`validate_correction`): no NaN (quiet or
  signalling, any sign) and no ±inf anywhere, numeric real dtype only, a known command layout and
  frame, and for transforms a rotation whose columns are unit length and mutually orthogonal within
  ``1e-5`` with determinant +1 and last row ``[0, 0, 0, 1]`` (libfranka rejects non-finite values and
  non-homogeneous poses the same way; MoveIt Servo rejects NaN commands). A rejection raises a
  subclass of :class:`skilladapt.errors.UnsafeCommandError` and nothing is sent.
* **Per-cycle limits** (:class:`SafetyLimits`, :class:`CommandGuard`): the step between consecutive
  *emitted* targets, in translation (m) and rotation (rad, geodesic). Limits are stored as speeds so
  they scale with the robot's ``control_dt``; the defaults, 0.4 m/s and 0.8 rad/s, are MoveIt Servo's
  order of magnitude (4 mm and 8 mrad per 10 ms cycle). Over the limit: clamp along the straight
  line / geodesic and report ``status="clamped"``, or reject, as configured. A target farther than a
  *jump* limit (default 5 cm / 0.25 rad) is always rejected: that is a discontinuity, not a lag.
* **The first command after (re)start** must be within 1 mm / 0.01 rad of the measured pose, or it
  is rejected. Getting from the measured pose to an adapted start pose (``T · C`` is a different
  pose) is a planned, velocity- and acceleration-limited transition (:func:`plan_transition`), never
  a jump.
* **Corrections** (:class:`CorrectionStamp`): a corrective transform is only applied while it is
  fresh, for the expected object and grasp, and inside the range the object's models were trained
  on (:class:`CorrectionBounds`). A failure latches one halt (:meth:`CommandGuard.accept_correction`).
* **Workspace** (:class:`WorkspaceBox`): emitted EEF positions stay inside an axis-aligned box;
  from outside the box only motion that does not increase the violation on any axis passes.

Every decision is logged on the ``skilladapt.safety`` logger: accepted commands at DEBUG, clamped
ones at INFO, rejections at WARNING, halts at ERROR.

Run ``python -m skilladapt.safety`` for the fuzz counts and the per-call overhead of
:meth:`CommandGuard.filter` (see :mod:`skilladapt.safety_bench`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from skilladapt import se3
from skilladapt.errors import (
    InvalidInputError,
    InvalidTransformError,
    ShapeError,
    SkillAdaptError,
    UnsafeCommandError,
)

F64 = NDArray[np.float64]

logger = logging.getLogger(__name__)
logger.addHandler(logging.NullHandler())  # a library: the application configures where records go

#: Tolerance on column unit length, column orthogonality (cosine) and the last row of a pose.
RIGID_ATOL = 1e-5
#: Largest absolute entry accepted in any command (m, rad, m/s, rad/s): anything bigger is not a
#: plausible EEF command and would overflow to inf in the products downstream.
MAX_ABS_VALUE = 1e6
#: Largest rotation-vector angle accepted in an ``xyz_rotvec`` command (rad).
MAX_ROTVEC_ANGLE = 2.0 * math.pi

Mode = Literal["clamp", "reject"]
Status = Literal["ok", "clamped"]


# --------------------------------------------------------------------------------------------
# errors
# --------------------------------------------------------------------------------------------


class NonFiniteCommandError(UnsafeCommandError, InvalidTransformError):
    """A command or transform contains NaN (quiet or signalling) or ±inf."""

    code = "non_finite"


class NonRigidCommandError(UnsafeCommandError, InvalidTransformError):
    """A pose or transform is not rigid: columns off unit length / orthogonality, det < 0, bad last row."""

    code = "non_rigid"


class ImplausibleCommandError(UnsafeCommandError, InvalidInputError):
    """A finite command whose magnitude is beyond anything an EEF command can mean."""

    code = "implausible"


class UnknownCommandLayoutError(UnsafeCommandError, InvalidInputError):
    """The command layout (or its dtype) is not one the safety layer knows."""

    code = "unknown_layout"


class CommandShapeError(UnknownCommandLayoutError, ShapeError):
    """The command's shape does not match its layout."""

    code = "bad_shape"


class UnknownFrameError(UnknownCommandLayoutError):
    """The command's frame is unknown or does not match its layout."""

    code = "unknown_frame"


class StepLimitExceededError(UnsafeCommandError):
    """The step from the last emitted command exceeds the per-cycle limit (``reject`` mode)."""

    code = "step_limit"


class JumpLimitExceededError(StepLimitExceededError):
    """The target is farther from the last emitted command than the jump limit (always rejected)."""

    code = "jump_limit"


class FirstCommandJumpError(UnsafeCommandError):
    """The first command after a (re)start is not within tolerance of the measured pose."""

    code = "first_command_jump"


class WorkspaceViolationError(UnsafeCommandError):
    """The target leaves the workspace box, or moves outward while outside it (``reject`` mode)."""

    code = "workspace"


class StaleCorrectionError(UnsafeCommandError):
    """A corrective transform that is too old (or stamped in the future)."""

    code = "stale_correction"


class MissingCorrectionError(StaleCorrectionError):
    """No corrective transform, or one without a :class:`CorrectionStamp`."""

    code = "missing_correction"


class CorrectionMismatchError(UnsafeCommandError):
    """A corrective transform computed for another object or another grasp."""

    code = "correction_mismatch"


class CorrectionOutOfRangeError(UnsafeCommandError):
    """A corrective transform larger than the range the object's models were trained on."""

    code = "correction_out_of_range"


class GuardHaltedError(UnsafeCommandError):
    """The guard is halted (or was never started): nothing runs until :meth:`CommandGuard.start`."""

    code = "halted"


class TransitionRefusedError(UnsafeCommandError):
    """A transition that would be longer or larger than the configured bounds."""

    code = "transition_refused"


def _code(exc: BaseException) -> str:
    return str(getattr(exc, "code", type(exc).__name__))


# --------------------------------------------------------------------------------------------
# limits, workspace, correction bounds
# --------------------------------------------------------------------------------------------


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise InvalidInputError(f"SafetyLimits.{name} must be a positive, finite number; got {value!r}")
    return value


@dataclass(frozen=True)
class SafetyLimits:
    """Per-robot motion limits. Speeds and accelerations are per second, so the per-cycle steps
    (:attr:`step_m`, :attr:`step_rad`) follow ``control_dt`` (:meth:`for_control_dt`).

    ``on_step_violation`` / ``on_workspace_violation``: ``"clamp"`` reduces the command and reports
    ``status="clamped"``; ``"reject"`` raises and sends nothing. ``halt_on_reject``: a rejected
    command also latches a halt (the careful default: a stream that produced one bad command is not
    trusted with the next until it is restarted from a measured pose).
    """

    control_dt: float = 0.01
    max_linear_speed: float = 0.4  # m/s  -> 4 mm per 10 ms cycle
    max_angular_speed: float = 0.8  # rad/s -> 8 mrad per 10 ms cycle
    max_linear_accel: float = 1.0  # m/s^2, transitions
    max_angular_accel: float = 2.0  # rad/s^2, transitions
    on_step_violation: Mode = "clamp"
    on_workspace_violation: Mode = "clamp"
    max_jump_m: float = 0.05
    max_jump_rad: float = 0.25
    first_command_tol_m: float = 1e-3
    first_command_tol_rad: float = 1e-2
    rigid_atol: float = RIGID_ATOL
    halt_on_reject: bool = True
    max_correction_age_s: float = 600.0
    max_transition_s: float = 30.0
    max_transition_m: float = 0.5
    max_transition_rad: float = math.pi

    def __post_init__(self) -> None:
        for name in (
            "control_dt",
            "max_linear_speed",
            "max_angular_speed",
            "max_linear_accel",
            "max_angular_accel",
            "max_jump_m",
            "max_jump_rad",
            "first_command_tol_m",
            "first_command_tol_rad",
            "rigid_atol",
            "max_correction_age_s",
            "max_transition_s",
            "max_transition_m",
            "max_transition_rad",
        ):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        for name in ("on_step_violation", "on_workspace_violation"):
            if getattr(self, name) not in ("clamp", "reject"):
                raise InvalidInputError(f"SafetyLimits.{name} must be 'clamp' or 'reject'; got {getattr(self, name)!r}")

    @property
    def step_m(self) -> float:
        """Largest translation between two consecutive emitted targets (m)."""
        return self.max_linear_speed * self.control_dt

    @property
    def step_rad(self) -> float:
        """Largest rotation between two consecutive emitted targets (rad)."""
        return self.max_angular_speed * self.control_dt

    def for_control_dt(self, control_dt: float) -> SafetyLimits:
        """The same speeds at another control period: per-cycle steps scale with ``control_dt``."""
        return replace(self, control_dt=control_dt)

    @classmethod
    def from_cycle_limits(
        cls, step_m: float = 0.004, step_rad: float = 0.008, control_dt: float = 0.01, **kw: Any
    ) -> SafetyLimits:
        """Limits given per cycle (MoveIt Servo style) rather than per second."""
        dt = _positive("control_dt", control_dt)
        return cls(
            control_dt=dt,
            max_linear_speed=_positive("step_m", step_m) / dt,
            max_angular_speed=_positive("step_rad", step_rad) / dt,
            **kw,
        )

    @classmethod
    def for_robot(cls, robot: Any, **kw: Any) -> SafetyLimits:
        """Defaults (or ``kw``) at ``robot.control_dt`` (any :class:`skilladapt.protocols.Robot`)."""
        return cls(control_dt=float(robot.control_dt), **kw)


def _vec3(value: ArrayLike, name: str) -> F64:
    arr = np.broadcast_to(np.asarray(value, dtype=np.float64), (3,)).copy()
    if not np.isfinite(arr).all():
        raise InvalidInputError(f"{name} must be finite; got {arr}")
    return arr


@dataclass(frozen=True, eq=False)
class WorkspaceBox:
    """Axis-aligned box (world frame, metres) that emitted EEF positions must stay in.

    Inward-only rule: from a position ``p_from`` outside the box, a target is allowed when on every
    axis it lies in ``[min(lo, p_from), max(hi, p_from)]``, i.e. no axis's violation grows and no
    axis that is inside leaves the box. Inside the box that is simply the box.
    """

    lo: ArrayLike  # stored as float64 (3,)
    hi: ArrayLike

    def __post_init__(self) -> None:
        lo = _vec3(self.lo, "WorkspaceBox.lo")
        hi = _vec3(self.hi, "WorkspaceBox.hi")
        if not (lo < hi).all():
            raise InvalidInputError(f"WorkspaceBox needs lo < hi on every axis; got lo={lo}, hi={hi}")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    def contains(self, p: ArrayLike) -> bool:
        p = np.asarray(p, dtype=np.float64)
        return bool(((p >= self.lo) & (p <= self.hi)).all())

    def allowed_range(self, p_from: ArrayLike) -> tuple[F64, F64]:
        """Per-axis interval a target may lie in when moving from ``p_from``."""
        p_from = np.asarray(p_from, dtype=np.float64)
        return np.minimum(self.lo, p_from), np.maximum(self.hi, p_from)

    def allows(self, p_from: ArrayLike, p_to: ArrayLike) -> bool:
        lo, hi = self.allowed_range(p_from)
        p_to = np.asarray(p_to, dtype=np.float64)
        return bool(((p_to >= lo) & (p_to <= hi)).all())

    def clamp(self, p_from: ArrayLike, p_to: ArrayLike) -> F64:
        """``p_to`` clipped into the allowed range; never farther from ``p_from`` on any axis."""
        lo, hi = self.allowed_range(p_from)
        return np.clip(np.asarray(p_to, dtype=np.float64), lo, hi)


@dataclass(frozen=True, eq=False)
class CorrectionBounds:
    """The range an object's alignment models were trained on, applied to ``C`` in the label layout
    (:func:`skilladapt.se3.to_xyz_rotvec`): ``|t_i| <= max_translation_m[i]`` and
    ``|rotvec_i| <= max_rotation_rad[i]``, each a scalar or one value per axis. The paper's coarse
    network covers ±0.30 m / ±60° per axis."""

    max_translation_m: F64 | float = 0.30
    max_rotation_rad: F64 | float = math.pi / 3.0  # 60°

    def __post_init__(self) -> None:
        t = _vec3(self.max_translation_m, "CorrectionBounds.max_translation_m")
        r = _vec3(self.max_rotation_rad, "CorrectionBounds.max_rotation_rad")
        if (t <= 0).any() or (r <= 0).any():
            raise InvalidInputError(f"CorrectionBounds must be positive; got translation {t}, rotation {r}")
        object.__setattr__(self, "max_translation_m", t)
        object.__setattr__(self, "max_rotation_rad", r)

    def violation(self, C_eef: F64) -> str | None:
        """Why ``C_eef`` is out of range, or ``None``."""
        x = se3.to_xyz_rotvec(C_eef)
        t_lim = np.asarray(self.max_translation_m)
        r_lim = np.asarray(self.max_rotation_rad)
        bad_t = np.abs(x[:3]) > t_lim
        bad_r = np.abs(x[3:]) > r_lim
        if not (bad_t.any() or bad_r.any()):
            return None
        parts = []
        for i in np.flatnonzero(bad_t):
            parts.append(f"translation {'xyz'[i]} = {x[i] * 1e3:.2f} mm beyond ±{t_lim[i] * 1e3:.2f} mm")
        for i in np.flatnonzero(bad_r):
            parts.append(f"rotation {'xyz'[i]} = {math.degrees(x[3 + i]):.3f}° beyond ±{math.degrees(r_lim[i]):.3f}°")
        return "; ".join(parts)


# --------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CommandLayout:
    """A command layout: the shape of one command and the frame it is expressed in."""

    name: str
    shape: tuple[int, ...]
    frame: Literal["world", "eef"]
    description: str


#: The layouts :func:`validate_command` knows. A chunk of ``K >= 1`` commands has shape ``(K, *shape)``.
LAYOUTS: dict[str, CommandLayout] = {
    "pose": CommandLayout("pose", (4, 4), "world", "absolute EEF target T_world_eef"),
    "delta_eef": CommandLayout("delta_eef", (4, 4), "eef", "EEF-frame displacement from the current target"),
    "twist_eef": CommandLayout("twist_eef", (6,), "eef", "EEF-frame (body) twist (v [m/s], w [rad/s])"),
    "twist_world": CommandLayout(
        "twist_world", (6,), "world", "world-frame twist at the EEF origin (v [m/s], w [rad/s])"
    ),
    "xyz_rotvec": CommandLayout("xyz_rotvec", (6,), "world", "absolute EEF target [x, y, z, rx, ry, rz] (m, rad)"),
}
FRAMES = ("world", "eef")


def _layout(layout: object) -> CommandLayout:
    spec = LAYOUTS.get(layout) if isinstance(layout, str) else None
    if spec is None:
        raise UnknownCommandLayoutError(f"unknown command layout {layout!r}; expected one of {sorted(LAYOUTS)}")
    return spec


def _real_array(x: object, what: str) -> F64:
    """``x`` as a float64 array, refusing anything that is not real numbers (bool, complex, object…)."""
    try:
        raw = x if isinstance(x, np.ndarray) else np.asarray(x)
    except (TypeError, ValueError) as exc:
        raise CommandShapeError(f"{what} is not a rectangular numeric array ({type(x).__name__}): {exc}") from exc
    if raw.dtype.kind not in "fiu":
        raise UnknownCommandLayoutError(
            f"{what} has dtype {raw.dtype} ({type(x).__name__}); expected real numbers (float or integer)"
        )
    try:
        with np.errstate(invalid="ignore"):  # a float32 signalling NaN warns on the cast; it is caught below
            return np.array(raw, dtype=np.float64)  # a copy: the caller cannot change it after validation
    except (TypeError, ValueError, OverflowError) as exc:  # pragma: no cover - numeric kinds convert
        raise UnknownCommandLayoutError(f"{what} cannot be converted to float64: {exc}") from exc


def _check_finite(arr: F64, what: str) -> None:
    finite = np.isfinite(arr)
    if finite.all():
        return
    bad = np.argwhere(~finite)
    idx = tuple(int(i) for i in bad[0])
    kind = "NaN" if np.isnan(arr[idx]) else ("+inf" if arr[idx] > 0 else "-inf")
    raise NonFiniteCommandError(
        f"{what} contains {kind} at index {idx} ({len(bad)} non-finite of {arr.size} values); "
        "expected finite float64 values, nothing was sent"
    )


def rigidity_violation(T: ArrayLike, atol: float = RIGID_ATOL) -> str | None:
    """Why ``T`` (``(..., 4, 4)``, finite) is not a rigid transform within ``atol``, or ``None``.

    Checked exactly as stated: each rotation column's length within ``atol`` of 1, the cosine
    between any two columns within ``atol`` of 0, ``det R > 0`` (no reflection) and the last row
    within ``atol`` of ``[0, 0, 0, 1]``. (:func:`skilladapt.se3.check_rigid` bounds ``RᵀR - I`` instead,
    which is about twice as strict on column length.)
    """
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    G = np.swapaxes(R, -1, -2) @ R  # G[i, j] = c_i · c_j
    norms = np.sqrt(np.diagonal(G, axis1=-2, axis2=-1))
    len_err = np.abs(norms - 1.0)
    if (len_err > atol).any():
        k = np.unravel_index(int(np.argmax(len_err)), len_err.shape)
        return (
            f"rotation column {k[-1]} has length {norms[k]:.9f} (|length - 1| = {len_err[k]:.3g}); expected "
            f"unit columns within {atol:g}" + (f" (chunk element {k[0]})" if len(k) > 1 else "")
        )
    with np.errstate(divide="ignore", invalid="ignore"):
        cos = G / (norms[..., :, None] * norms[..., None, :])
    off = np.abs(cos - np.eye(3) * cos)  # zero the diagonal
    if (off > atol).any():
        k = np.unravel_index(int(np.argmax(off)), off.shape)
        return (
            f"rotation columns {k[-2]} and {k[-1]} are not orthogonal (|cos| = {off[k]:.3g}); expected "
            f"orthogonal columns within {atol:g}" + (f" (chunk element {k[0]})" if len(k) > 2 else "")
        )
    det = np.linalg.det(R)
    if (det <= 0).any():
        return f"rotation has determinant {float(np.min(det)):.6f} (a reflection); expected +1"
    last = np.abs(T[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0]))
    if (last > atol).any():
        k = np.unravel_index(int(np.argmax(last)), last.shape)
        row = T[..., 3, :][k[:-1]]
        return f"last row is {np.array2string(row, precision=9)}; expected [0, 0, 0, 1] within {atol:g}"
    return None


def _rigid_violation_one(T: F64, atol: float) -> str | None:
    """:func:`rigidity_violation` for one finite 4x4, in plain Python floats (about 10x faster)."""
    m = T.tolist()
    cols = [(m[0][j], m[1][j], m[2][j]) for j in range(3)]
    norms = [math.sqrt(x * x + y * y + z * z) for x, y, z in cols]
    for j in range(3):
        if abs(norms[j] - 1.0) > atol:
            return (
                f"rotation column {j} has length {norms[j]:.9f} (|length - 1| = {abs(norms[j] - 1.0):.3g}); "
                f"expected unit columns within {atol:g}"
            )
    for i, j in ((0, 1), (0, 2), (1, 2)):
        a, b = cols[i], cols[j]
        cos = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) / (norms[i] * norms[j])
        if abs(cos) > atol:
            return (
                f"rotation columns {i} and {j} are not orthogonal (|cos| = {abs(cos):.3g}); expected orthogonal "
                f"columns within {atol:g}"
            )
    c0, c1, c2 = cols
    det = (
        c0[0] * (c1[1] * c2[2] - c1[2] * c2[1])
        - c0[1] * (c1[0] * c2[2] - c1[2] * c2[0])
        + c0[2] * (c1[0] * c2[1] - c1[1] * c2[0])
    )
    if det <= 0.0:
        return f"rotation has determinant {det:.6f} (a reflection); expected +1"
    last = m[3]
    if max(abs(last[0]), abs(last[1]), abs(last[2]), abs(last[3] - 1.0)) > atol:
        return f"last row is {last}; expected [0, 0, 0, 1] within {atol:g}"
    return None


def validate_command(
    command: ArrayLike,
    layout: str,
    *,
    frame: str | None = None,
    atol: float = RIGID_ATOL,
    max_abs: float = MAX_ABS_VALUE,
    allow_chunk: bool = True,
) -> F64:
    """Validate one command, or a chunk ``(K, …)`` of ``K >= 1``, and return it as a float64 copy.

    ``layout`` is one of :data:`LAYOUTS` (``"pose"``, ``"delta_eef"`` (4x4), ``"twist_eef"``,
    ``"twist_world"``, ``"xyz_rotvec"`` (6)); ``frame``, if given, must be ``"world"`` or ``"eef"`` and
    match the layout's frame. Raises (all :class:`UnsafeCommandError`): :class:`UnknownCommandLayoutError`
    (unknown layout, non-real dtype), :class:`UnknownFrameError`, :class:`CommandShapeError`,
    :class:`NonFiniteCommandError` (NaN, signalling NaN, ±inf), :class:`ImplausibleCommandError`
    (``|entry| > max_abs``, rotation vector angle > 2π), :class:`NonRigidCommandError` (4x4 layouts).
    """
    spec = _layout(layout)
    if frame is not None:
        if frame not in FRAMES:
            raise UnknownFrameError(f"unknown frame {frame!r} for a {spec.name} command; expected one of {FRAMES}")
        if frame != spec.frame:
            raise UnknownFrameError(
                f"a {spec.name} command ({spec.description}) is expressed in the {spec.frame!r} frame; got {frame!r}"
            )
    what = f"{spec.name} command"
    arr = _real_array(command, what)
    n = len(spec.shape)
    single = arr.shape == spec.shape
    chunk = allow_chunk and arr.ndim == n + 1 and arr.shape[1:] == spec.shape and arr.shape[0] >= 1
    if not (single or chunk):
        want = f"{spec.shape}" + (f" or (K, {', '.join(map(str, spec.shape))}) with K >= 1" if allow_chunk else "")
        raise CommandShapeError(f"{what} has shape {arr.shape}; expected {want} ({spec.description})")
    _check_finite(arr, what)
    peak = float(np.max(np.abs(arr)))
    if peak > max_abs:
        raise ImplausibleCommandError(
            f"{what} has an entry of magnitude {peak:.3g}; expected |entries| <= {max_abs:g} (m, rad, m/s, rad/s)"
        )
    if spec.shape == (4, 4):
        why = _rigid_violation_one(arr, atol) if arr.ndim == 2 else rigidity_violation(arr, atol)
        if why is not None:
            raise NonRigidCommandError(f"{what} is not a rigid transform: {why}; nothing was sent")
    elif spec.name == "xyz_rotvec":
        angle = float(np.max(np.linalg.norm(arr[..., 3:], axis=-1)))
        if angle > MAX_ROTVEC_ANGLE:
            raise ImplausibleCommandError(f"{what} has a rotation vector of angle {angle:.6g} rad; expected at most 2π")
    return arr


def validate_pose(T: ArrayLike, name: str = "pose", atol: float = RIGID_ATOL) -> F64:
    """A single 4x4 rigid pose (measured or commanded), as :func:`validate_command` ``"pose"``."""
    try:
        return validate_command(T, "pose", atol=atol, allow_chunk=False)
    except UnsafeCommandError as exc:
        raise type(exc)(f"{name}: {exc}") from None


def command_to_pose(
    command: ArrayLike, layout: str, T_world_eef_ref: ArrayLike | None = None, dt: float | None = None
) -> F64:
    """Validate a command of any layout and turn it into absolute ``T_world_eef`` target(s).

    ``pose`` / ``xyz_rotvec`` are absolute. ``delta_eef`` is applied as ``T_ref · Δ``, ``twist_eef`` as
    ``T_ref · exp(ξ dt)`` and ``twist_world`` (linear velocity of the EEF origin and angular velocity,
    both in the world frame) as ``p + v dt``, ``exp(w dt) R``; a chunk of relative commands is applied
    one after the other. Returns ``(4, 4)`` or ``(K, 4, 4)``, validated again.
    """
    spec = _layout(layout)
    arr = validate_command(command, layout)
    single = arr.shape == spec.shape
    chunk = arr[None] if single else arr
    if spec.name == "pose":
        out = chunk
    elif spec.name == "xyz_rotvec":
        out = se3.from_xyz_rotvec(chunk)
    else:
        if T_world_eef_ref is None:
            raise InvalidInputError(f"a {spec.name} command needs T_world_eef_ref, the pose it is relative to")
        T = validate_pose(T_world_eef_ref, "T_world_eef_ref")
        steps: F64 | None
        dt_s = 0.0
        if spec.name == "delta_eef":
            steps = chunk
        else:
            if dt is None or not math.isfinite(float(dt)) or float(dt) <= 0:
                raise InvalidInputError(f"a {spec.name} command needs a positive, finite dt; got {dt!r}")
            dt_s = float(dt)
            steps = se3.exp(chunk * dt_s) if spec.name == "twist_eef" else None
        out = np.empty((len(chunk), 4, 4))
        cur = T
        for k in range(len(chunk)):
            if steps is not None:
                cur = cur @ steps[k]
            else:  # twist_world
                v, w = chunk[k, :3] * dt_s, chunk[k, 3:] * dt_s
                cur = se3.make(se3.so3_exp(w) @ cur[:3, :3], cur[:3, 3] + v)
            out[k] = cur
    out = validate_command(out, "pose")
    return out[0] if single else out


# --------------------------------------------------------------------------------------------
# corrections
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class CorrectionStamp:
    """A corrective transform with what it is valid for: the object, the deployment grasp and when it
    was computed (seconds on the robot's clock, :meth:`skilladapt.protocols.Robot.now`)."""

    C_eef: F64
    object: str
    grasp_id: str
    created_at: float


def validate_correction(
    correction_like: object,
    *,
    expected_object: str,
    expected_grasp_id: str,
    now: float,
    max_age_s: float,
    bounds: CorrectionBounds | None = None,
    future_tolerance_s: float = 1e-3,
    atol: float = RIGID_ATOL,
) -> F64:
    """Return ``C_eef`` of a :class:`CorrectionStamp` if it may be applied now, else raise.

    Raises :class:`MissingCorrectionError` (``None`` or not a stamp), :class:`NonFiniteCommandError` /
    :class:`NonRigidCommandError` (C itself), :class:`CorrectionMismatchError` (object or grasp),
    :class:`StaleCorrectionError` (older than ``max_age_s``, or stamped more than
    ``future_tolerance_s`` in the future: clocks that disagree), :class:`CorrectionOutOfRangeError`
    (outside ``bounds``).
    """
    if correction_like is None:
        raise MissingCorrectionError(
            f"no corrective transform for object {expected_object!r}, grasp {expected_grasp_id!r}; "
            "expected a CorrectionStamp (align the deployment grasp first)"
        )
    if not isinstance(correction_like, CorrectionStamp):
        raise MissingCorrectionError(
            f"a corrective transform must come as a CorrectionStamp (C_eef, object, grasp_id, created_at); "
            f"got {type(correction_like).__name__}"
        )
    c = correction_like
    try:
        C = validate_command(c.C_eef, "pose", atol=atol, allow_chunk=False)
    except UnsafeCommandError as exc:
        raise type(exc)(f"corrective transform C_eef for {c.object!r}/{c.grasp_id!r}: {exc}") from None
    if c.object != expected_object:
        raise CorrectionMismatchError(
            f"corrective transform was computed for object {c.object!r}; expected {expected_object!r}"
        )
    if c.grasp_id != expected_grasp_id:
        raise CorrectionMismatchError(
            f"corrective transform for {c.object!r} was computed for grasp {c.grasp_id!r}; "
            f"expected grasp {expected_grasp_id!r} (re-align after a regrasp)"
        )
    try:
        created, t_now, max_age = float(c.created_at), float(now), float(max_age_s)
    except (TypeError, ValueError) as exc:
        raise StaleCorrectionError(f"correction timestamps must be numbers: {exc}") from None
    if not (math.isfinite(created) and math.isfinite(t_now)) or not max_age > 0:
        raise StaleCorrectionError(
            f"correction timestamps must be finite and max_age_s positive; got created_at={created}, "
            f"now={t_now}, max_age_s={max_age}"
        )
    age = t_now - created
    if age > max_age:
        raise StaleCorrectionError(
            f"corrective transform for {c.object!r}/{c.grasp_id!r} is {age:.3f} s old; expected at most {max_age:g} s"
        )
    if age < -future_tolerance_s:
        raise StaleCorrectionError(
            f"corrective transform is stamped {-age:.3f} s in the future (created_at={created}, now={t_now}); "
            "expected a timestamp from the robot's clock"
        )
    if bounds is not None:
        why = bounds.violation(C)
        if why is not None:
            raise CorrectionOutOfRangeError(
                f"corrective transform for {c.object!r} is outside the range its models were trained on: {why}"
            )
    return C


# --------------------------------------------------------------------------------------------
# the per-stream guard
# --------------------------------------------------------------------------------------------


def pose_distance(T_a: F64, T_b: F64) -> tuple[float, float]:
    """(translation in m, geodesic rotation angle in rad) between two single poses.

    The angle uses ``atan2(|vee(M - Mᵀ)|/2, (tr M - 1)/2)`` with ``M = R_aᵀ R_b``, accurate from 0 to π.
    """
    dp, _, theta, _ = _relative(T_a, T_b)
    return dp, theta


def _relative(T_a: F64, T_b: F64) -> tuple[float, F64, float, F64]:
    """(distance, translation difference, angle, M = R_aᵀ R_b) for single poses."""
    d = T_b[:3, 3] - T_a[:3, 3]
    dp = math.sqrt(float(d @ d))
    M = T_a[:3, :3].T @ T_b[:3, :3]
    m = M.tolist()
    sx, sy, sz = m[2][1] - m[1][2], m[0][2] - m[2][0], m[1][0] - m[0][1]
    s = 0.5 * math.sqrt(sx * sx + sy * sy + sz * sz)
    c = 0.5 * (m[0][0] + m[1][1] + m[2][2] - 1.0)
    return dp, d, math.atan2(s, c), M


def _rodrigues(x: float, y: float, z: float) -> F64:
    """Rotation matrix of one rotation vector (Taylor coefficients below 1e-6 rad, as in se3)."""
    th2 = x * x + y * y + z * z
    th = math.sqrt(th2)
    if th < 1e-6:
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


def _interpolate_one(T_a: F64, T_b: F64, s: float) -> F64:
    """:func:`skilladapt.se3.interpolate` for one pair of poses and one fraction, without the batching
    overhead (translation linear, rotation along the geodesic)."""
    _, d, theta, M = _relative(T_a, T_b)
    if theta > math.pi - 1e-3:  # the axis from M - Mᵀ is ill-conditioned near π: use the quaternion log
        rv = se3.so3_log(M)
    else:
        scale = 0.5 * (theta / math.sin(theta) if theta > 1e-8 else 1.0)
        rv = scale * np.array([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]])
    out = np.eye(4)
    out[:3, :3] = T_a[:3, :3] @ _rodrigues(*(s * rv).tolist())
    out[:3, 3] = T_a[:3, 3] + s * d
    return out


@dataclass(frozen=True, eq=False)
class GuardResult:
    """What the guard sent: ``T_out`` (4x4 world target), ``status`` and why it was reduced.

    ``step_m`` / ``step_rad``: the emitted step from the previous emitted target (or the measured pose).
    """

    T_out: F64
    status: Status
    reasons: tuple[str, ...] = ()
    cycle: int = 0
    step_m: float = 0.0
    step_rad: float = 0.0


@dataclass
class GuardStats:
    ok: int = 0
    clamped: int = 0
    rejected: int = 0
    halts: int = 0
    rejected_by: dict[str, int] = field(default_factory=dict)


class CommandGuard:
    """Stateful filter for one stream of absolute EEF targets ``T_world_eef``.

    ``start(T_measured)`` (re)arms it from the measured pose; ``filter(T_target)`` validates the target,
    applies the first-command rule, the jump and per-cycle step limits against the last *emitted*
    target, and the workspace box, then calls ``emit(T_out)`` (e.g. ``robot.servo_eef``) and returns a
    :class:`GuardResult`. A rejected command raises an :class:`UnsafeCommandError`, ``emit`` is not
    called, and (``limits.halt_on_reject``) the guard halts. ``halt()`` latches: every ``filter`` raises
    :class:`GuardHaltedError` until ``start()``; ``on_halt(reason)`` is called once per halt.
    """

    _SHRINK = 1.0 - 1e-9  # clamped steps land just inside the limit, never on it by rounding

    def __init__(
        self,
        limits: SafetyLimits | None = None,
        *,
        workspace: WorkspaceBox | None = None,
        emit: Callable[[F64], object] | None = None,
        on_halt: Callable[[str], object] | None = None,
        name: str = "eef",
    ) -> None:
        self.limits = limits if limits is not None else SafetyLimits()
        if not isinstance(self.limits, SafetyLimits):
            raise InvalidInputError(f"limits must be SafetyLimits; got {type(self.limits).__name__}")
        self.workspace = workspace
        self.emit = emit
        self.on_halt = on_halt
        self.name = name
        self.stats = GuardStats()
        self._last: F64 | None = None
        self._first = False
        self._halted = True
        self._halt_reason = "not started: call start(T_world_eef_measured) first"
        self._cycle = 0

    # state ----------------------------------------------------------------------------------

    @property
    def started(self) -> bool:
        return self._last is not None and not self._halted

    @property
    def halted(self) -> bool:
        return self._halted

    @property
    def halt_reason(self) -> str | None:
        return self._halt_reason if self._halted else None

    @property
    def last_emitted(self) -> F64 | None:
        """The last emitted target (the measured pose right after ``start``), a copy."""
        return None if self._last is None else self._last.copy()

    def start(self, T_world_eef_measured: ArrayLike) -> None:
        """(Re)arm from the measured EEF pose; the next command must be within the first-command tolerance."""
        T = validate_pose(T_world_eef_measured, "measured T_world_eef", self.limits.rigid_atol)
        self._last = T
        self._first = True
        self._halted = False
        self._halt_reason = ""
        self._cycle = 0
        logger.info("[%s] start from measured position %s", self.name, np.round(T[:3, 3], 6).tolist())

    def halt(self, reason: str = "halt requested") -> bool:
        """Latch a halt. Returns True (and calls ``on_halt`` once) if the guard was running."""
        if self._halted:
            logger.debug("[%s] halt (%s) while already halted: %s", self.name, reason, self._halt_reason)
            return False
        self._halted = True
        self._halt_reason = reason
        self.stats.halts += 1
        logger.error("[%s] HALT: %s", self.name, reason)
        if self.on_halt is not None:
            self.on_halt(reason)
        return True

    # corrections -----------------------------------------------------------------------------

    def accept_correction(
        self,
        correction: object,
        *,
        expected_object: str,
        expected_grasp_id: str,
        now: float,
        max_age_s: float | None = None,
        bounds: CorrectionBounds | None = None,
    ) -> F64:
        """:func:`validate_correction`; on failure halt (once) and re-raise, so nothing downstream runs."""
        try:
            C = validate_correction(
                correction,
                expected_object=expected_object,
                expected_grasp_id=expected_grasp_id,
                now=now,
                max_age_s=self.limits.max_correction_age_s if max_age_s is None else max_age_s,
                bounds=bounds,
                atol=self.limits.rigid_atol,
            )
        except UnsafeCommandError as exc:
            self._reject(exc, halt=True)
            raise
        logger.debug("[%s] correction accepted for %s/%s", self.name, expected_object, expected_grasp_id)
        return C

    # filtering -------------------------------------------------------------------------------

    def _reject(self, exc: UnsafeCommandError, halt: bool) -> None:
        code = _code(exc)
        self.stats.rejected += 1
        self.stats.rejected_by[code] = self.stats.rejected_by.get(code, 0) + 1
        logger.warning("[%s] rejected (%s): %s", self.name, code, exc)
        if halt and not isinstance(exc, GuardHaltedError):
            self.halt(f"{code}: {exc}")

    def _check_running(self) -> F64:
        if self._halted or self._last is None:
            raise GuardHaltedError(
                f"guard {self.name!r} is halted ({self._halt_reason}); nothing is sent until start() is called "
                "with the measured pose"
            )
        return self._last

    def _decide(self, target: ArrayLike, prev: F64, first: bool) -> GuardResult:
        lim = self.limits
        T = validate_command(target, "pose", atol=lim.rigid_atol, allow_chunk=False)
        dp, dth = pose_distance(prev, T)
        if first and (dp > lim.first_command_tol_m or dth > lim.first_command_tol_rad):
            raise FirstCommandJumpError(
                f"first command after start is {dp * 1e3:.3f} mm / {dth:.5f} rad from the measured pose; expected "
                f"within {lim.first_command_tol_m * 1e3:g} mm / {lim.first_command_tol_rad:g} rad "
                "(use plan_transition to reach an adapted start pose)"
            )
        if dp > lim.max_jump_m or dth > lim.max_jump_rad:
            raise JumpLimitExceededError(
                f"target is {dp * 1e3:.2f} mm / {dth:.4f} rad from the last emitted command; expected within the "
                f"jump limit {lim.max_jump_m * 1e3:g} mm / {lim.max_jump_rad:g} rad (plan a transition instead)"
            )
        reasons: list[str] = []
        step_m, step_rad = lim.step_m, lim.step_rad
        if dp > step_m or dth > step_rad:
            msg = (
                f"step {dp * 1e3:.4f} mm / {dth * 1e3:.4f} mrad exceeds the per-cycle limit {step_m * 1e3:g} mm / "
                f"{step_rad * 1e3:g} mrad (dt {lim.control_dt:g} s)"
            )
            if lim.on_step_violation == "reject":
                raise StepLimitExceededError(msg + "; rejected")
            s = min(step_m / dp if dp > step_m else 1.0, step_rad / dth if dth > step_rad else 1.0) * self._SHRINK
            T = _interpolate_one(prev, T, s)
            dp, dth = dp * s, dth * s
            reasons.append(msg + f"; clamped to {s:.4f} of it")
        if self.workspace is not None:
            p_from = prev[:3, 3]
            if not self.workspace.allows(p_from, T[:3, 3]):
                lo, hi = self.workspace.allowed_range(p_from)
                msg = (
                    f"target position {np.round(T[:3, 3], 6).tolist()} leaves the allowed range "
                    f"lo={np.round(lo, 6).tolist()} hi={np.round(hi, 6).tolist()} "
                    f"(workspace box, inward-only outside it)"
                )
                if lim.on_workspace_violation == "reject":
                    raise WorkspaceViolationError(msg + "; rejected")
                T = T.copy()
                T[:3, 3] = self.workspace.clamp(p_from, T[:3, 3])
                dp, dth = pose_distance(prev, T)
                reasons.append(msg + "; clamped into it")
        if reasons:  # a reduced command is checked again before it can be sent
            _check_finite(T, "clamped pose command")
            why = _rigid_violation_one(T, lim.rigid_atol)
            if why is not None:  # pragma: no cover - interpolation of rigid poses is rigid
                raise NonRigidCommandError(f"clamped pose command is not rigid: {why}")
        return GuardResult(T, "clamped" if reasons else "ok", tuple(reasons), self._cycle, dp, dth)

    def _decide_safely(self, target: ArrayLike, prev: F64, first: bool) -> GuardResult:
        try:
            return self._decide(target, prev, first)
        except SkillAdaptError:
            raise
        except Exception as exc:  # anything unforeseen is a rejection too, never a sent command
            raise UnsafeCommandError(f"command could not be checked ({type(exc).__name__}: {exc}); not sent") from exc

    def _commit(self, res: GuardResult) -> None:
        if self.emit is not None:
            try:
                self.emit(res.T_out)
            except Exception as exc:
                self.halt(f"emit failed: {type(exc).__name__}: {exc}")
                raise
        self._last = res.T_out
        self._first = False
        self._cycle += 1
        if res.status == "ok":
            self.stats.ok += 1
            if logger.isEnabledFor(logging.DEBUG):
                logger.debug(
                    "[%s] cycle %d ok: step %.4f mm %.4f mrad",
                    self.name,
                    res.cycle,
                    res.step_m * 1e3,
                    res.step_rad * 1e3,
                )
        else:
            self.stats.clamped += 1
            logger.info("[%s] cycle %d clamped: %s", self.name, res.cycle, " | ".join(res.reasons))

    def filter(self, T_world_eef_target: ArrayLike) -> GuardResult:
        """Check one absolute EEF target; emit it (possibly reduced) or raise and emit nothing."""
        try:
            prev = self._check_running()
            res = self._decide_safely(T_world_eef_target, prev, self._first)
        except UnsafeCommandError as exc:
            self._reject(exc, halt=self.limits.halt_on_reject)
            raise
        self._commit(res)
        return res

    def filter_chunk(self, T_world_eef_targets: ArrayLike) -> tuple[GuardResult, ...]:
        """Check a chunk ``(K, 4, 4)`` of consecutive targets as a whole: if any of them is rejected,
        none is emitted. Each one is checked against the previous (reduced) one, as if filtered in turn."""
        try:
            prev = self._check_running()
            chunk = validate_command(T_world_eef_targets, "pose", atol=self.limits.rigid_atol)
            if chunk.ndim == 2:
                chunk = chunk[None]
            first = self._first
            out = []
            for k in range(len(chunk)):
                res = self._decide_safely(chunk[k], prev, first)
                out.append(replace(res, cycle=self._cycle + k))
                prev, first = res.T_out, False
        except UnsafeCommandError as exc:
            self._reject(exc, halt=self.limits.halt_on_reject)
            raise
        for res in out:
            self._commit(res)
        return tuple(out)

    def validate_incoming(self, command: ArrayLike, layout: str, *, frame: str | None = None) -> F64:
        """:func:`validate_command` for a command *received* at the adapter's boundary (before it is
        rewritten with ``C``), counted and logged by this guard: a malformed one is rejected like a
        filtered command (and halts, with ``limits.halt_on_reject``); a halted guard refuses every one."""
        try:
            self._check_running()
            return validate_command(command, layout, frame=frame, atol=self.limits.rigid_atol)
        except UnsafeCommandError as exc:
            self._reject(exc, halt=self.limits.halt_on_reject)
            raise

    def filter_command(self, command: ArrayLike, layout: str) -> GuardResult:
        """Any single command layout, made absolute against the last emitted target (twists held for
        ``control_dt``), then :meth:`filter`."""
        try:
            prev = self._check_running()
            T = command_to_pose(command, layout, prev, self.limits.control_dt)
            if T.ndim != 2:
                raise CommandShapeError(f"filter_command takes one {layout} command, not a chunk of {len(T)}")
        except UnsafeCommandError as exc:
            self._reject(exc, halt=self.limits.halt_on_reject)
            raise
        return self.filter(T)

    def plan_transition(self, T_world_eef_goal: ArrayLike, profile: str = "min_jerk") -> F64:
        """A bounded path ``(N, 4, 4)`` from the last emitted target to ``T_world_eef_goal`` (the start
        excluded), to be fed to :meth:`filter` one sample per cycle. Refusals halt the guard."""
        try:
            prev = self._check_running()
            path = plan_transition(prev, T_world_eef_goal, self.limits, profile=profile)
        except UnsafeCommandError as exc:
            self._reject(exc, halt=True)
            raise
        return path[1:]


# --------------------------------------------------------------------------------------------
# transitions
# --------------------------------------------------------------------------------------------

_MJ_PEAK_V = 1.875  # max ds/dτ of 10τ³ - 15τ⁴ + 6τ⁵
_MJ_PEAK_A = 10.0 / math.sqrt(3.0)  # max |d²s/dτ²|


def _min_jerk(tau: F64) -> F64:
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)


def _trapezoid(tau: F64, v_peak: float, t_acc: float) -> F64:
    """Normalised trapezoidal profile on τ ∈ [0, 1]: accelerate for ``t_acc``, cruise at ``v_peak``, decelerate."""
    a = v_peak / t_acc
    s = np.where(
        tau < t_acc,
        0.5 * a * tau * tau,
        np.where(
            tau <= 1.0 - t_acc,
            0.5 * a * t_acc * t_acc + v_peak * (tau - t_acc),
            1.0 - 0.5 * a * (1.0 - tau) ** 2,
        ),
    )
    return np.clip(s, 0.0, 1.0)


def _path_limits(dp: float, dth: float, limits: SafetyLimits) -> tuple[float, float]:
    """Largest ds/dt and d²s/dt² of the path parameter s for a move of ``dp`` m and ``dth`` rad."""

    def lim(x: float, d: float) -> float:
        return x / d if d > 0 else math.inf

    vs = min(lim(limits.max_linear_speed, dp), lim(limits.max_angular_speed, dth))
    a_s = min(lim(limits.max_linear_accel, dp), lim(limits.max_angular_accel, dth))
    return vs, a_s


def transition_duration(dp: float, dth: float, limits: SafetyLimits, profile: str = "min_jerk") -> float:
    """Shortest duration (s) of a straight-line / geodesic move of ``dp`` m and ``dth`` rad whose peak
    linear and angular speeds and accelerations stay within ``limits``."""
    # the path is p(s), R(s) with s(t) in [0, 1]: speeds are dp·s', dth·s'; accelerations dp·s'', dth·s''
    vs, a_s = _path_limits(dp, dth, limits)
    if not math.isfinite(vs):
        return 0.0
    if profile == "min_jerk":
        return max(_MJ_PEAK_V / vs, math.sqrt(_MJ_PEAK_A / a_s))
    if profile == "trapezoid":
        if vs * vs / a_s >= 1.0:  # triangular: never reaches vs
            return 2.0 / math.sqrt(a_s)
        return 1.0 / vs + vs / a_s
    raise InvalidInputError(f"unknown transition profile {profile!r}; expected 'min_jerk' or 'trapezoid'")


def plan_transition(
    T_from: ArrayLike,
    T_to: ArrayLike,
    limits: SafetyLimits | None = None,
    dt: float | None = None,
    *,
    profile: str = "min_jerk",
) -> F64:
    """Poses ``(N, 4, 4)``, one per control cycle ``dt`` (default ``limits.control_dt``), from ``T_from``
    (``path[0]``, exactly) to ``T_to`` (``path[-1]``, exactly), translation on the straight line and
    rotation on the geodesic with one common time-scaling: minimum-jerk (default; continuous
    acceleration, which libfranka-style controllers want) or trapezoidal velocity. The peak linear /
    angular speed and acceleration, measured from the samples by finite differences, stay within
    ``limits``; every step is within the per-cycle limits, so :class:`CommandGuard` passes it unchanged.

    Refuses (:class:`TransitionRefusedError`) a move larger than ``limits.max_transition_m`` /
    ``max_transition_rad`` or longer than ``limits.max_transition_s``. ``N >= 2``.
    """
    lim = limits if limits is not None else SafetyLimits()
    dt = lim.control_dt if dt is None else _positive("dt", dt)
    A = validate_pose(T_from, "transition start T_from", lim.rigid_atol)
    B = validate_pose(T_to, "transition goal T_to", lim.rigid_atol)
    dp, dth = pose_distance(A, B)
    if dp > lim.max_transition_m or dth > lim.max_transition_rad:
        raise TransitionRefusedError(
            f"transition of {dp * 1e3:.1f} mm / {math.degrees(dth):.2f}° is larger than allowed "
            f"({lim.max_transition_m * 1e3:g} mm / {math.degrees(lim.max_transition_rad):g}°)"
        )
    duration = transition_duration(dp, dth, lim, profile)
    if duration > lim.max_transition_s:
        raise TransitionRefusedError(
            f"transition of {dp * 1e3:.1f} mm / {math.degrees(dth):.2f}° needs {duration:.2f} s within the speed and "
            f"acceleration limits; expected at most {lim.max_transition_s:g} s"
        )
    n = max(1, math.ceil(duration / dt))  # stretching to whole cycles only lowers speeds and accelerations
    tau = np.arange(n + 1, dtype=np.float64) / n
    if profile == "min_jerk":
        s = _min_jerk(tau)
    else:
        vs, a_s = _path_limits(dp, dth, lim)
        if not math.isfinite(vs):
            s = tau
        elif vs * vs / a_s >= 1.0:  # triangular, symmetric: ds/dτ peaks at 2 at τ = 1/2
            s = _trapezoid(tau, 2.0, 0.5)
        else:
            # the profile of length `duration` stretched uniformly to n·dt: in τ ∈ [0, 1] the cruise speed
            # is vs·duration and the acceleration phase lasts (vs / a_s) / duration
            s = _trapezoid(tau, vs * duration, (vs / a_s) / duration)
    s[0], s[-1] = 0.0, 1.0
    path = se3.interpolate(A, B, s)
    path[0], path[-1] = A, B
    return path


def measure_profile(poses: ArrayLike, dt: float) -> dict[str, float]:
    """Peak linear / angular speed (finite differences) and acceleration (second differences) of
    sampled poses ``(N, 4, 4)``: what a controller tracking them would see."""
    T = np.asarray(poses, dtype=np.float64)
    p = T[:, :3, 3]
    dR = np.swapaxes(T[:-1, :3, :3], -1, -2) @ T[1:, :3, :3]
    w = se3.so3_log(dR) / dt  # body-frame angular velocity per interval
    v = np.diff(p, axis=0) / dt
    w_world = (T[:-1, :3, :3] @ w[..., None])[..., 0]
    out = {
        "peak_linear_speed": float(np.max(np.linalg.norm(v, axis=-1))) if len(v) else 0.0,
        "peak_angular_speed": float(np.max(np.linalg.norm(w, axis=-1))) if len(w) else 0.0,
        "peak_linear_accel": 0.0,
        "peak_angular_accel": 0.0,
        "duration_s": (len(T) - 1) * dt,
    }
    if len(v) >= 2:
        out["peak_linear_accel"] = float(np.max(np.linalg.norm(np.diff(v, axis=0), axis=-1)) / dt)
        out["peak_angular_accel"] = float(np.max(np.linalg.norm(np.diff(w_world, axis=0), axis=-1)) / dt)
    return out


if __name__ == "__main__":  # pragma: no cover
    from skilladapt.safety_bench import main

    raise SystemExit(main())

"""Motion limits in physical units (:class:`SafetyLimits`), the workspace box (:class:`WorkspaceBox`)
and the range a correction must lie in (:class:`CorrectionBounds`).

Speeds (m/s, rad/s), accelerations (m/s², rad/s²) and jerks (m/s³, rad/s³) are per second of
*robot* time: the per-cycle steps follow ``control_dt``, the robot's cycle time
(:meth:`SafetyLimits.for_robot` reads ``robot.control_dt``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.types import F64

Mode = Literal["clamp", "reject"]

#: Shortest and longest cycle time (s) a robot may report: outside this range ``control_dt`` is a
#: unit mistake (ms for s) or a broken driver, not a control rate.
MIN_CONTROL_DT = 1e-4
MAX_CONTROL_DT = 1.0


def _positive(name: str, value: Any, *, allow_inf: bool = False) -> float:
    if isinstance(value, bool | str | bytes):
        raise InvalidInputError(f"SafetyLimits.{name} must be a positive number; got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"SafetyLimits.{name} must be a positive number; got {value!r}") from None
    if math.isnan(v) or v <= 0.0 or (math.isinf(v) and not allow_inf):
        what = "positive number (inf disables it)" if allow_inf else "positive, finite number"
        raise InvalidInputError(f"SafetyLimits.{name} must be a {what}; got {value!r}")
    return v


def check_control_dt(value: Any, where: str = "control_dt") -> float:
    """A cycle time in seconds, refused unless finite and in [:data:`MIN_CONTROL_DT`, :data:`MAX_CONTROL_DT`]."""
    dt = _positive(where, value)
    if not MIN_CONTROL_DT <= dt <= MAX_CONTROL_DT:
        raise InvalidInputError(
            f"{where} = {dt!r} s is not a plausible cycle time; expected {MIN_CONTROL_DT:g} s to {MAX_CONTROL_DT:g} s"
        )
    return dt


_FINITE = (
    "max_linear_speed",
    "max_angular_speed",
    "max_linear_accel",
    "max_angular_accel",
    "max_jump_m",
    "max_jump_rad",
    "first_command_tol_m",
    "first_command_tol_rad",
    "max_correction_age_s",
    "max_transition_s",
    "max_transition_m",
    "max_transition_rad",
)
_MAY_BE_INF = (
    "max_stream_linear_accel",
    "max_stream_angular_accel",
    "max_stream_linear_jerk",
    "max_stream_angular_jerk",
    "stale_timeout_s",
    "max_tracking_error_m",
    "max_tracking_error_rad",
)


@dataclass(frozen=True)
class SafetyLimits:
    """Per-robot motion limits against the robot's clock.

    Streamed commands (:class:`~skilladapt.safety.CommandGuard`): the EEF origin's (and, with
    ``tool_point_eef``, the tool point's) linear speed ``max_linear_speed``, acceleration
    ``max_stream_linear_accel`` and jerk ``max_stream_linear_jerk``; the angular speed, acceleration
    and jerk likewise; all measured by finite differences of consecutive *emitted* targets one
    ``control_dt`` apart (the defaults are libfranka's Cartesian limits rounded down: 10 m/s²,
    5000 m/s³, 25 rad/s², 12500 rad/s³; the speeds MoveIt Servo's order of magnitude, 0.4 m/s and
    0.8 rad/s). Planned transitions (:func:`~skilladapt.safety.plan_transition`) keep the gentler
    ``max_linear_accel`` / ``max_angular_accel``.

    ``on_step_violation`` / ``on_workspace_violation``: ``"clamp"`` reduces the command (to one that
    meets every limit and can still be braked within them) and reports ``status="clamped"``;
    ``"reject"`` raises and sends nothing. ``halt_on_reject``: a rejected command also latches a halt.

    ``stale_timeout_s`` (default 0.1 s, MoveIt Servo's): with a clock, a command arriving more than
    this after the previous one halts the stream instead of being sent. ``min_cycle_fraction``:
    with a clock, a command arriving less than this fraction of ``control_dt`` after the previous one
    is refused (the per-cycle limits would not bound the speed). ``max_tracking_error_m`` /
    ``_rad``: with a measured pose, the last emitted target may be at most this far from it.
    ``tool_point_eef``: an optional point (m, EEF frame, e.g. the held tool's tip) whose motion obeys
    the same linear limits and the workspace box as the EEF origin.
    """

    control_dt: float = 0.01
    max_linear_speed: float = 0.4  # m/s  -> 4 mm per 10 ms cycle
    max_angular_speed: float = 0.8  # rad/s -> 8 mrad per 10 ms cycle
    max_linear_accel: float = 1.0  # m/s^2, planned transitions
    max_angular_accel: float = 2.0  # rad/s^2, planned transitions
    max_stream_linear_accel: float = 10.0  # m/s^2, every streamed command
    max_stream_angular_accel: float = 25.0  # rad/s^2
    max_stream_linear_jerk: float = 5000.0  # m/s^3
    max_stream_angular_jerk: float = 12500.0  # rad/s^3
    on_step_violation: Mode = "clamp"
    on_workspace_violation: Mode = "clamp"
    max_jump_m: float = 0.05
    max_jump_rad: float = 0.25
    first_command_tol_m: float = 1e-3
    first_command_tol_rad: float = 1e-2
    halt_on_reject: bool = True
    max_correction_age_s: float = 600.0
    max_transition_s: float = 30.0
    max_transition_m: float = 0.5
    max_transition_rad: float = math.pi
    stale_timeout_s: float = 0.1
    min_cycle_fraction: float = 0.5
    max_tracking_error_m: float = 0.05
    max_tracking_error_rad: float = 0.35
    tool_point_eef: Any = None  # (3,) metres in the EEF frame, or None

    def __post_init__(self) -> None:
        object.__setattr__(self, "control_dt", check_control_dt(self.control_dt, "SafetyLimits.control_dt"))
        for name in _FINITE:
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        for name in _MAY_BE_INF:
            object.__setattr__(self, name, _positive(name, getattr(self, name), allow_inf=True))
        frac = float(self.min_cycle_fraction)
        if not 0.0 <= frac < 1.0:
            raise InvalidInputError(
                f"SafetyLimits.min_cycle_fraction must be in [0, 1); got {self.min_cycle_fraction!r}"
            )
        object.__setattr__(self, "min_cycle_fraction", frac)
        for name in ("on_step_violation", "on_workspace_violation"):
            if getattr(self, name) not in ("clamp", "reject"):
                raise InvalidInputError(f"SafetyLimits.{name} must be 'clamp' or 'reject'; got {getattr(self, name)!r}")
        if not isinstance(self.halt_on_reject, bool):
            raise InvalidInputError(f"SafetyLimits.halt_on_reject must be a bool; got {self.halt_on_reject!r}")
        if self.tool_point_eef is not None:
            tp = _vec3(self.tool_point_eef, "SafetyLimits.tool_point_eef")
            if float(np.linalg.norm(tp)) > 2.0:
                raise InvalidInputError(f"SafetyLimits.tool_point_eef is {tp} m from the EEF; expected within 2 m")
            object.__setattr__(self, "tool_point_eef", tuple(float(x) for x in tp))

    @property
    def step_m(self) -> float:
        """Largest translation between two consecutive emitted targets (m)."""
        return self.max_linear_speed * self.control_dt

    @property
    def step_rad(self) -> float:
        """Largest rotation between two consecutive emitted targets (rad)."""
        return self.max_angular_speed * self.control_dt

    def for_control_dt(self, control_dt: float) -> SafetyLimits:
        """The same physical limits at another control period: per-cycle steps scale with ``control_dt``."""
        return replace(self, control_dt=control_dt)

    @classmethod
    def from_cycle_limits(
        cls, step_m: float = 0.004, step_rad: float = 0.008, control_dt: float = 0.01, **kw: Any
    ) -> SafetyLimits:
        """Limits given per cycle (MoveIt Servo style) rather than per second."""
        dt = check_control_dt(control_dt)
        return cls(
            control_dt=dt,
            max_linear_speed=_positive("step_m", step_m) / dt,
            max_angular_speed=_positive("step_rad", step_rad) / dt,
            **kw,
        )

    @classmethod
    def for_robot(cls, robot: Any, **kw: Any) -> SafetyLimits:
        """Defaults (or ``kw``) at the cycle time the robot reports, ``robot.control_dt`` (checked)."""
        if "control_dt" in kw:
            raise InvalidInputError(
                "SafetyLimits.for_robot takes the cycle time from the robot; do not pass control_dt"
            )
        try:
            dt = robot.control_dt
        except AttributeError:
            raise InvalidInputError(f"{type(robot).__name__} reports no control_dt; expected a Robot") from None
        return cls(control_dt=check_control_dt(dt, f"{type(robot).__name__}.control_dt"), **kw)


def _vec3(value: ArrayLike, name: str) -> F64:
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=np.float64), (3,)).copy()
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a number or three numbers; got {value!r}") from exc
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
    (:func:`skilladapt.geometry.se3.to_xyz_rotvec`): ``|t_i| <= max_translation_m[i]`` and
    ``|rotvec_i| <= max_rotation_rad[i]``, each a scalar or one value per axis. The paper's coarse
    network covers ±0.30 m / ±60° per axis (the defaults)."""

    max_translation_m: F64 | float = 0.30
    max_rotation_rad: F64 | float = math.pi / 3.0  # 60°

    def __post_init__(self) -> None:
        t = _vec3(self.max_translation_m, "CorrectionBounds.max_translation_m")
        r = _vec3(self.max_rotation_rad, "CorrectionBounds.max_rotation_rad")
        if (t <= 0).any() or (r <= 0).any():
            raise InvalidInputError(f"CorrectionBounds must be positive; got translation {t}, rotation {r}")
        object.__setattr__(self, "max_translation_m", t)
        object.__setattr__(self, "max_rotation_rad", r)

    @classmethod
    def from_ranges(cls, ranges: Any, scale: float = 1.0) -> CorrectionBounds:
        """From a :class:`skilladapt.learning.dataset.Ranges` (``translation_m``, ``rotation_rad``), times ``scale``."""
        return cls(
            np.asarray(ranges.translation_m, dtype=np.float64) * float(scale),
            np.asarray(ranges.rotation_rad, dtype=np.float64) * float(scale),
        )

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

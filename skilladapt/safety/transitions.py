"""Planned transitions: a bounded path from the measured pose to an (adapted) start pose.

:func:`plan_transition` moves on the straight line / geodesic with one minimum-jerk (or trapezoidal)
time-scaling whose peak speed and acceleration stay within :class:`SafetyLimits`' transition limits;
:func:`measure_profile` measures the peaks (speed, acceleration, jerk) of any sampled path.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.geometry.se3 import pose_distance
from skilladapt.geometry.timing import MIN_JERK_PEAK_ACCEL, MIN_JERK_PEAK_VELOCITY, min_jerk
from skilladapt.safety.errors import TransitionRefusedError
from skilladapt.safety.limits import SafetyLimits, _positive
from skilladapt.safety.validation import validate_pose
from skilladapt.types import F64

_MJ_PEAK_V = MIN_JERK_PEAK_VELOCITY  # max ds/dτ of 10τ³ - 15τ⁴ + 6τ⁵
_MJ_PEAK_A = MIN_JERK_PEAK_ACCEL  # max |d²s/dτ²|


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
    A = validate_pose(T_from, "transition start T_from")
    B = validate_pose(T_to, "transition goal T_to")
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
        s = min_jerk(tau)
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
    """Peak linear / angular speed (first differences), acceleration (second differences) and jerk
    (third differences) of sampled poses ``(N, 4, 4)`` one ``dt`` apart: what a controller tracking
    them would see. Angular rates are world-frame (``log(R_{k+1} R_kᵀ) / dt``)."""
    T = np.asarray(poses, dtype=np.float64)
    dt = float(dt)
    p = T[:, :3, 3]
    v = np.diff(p, axis=0) / dt
    w = se3.so3_log(T[1:, :3, :3] @ np.swapaxes(T[:-1, :3, :3], -1, -2)) / dt if len(T) >= 2 else np.zeros((0, 3))

    def peak(x: F64) -> float:
        return float(np.max(np.linalg.norm(x, axis=-1))) if len(x) else 0.0

    a, al = np.diff(v, axis=0) / dt, np.diff(w, axis=0) / dt
    j, jw = np.diff(a, axis=0) / dt, np.diff(al, axis=0) / dt
    return {
        "peak_linear_speed": peak(v),
        "peak_angular_speed": peak(w),
        "peak_linear_accel": peak(a),
        "peak_angular_accel": peak(al),
        "peak_linear_jerk": peak(j),
        "peak_angular_jerk": peak(jw),
        "duration_s": (len(T) - 1) * dt,
    }

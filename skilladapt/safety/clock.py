"""Checks against the robot's clock and measured pose: stale commands, cycle time, tracking error."""

from __future__ import annotations

import math
from collections.abc import Callable

from skilladapt.geometry.se3 import pose_distance
from skilladapt.safety.errors import CycleTimeError, StaleCommandError, TrackingErrorExceededError
from skilladapt.safety.limits import SafetyLimits
from skilladapt.types import F64


def robot_time(clock: Callable[[], float]) -> float:
    """The robot clock's reading (s), or :class:`CycleTimeError` when it is not a finite number."""
    try:
        t = clock()
        if isinstance(t, bool | str | bytes):
            raise TypeError(f"a {type(t).__name__}")
        t = float(t)
    except (TypeError, ValueError) as exc:
        raise CycleTimeError(f"the robot clock returned no number ({exc}); expected seconds") from None
    if not math.isfinite(t):
        raise CycleTimeError(f"the robot clock returned {t}; expected a finite time in seconds")
    return t


def check_stale(lim: SafetyLimits, gap_s: float) -> None:
    """No command for more than ``lim.stale_timeout_s`` of robot time: the stream must halt."""
    if gap_s > lim.stale_timeout_s:
        raise StaleCommandError(
            f"no command for {gap_s:.4f} s of robot time; expected one within {lim.stale_timeout_s:g} s "
            "(the stream halted; re-arm it from the measured pose)"
        )


def check_cycle(lim: SafetyLimits, gap_s: float) -> None:
    """Commands closer than ``lim.min_cycle_fraction`` of a cycle: the per-cycle limits would not bound the speed."""
    if gap_s < lim.min_cycle_fraction * lim.control_dt:
        raise CycleTimeError(
            f"command {gap_s * 1e3:.3f} ms of robot time after the previous one; the limits are set for "
            f"a {lim.control_dt * 1e3:g} ms cycle (expected at least {lim.min_cycle_fraction:g} of it)"
        )


def check_tracking(lim: SafetyLimits, T_last_target: F64, T_measured: F64) -> None:
    """The last emitted target too far from the measured EEF: the robot is not following."""
    dp, dth = pose_distance(T_last_target, T_measured)
    if dp > lim.max_tracking_error_m or dth > lim.max_tracking_error_rad:
        raise TrackingErrorExceededError(
            f"the last target is {dp * 1e3:.2f} mm / {dth:.4f} rad from the measured EEF pose; expected "
            f"within {lim.max_tracking_error_m * 1e3:g} mm / {lim.max_tracking_error_rad:g} rad "
            "(the robot is not following)"
        )

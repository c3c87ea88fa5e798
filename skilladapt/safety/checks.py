"""What one guard decision checks and returns: the first-command rule, the jump limit, the result of a
filtered command and the guard's counters (:class:`~skilladapt.safety.guard.CommandGuard` uses them;
re-exported there)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from skilladapt.safety.errors import FirstCommandJumpError, JumpLimitExceededError
from skilladapt.safety.limits import SafetyLimits
from skilladapt.types import F64

Status = Literal["ok", "clamped"]


def check_first_command(lim: SafetyLimits, dp: float, dth: float) -> None:
    """The first command after (re)arming must be within the first-command tolerance of the measured pose."""
    if dp > lim.first_command_tol_m or dth > lim.first_command_tol_rad:
        raise FirstCommandJumpError(
            f"first command after start is {dp * 1e3:.3f} mm / {dth:.5f} rad from the measured pose; expected "
            f"within {lim.first_command_tol_m * 1e3:g} mm / {lim.first_command_tol_rad:g} rad "
            "(use plan_transition to reach an adapted start pose)"
        )


def check_jump(lim: SafetyLimits, dp: float, dth: float) -> None:
    """A target farther than the jump limit from the last emitted one is a discontinuity: always rejected."""
    if dp > lim.max_jump_m or dth > lim.max_jump_rad:
        raise JumpLimitExceededError(
            f"target is {dp * 1e3:.2f} mm / {dth:.4f} rad from the last emitted command; expected within the "
            f"jump limit {lim.max_jump_m * 1e3:g} mm / {lim.max_jump_rad:g} rad (plan a transition instead)"
        )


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

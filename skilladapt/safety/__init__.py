"""Motion safety of rewritten end-effector commands.

Rewriting a skill with a corrective transform ``C`` changes every EEF target the robot receives, so
this package sits between whatever produces commands (a recorded skill, a policy, the adapter) and
the robot, and decides, every cycle, whether a command may be sent, must be reduced, or must not be
sent at all. It is numpy only, float64 throughout, and imports neither ``sim`` nor ``integrations``
(except the fuzz bench, which drives the integration routes).

* :mod:`~skilladapt.safety.errors` — the typed refusals (all :class:`skilladapt.errors.UnsafeCommandError`).
* :mod:`~skilladapt.safety.limits` — :class:`SafetyLimits` (speed, acceleration, jerk per second of robot
  time, stale-command timeout, tracking error, tool point), :class:`WorkspaceBox`, :class:`CorrectionBounds`.
* :mod:`~skilladapt.safety.validation` — :func:`validate_command`, :func:`command_to_pose` (any command kind
  of :mod:`skilladapt.geometry.commands`, the one registry), :func:`validate_correction`,
  :func:`check_confidence`, :class:`CorrectionStamp`; one rigidity rule and tolerance, :mod:`skilladapt.geometry.se3`'s;
  one finiteness check.
* :mod:`~skilladapt.safety.rate` — the speed / acceleration / jerk limiter of one streamed command.
* :mod:`~skilladapt.safety.clock` — checks against the robot's clock and measured pose (stale
  commands, cycle time, tracking error).
* :mod:`~skilladapt.safety.guard` — :class:`CommandGuard` (thread-safe check-and-emit, latching halts);
  :mod:`~skilladapt.safety.checks` — its first-command and jump rules, :class:`GuardResult`, :class:`GuardStats`.
* :mod:`~skilladapt.safety.routes` — :data:`DEFAULT_GUARD` and :func:`resolve_guard` (every route is
  guarded unless ``guard=None``, which warns once).
* :mod:`~skilladapt.safety.actions` — :class:`~skilladapt.safety.actions.ActionGuard`, the dict-action
  check of the LeRobot safety step.
* :mod:`~skilladapt.safety.transitions` — :func:`plan_transition` (the minimum-jerk profile of
  :mod:`skilladapt.geometry.timing`), :func:`measure_profile`.
* :mod:`~skilladapt.safety.fuzz` — ``python -m skilladapt.integrations.fuzz``: a fuzz benchmark per route (cases in
  :mod:`~skilladapt.safety.fuzz_cases`, the thread and timing checks in :mod:`~skilladapt.safety.fuzz_threads`).

Every decision is logged on the ``skilladapt.safety`` logger: accepted commands at DEBUG, clamped
ones at INFO, rejections at WARNING, halts at ERROR.
"""

from __future__ import annotations

from skilladapt.errors import (
    InvalidInputError,
    InvalidTransformError,
    ShapeError,
    SkillAdaptError,
    UnsafeCommandError,
)
from skilladapt.geometry.se3 import pose_distance
from skilladapt.safety.errors import (
    AccelerationLimitExceededError,
    CommandShapeError,
    CorrectionMismatchError,
    CorrectionOutOfRangeError,
    CycleTimeError,
    FirstCommandJumpError,
    GuardHaltedError,
    ImplausibleCommandError,
    JerkLimitExceededError,
    JumpLimitExceededError,
    MeasurementFailedError,
    MissingActionKeyError,
    MissingCorrectionError,
    NoFeasibleCommandError,
    NonFiniteCommandError,
    NonRigidCommandError,
    PolicyFailedError,
    StaleCommandError,
    StaleCorrectionError,
    StepLimitExceededError,
    TrackingErrorExceededError,
    TransitionRefusedError,
    UnknownCommandLayoutError,
    UnknownFrameError,
    UntrustedCorrectionError,
    WorkspaceUnreachableError,
    WorkspaceViolationError,
    error_code,
)
from skilladapt.safety.guard import CommandGuard, GuardResult, GuardStats, logger
from skilladapt.safety.limits import (
    MAX_CONTROL_DT,
    MIN_CONTROL_DT,
    CorrectionBounds,
    Mode,
    SafetyLimits,
    WorkspaceBox,
    check_control_dt,
)
from skilladapt.safety.routes import DEFAULT_GUARD, GuardDisabledWarning, resolve_guard
from skilladapt.safety.transitions import measure_profile, plan_transition, transition_duration
from skilladapt.safety.validation import (
    FRAMES,
    LAYOUTS,
    MAX_ABS_VALUE,
    MAX_ROTVEC_ANGLE,
    CommandLayout,
    CorrectionStamp,
    check_confidence,
    combined_confidence,
    command_to_pose,
    describe_non_rigid,
    validate_command,
    validate_correction,
    validate_pose,
)
from skilladapt.types import F64 as F64  # re-exported: callers use sf.F64

__all__ = [
    "DEFAULT_GUARD",
    "FRAMES",
    "LAYOUTS",
    "MAX_ABS_VALUE",
    "MAX_CONTROL_DT",
    "MAX_ROTVEC_ANGLE",
    "MIN_CONTROL_DT",
    "AccelerationLimitExceededError",
    "CommandGuard",
    "CommandLayout",
    "CommandShapeError",
    "CorrectionBounds",
    "CorrectionMismatchError",
    "CorrectionOutOfRangeError",
    "CorrectionStamp",
    "CycleTimeError",
    "FirstCommandJumpError",
    "GuardDisabledWarning",
    "GuardHaltedError",
    "GuardResult",
    "GuardStats",
    "ImplausibleCommandError",
    "InvalidInputError",
    "InvalidTransformError",
    "JerkLimitExceededError",
    "JumpLimitExceededError",
    "MeasurementFailedError",
    "MissingActionKeyError",
    "MissingCorrectionError",
    "Mode",
    "NoFeasibleCommandError",
    "NonFiniteCommandError",
    "NonRigidCommandError",
    "PolicyFailedError",
    "SafetyLimits",
    "ShapeError",
    "SkillAdaptError",
    "StaleCommandError",
    "StaleCorrectionError",
    "StepLimitExceededError",
    "TrackingErrorExceededError",
    "TransitionRefusedError",
    "UnknownCommandLayoutError",
    "UnknownFrameError",
    "UnsafeCommandError",
    "UntrustedCorrectionError",
    "WorkspaceBox",
    "WorkspaceUnreachableError",
    "WorkspaceViolationError",
    "check_confidence",
    "check_control_dt",
    "combined_confidence",
    "command_to_pose",
    "describe_non_rigid",
    "error_code",
    "logger",
    "measure_profile",
    "plan_transition",
    "pose_distance",
    "resolve_guard",
    "transition_duration",
    "validate_command",
    "validate_correction",
    "validate_pose",
]

"""The motion-safety layer's errors: every refusal is an :class:`~skilladapt.errors.UnsafeCommandError`.

Each class carries a short ``code`` (``"non_finite"``, ``"step_limit"`` …) used in the guard's
statistics (:attr:`CommandGuard.stats.rejected_by`) and its log records.
"""

from __future__ import annotations

from skilladapt.errors import (
    InvalidInputError,
    InvalidTransformError,
    ShapeError,
    UnsafeCommandError,
)


class NonFiniteCommandError(UnsafeCommandError, InvalidTransformError):
    """A command or transform contains NaN (quiet or signalling) or ±inf."""

    code = "non_finite"


class NonRigidCommandError(UnsafeCommandError, InvalidTransformError):
    """A pose or transform is not rigid (:func:`skilladapt.geometry.se3.rigidity_residual` above the tolerance)."""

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


class MissingActionKeyError(UnsafeCommandError, InvalidInputError):
    """An action (or observation) lacks an entry the safety layer needs."""

    code = "missing_key"


class StepLimitExceededError(UnsafeCommandError):
    """The step from the last emitted command exceeds the speed limit (``reject`` mode)."""

    code = "step_limit"


class AccelerationLimitExceededError(StepLimitExceededError):
    """The command would change the velocity faster than the acceleration limit (``reject`` mode)."""

    code = "accel_limit"


class JerkLimitExceededError(StepLimitExceededError):
    """The command would change the acceleration faster than the jerk limit (``reject`` mode)."""

    code = "jerk_limit"


class NoFeasibleCommandError(StepLimitExceededError):
    """No command meets every limit from the current motion, not even braking: the stream halts."""

    code = "no_feasible_command"


class JumpLimitExceededError(StepLimitExceededError):
    """The target is farther from the last emitted command than the jump limit (always rejected)."""

    code = "jump_limit"


class FirstCommandJumpError(UnsafeCommandError):
    """The first command after a (re)start is not within tolerance of the measured pose."""

    code = "first_command_jump"


class WorkspaceViolationError(UnsafeCommandError):
    """The target leaves the workspace box, or moves outward while outside it (``reject`` mode)."""

    code = "workspace"


class WorkspaceUnreachableError(NoFeasibleCommandError, WorkspaceViolationError):
    """The motion cannot be kept inside the workspace box within the limits: the stream halts."""

    code = "workspace_unreachable"


class StaleCommandError(UnsafeCommandError):
    """No command arrived for longer than the stale-command timeout (robot time): the stream halted."""

    code = "stale_command"


class CycleTimeError(UnsafeCommandError):
    """Commands arrive faster than the configured cycle time (robot time), or the robot's cycle time
    differs from the one the limits were set for: the per-cycle limits would not bound the speed."""

    code = "cycle_time"


class TrackingErrorExceededError(UnsafeCommandError):
    """The last emitted target is too far from the measured EEF pose (the robot is not following)."""

    code = "tracking_error"


class MeasurementFailedError(UnsafeCommandError):
    """The robot's pose or clock could not be read (the driver raised): nothing is sent, the stream halts."""

    code = "measurement_failed"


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


class UntrustedCorrectionError(UnsafeCommandError):
    """A correction whose confidence is not a finite number in [0, 1], or is below the minimum."""

    code = "untrusted_correction"


class GuardHaltedError(UnsafeCommandError):
    """The guard is halted (or was never started): nothing runs until it is re-armed from a measured pose."""

    code = "halted"


class PolicyFailedError(UnsafeCommandError):
    """The wrapped policy (or another command source) raised: nothing was sent and the guard halted."""

    code = "policy_failed"


class TransitionRefusedError(UnsafeCommandError):
    """A transition that would be longer or larger than the configured bounds."""

    code = "transition_refused"


def error_code(exc: BaseException) -> str:
    """The short code of a refusal (its class's ``code``, else the class name)."""
    return str(getattr(exc, "code", type(exc).__name__))


_code = error_code

"""CommandGuard: the per-stream filter between whatever produces EEF targets and the robot.

Every cycle it validates the target, applies the first-command rule and the jump limit against the
last *emitted* target, the speed / acceleration / jerk limits of :mod:`skilladapt.safety.rate`, the
workspace box, and with a clock (robot time) the stale-command timeout and the cycle-time check, and
with a measured pose the tracking-error limit; then it emits the target (possibly reduced) or raises
and emits nothing. A lock makes check-and-emit atomic: several threads may share one guard, every
emitted step is checked against the one emitted before it, and nothing is emitted after
:meth:`CommandGuard.halt` returns.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from skilladapt.errors import InvalidInputError, SkillAdaptError, UnsafeCommandError
from skilladapt.geometry import se3
from skilladapt.geometry.se3 import pose_distance
from skilladapt.safety.checks import GuardResult as GuardResult
from skilladapt.safety.checks import GuardStats as GuardStats
from skilladapt.safety.checks import Status as Status
from skilladapt.safety.checks import check_first_command, check_jump
from skilladapt.safety.clock import check_cycle, check_stale, check_tracking, robot_time
from skilladapt.safety.errors import (
    AccelerationLimitExceededError,
    CommandShapeError,
    CycleTimeError,
    FirstCommandJumpError,
    GuardHaltedError,
    JerkLimitExceededError,
    MeasurementFailedError,
    NoFeasibleCommandError,
    StaleCommandError,
    StepLimitExceededError,
    TrackingErrorExceededError,
    WorkspaceUnreachableError,
    WorkspaceViolationError,
    error_code,
)
from skilladapt.safety.limits import CorrectionBounds, SafetyLimits, WorkspaceBox
from skilladapt.safety.rate import StreamState, in_box, limit_rate, rates_of, violations
from skilladapt.safety.transitions import plan_transition
from skilladapt.safety.validation import command_to_pose, validate_command, validate_correction, validate_pose
from skilladapt.types import F64

logger = logging.getLogger("skilladapt.safety")
logger.addHandler(logging.NullHandler())  # a library: the application configures where records go

_BY_KIND: dict[str, type[StepLimitExceededError]] = {
    "speed": StepLimitExceededError,
    "accel": AccelerationLimitExceededError,
    "jerk": JerkLimitExceededError,
}


class CommandGuard:
    """Stateful filter for one stream of absolute EEF targets ``T_world_eef``.

    ``robot`` (optional, any :class:`skilladapt.protocols.Robot`): the limits default to
    :meth:`SafetyLimits.for_robot` (and given limits must have the robot's ``control_dt``), the clock
    is ``robot.now`` (robot time), :meth:`start` / :meth:`reset` read the measured pose from
    ``robot.eef_pose()`` and every :meth:`filter` checks the tracking error against it. ``clock``: a
    zero-argument callable returning robot time (s), for a guard without a robot.

    ``start(T_measured)`` arms it (without a robot the caller's measured pose is the only one there
    is); ``reset()`` re-arms from the pose the robot reports. ``filter(T_target)`` checks and emits
    (``emit(T_out)``, e.g. ``robot.servo_eef``) and returns a :class:`GuardResult`; a rejection raises
    an :class:`UnsafeCommandError`, emits nothing and (``limits.halt_on_reject``) halts. ``halt()``
    latches: every ``filter`` raises :class:`GuardHaltedError` until re-armed; ``on_halt(reason)`` is
    called once per halt.
    """

    def __init__(
        self,
        limits: SafetyLimits | None = None,
        *,
        workspace: WorkspaceBox | None = None,
        emit: Callable[[F64], object] | None = None,
        on_halt: Callable[[str], object] | None = None,
        name: str = "eef",
        robot: Any = None,
        clock: Callable[[], float] | None = None,
    ) -> None:
        if limits is None:
            limits = SafetyLimits.for_robot(robot) if robot is not None else SafetyLimits()
        if not isinstance(limits, SafetyLimits):
            raise InvalidInputError(f"limits must be SafetyLimits; got {type(limits).__name__}")
        if workspace is not None and not isinstance(workspace, WorkspaceBox):
            raise InvalidInputError(f"workspace must be a WorkspaceBox; got {type(workspace).__name__}")
        if robot is not None:
            robot_dt = SafetyLimits.for_robot(robot).control_dt
            if abs(robot_dt - limits.control_dt) > 1e-9 * robot_dt:
                raise CycleTimeError(
                    f"the limits are set for a {limits.control_dt:g} s cycle but the robot runs at {robot_dt:g} s; "
                    "expected SafetyLimits.for_robot(robot) (per-cycle steps follow the robot's cycle time)"
                )
            if clock is None:
                clock = robot.now
        if clock is not None and not callable(clock):
            raise InvalidInputError(f"clock must be a zero-argument callable returning robot time; got {clock!r}")
        self.limits = limits
        self.workspace = workspace
        self.emit = emit
        self.on_halt = on_halt
        self.name = name
        self.robot = robot
        self.clock = clock
        self.stats = GuardStats()
        self._lock = threading.RLock()
        self._state: StreamState | None = None
        self._t_last: float | None = None
        self._first = False
        self._halted = True
        self._halt_reason = "not started: call start(T_world_eef_measured) or reset() first"
        self._cycle = 0

    # state ----------------------------------------------------------------------------------

    @property
    def _last(self) -> F64 | None:
        return None if self._state is None else self._state.T

    @property
    def started(self) -> bool:
        return self._state is not None and not self._halted

    @property
    def halted(self) -> bool:
        return self._halted

    @property
    def halt_reason(self) -> str | None:
        return self._halt_reason if self._halted else None

    @property
    def last_emitted(self) -> F64 | None:
        """The last emitted target (the measured pose right after ``start``), a copy."""
        with self._lock:
            return None if self._state is None else self._state.T.copy()

    def _measured_from_robot(self, robot: Any) -> F64:
        try:
            T = robot.eef_pose()
        except AttributeError:
            raise InvalidInputError(f"{type(robot).__name__} has no eef_pose(); expected a Robot") from None
        return validate_pose(T, f"measured T_world_eef reported by {type(robot).__name__}")

    def start(self, T_world_eef_measured: ArrayLike | None = None) -> None:
        """(Re)arm from the measured EEF pose (at rest); the next command must be within the first-command
        tolerance of it. With a ``robot`` the pose is the one it reports, and a pose given here must agree
        with it within that tolerance."""
        with self._lock:
            if self.robot is not None:
                T = self._measured_from_robot(self.robot)
                if T_world_eef_measured is not None:
                    given = validate_pose(T_world_eef_measured, "measured T_world_eef")
                    dp, dth = pose_distance(T, given)
                    if dp > self.limits.first_command_tol_m or dth > self.limits.first_command_tol_rad:
                        raise FirstCommandJumpError(
                            f"start pose given is {dp * 1e3:.3f} mm / {dth:.5f} rad from the pose the robot reports; "
                            "expected the measured pose"
                        )
            elif T_world_eef_measured is None:
                raise InvalidInputError("start() needs the measured T_world_eef (or a guard built with robot=)")
            else:
                T = validate_pose(T_world_eef_measured, "measured T_world_eef")
            self._arm(T)

    def reset(self, robot: Any = None) -> None:
        """Re-arm after a halt from the pose the robot reports (``robot`` or the guard's own), never from
        a pose a caller claims."""
        src = robot if robot is not None else self.robot
        if src is None:
            raise InvalidInputError(
                "reset() re-arms from the pose the robot reports: pass the robot (or build the guard with robot=)"
            )
        with self._lock:
            self._arm(self._measured_from_robot(src))

    def _arm(self, T: F64) -> None:
        self._state = StreamState.at_rest(T)
        self._t_last = None if self.clock is None else robot_time(self.clock)
        self._first = True
        self._halted = False
        self._halt_reason = ""
        self._cycle = 0
        logger.info("[%s] start from measured position %s", self.name, np.round(T[:3, 3], 6).tolist())

    def halt(self, reason: str = "halt requested") -> bool:
        """Latch a halt. Returns True (and calls ``on_halt`` once) if the guard was running. Once it
        returns, nothing more is emitted (an emission in progress in another thread finishes first)."""
        with self._lock:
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

    def refuse(self, exc: UnsafeCommandError, *, halt: bool = True) -> UnsafeCommandError:
        """Count and log a refusal found outside the guard (a policy that raised, a missing action key,
        a bad correction), latch a halt, and return ``exc`` for the caller to raise."""
        with self._lock:
            self._reject(exc, halt=halt)
        return exc

    def check_alive(self) -> bool:
        """Watchdog for the control loop (call it every cycle): with a clock, halt once no command was
        emitted for more than ``limits.stale_timeout_s`` of robot time. Returns whether it is running."""
        with self._lock:
            if self._halted or self.clock is None or self._t_last is None:
                return not self._halted
            now = robot_time(self.clock)
            if now - self._t_last > self.limits.stale_timeout_s:
                self.halt(f"stale_command: no command for {now - self._t_last:.3f} s of robot time")
            return not self._halted

    # corrections -----------------------------------------------------------------------------

    def accept_correction(
        self,
        correction: object,
        *,
        expected_object: str,
        expected_grasp_id: str,
        now: float | None = None,
        max_age_s: float | None = None,
        bounds: CorrectionBounds | None = None,
        min_confidence: float | None = None,
    ) -> F64:
        """:func:`validate_correction` (``now`` defaults to the guard's clock); on failure halt (once) and
        re-raise, so nothing downstream runs."""
        with self._lock:
            try:
                if now is None:
                    if self.clock is None:
                        raise InvalidInputError("accept_correction needs now= (robot time) or a guard with a clock")
                    now = robot_time(self.clock)
                C = validate_correction(
                    correction,
                    expected_object=expected_object,
                    expected_grasp_id=expected_grasp_id,
                    now=now,
                    # a caller may ask for a fresher correction, never for an older one than the limits allow
                    max_age_s=self.limits.max_correction_age_s
                    if max_age_s is None
                    else min(float(max_age_s), self.limits.max_correction_age_s),
                    bounds=bounds,
                    min_confidence=min_confidence,
                )
            except UnsafeCommandError as exc:
                self._reject(exc, halt=True)
                raise
            logger.debug("[%s] correction accepted for %s/%s", self.name, expected_object, expected_grasp_id)
            return C

    # filtering -------------------------------------------------------------------------------

    def _reject(self, exc: UnsafeCommandError, halt: bool) -> None:
        code = error_code(exc)
        self.stats.rejected += 1
        self.stats.rejected_by[code] = self.stats.rejected_by.get(code, 0) + 1
        logger.warning("[%s] rejected (%s): %s", self.name, code, exc)
        if halt and not isinstance(exc, GuardHaltedError):
            self.halt(f"{code}: {exc}")

    def _check_running(self) -> StreamState:
        if self._halted or self._state is None:
            raise GuardHaltedError(
                f"guard {self.name!r} is halted ({self._halt_reason}); nothing is sent until it is re-armed from "
                "the measured pose (start() / reset())"
            )
        return self._state

    def _check_timing(self, state: StreamState, measured: ArrayLike | None) -> float | None:
        """Stale-command timeout, cycle time (robot clock) and tracking error; returns robot time. A
        robot or clock that raises is a :class:`MeasurementFailedError` (it halts the stream)."""
        try:
            return self._timing(state, measured)
        except UnsafeCommandError:
            raise
        except Exception as exc:
            what = f"{type(exc).__name__}: {exc}"
            raise MeasurementFailedError(f"reading the robot's pose or clock failed: {what}") from exc

    def _timing(self, state: StreamState, measured: ArrayLike | None) -> float | None:
        now = None
        if self.clock is not None:
            now = robot_time(self.clock)
            if self._t_last is not None:
                check_stale(self.limits, now - self._t_last)
                if not self._first:
                    check_cycle(self.limits, now - self._t_last)
        if self.robot is not None and not self._first:
            # the guard's own robot is the measurement: a caller-supplied pose is checked as well, never instead
            check_tracking(self.limits, state.T, validate_pose(self.robot.eef_pose(), "measured T_world_eef"))
        if measured is not None:
            check_tracking(self.limits, state.T, validate_pose(measured, "measured T_world_eef"))
        return now

    def _decide(self, target: ArrayLike, state: StreamState, first: bool) -> tuple[GuardResult, StreamState]:
        lim = self.limits
        T = validate_command(target, "pose", allow_chunk=False)
        prev = state.T
        dp, dth = pose_distance(prev, T)
        if first:
            check_first_command(lim, dp, dth)
        check_jump(lim, dp, dth)
        dt = lim.control_dt
        tool = None if lim.tool_point_eef is None else np.asarray(lim.tool_point_eef, dtype=np.float64)
        clamp_rate = lim.on_step_violation == "clamp"
        raw = rates_of(state, T[:3, 3], T[:3, :3], dt, tool)
        viol = violations(raw, lim, tool is not None, viability=clamp_rate)
        box = self.workspace
        p0 = prev[:3, 3]
        box_ok = in_box(box, p0, T[:3, 3]) and (
            tool is None or in_box(box, p0 + prev[:3, :3] @ tool, T[:3, 3] + T[:3, :3] @ tool)
        )
        if viol and not clamp_rate:
            kind, msg = viol[0]
            raise _BY_KIND[kind](f"{msg} (cycle {dt:g} s); rejected")
        reasons: list[str] = []
        if not box_ok:
            assert box is not None
            lo, hi = box.allowed_range(p0)
            msg = (
                f"target position {np.round(T[:3, 3], 6).tolist()} (or the tool point) leaves the allowed range "
                f"lo={np.round(lo, 6).tolist()} hi={np.round(hi, 6).tolist()} (workspace box, inward-only outside it)"
            )
            if lim.on_workspace_violation == "reject":
                raise WorkspaceViolationError(msg + "; rejected")
            reasons.append(msg + "; clamped into it")
        T_out = T
        if viol or not box_ok:
            p_req = T[:3, 3] if box_ok or box is None else box.clamp(p0, T[:3, 3])
            res = limit_rate(state, p_req, T[:3, :3], lim, box, viability=clamp_rate)
            if res is None:
                raise (NoFeasibleCommandError if box_ok else WorkspaceUnreachableError)(
                    "no command meets every limit from the current motion (not even braking): "
                    + "; ".join([m for _, m in viol] + reasons)
                    + "; halting"
                )
            p, R, s = res
            T_out = se3.make(R, p)
            reasons = [f"{m}; clamped to {s:.4f} of the way from braking" for _, m in viol] + reasons
            why = se3.rigidity_residual_one(T_out)
            if why > se3.RIGID_ATOL:  # pragma: no cover - products of rotations are rotations
                raise StepLimitExceededError(f"clamped pose is not rigid (residual {why:.3g}); not sent")
        r = rates_of(state, T_out[:3, 3], T_out[:3, :3], dt, tool) if T_out is not T else raw
        new_state = StreamState(T_out, r.v, r.a, r.w, r.al, r.vt, r.at)
        sdp, sdth = pose_distance(prev, T_out)
        status: Status = "clamped" if reasons else "ok"
        return GuardResult(T_out, status, tuple(reasons), self._cycle, sdp, sdth), new_state

    def _decide_safely(self, target: ArrayLike, state: StreamState, first: bool) -> tuple[GuardResult, StreamState]:
        try:
            return self._decide(target, state, first)
        except SkillAdaptError:
            raise
        except Exception as exc:  # anything unforeseen is a rejection too, never a sent command
            raise UnsafeCommandError(f"command could not be checked ({type(exc).__name__}: {exc}); not sent") from exc

    def _commit(self, res: GuardResult, state: StreamState, now: float | None) -> None:
        if self.emit is not None:
            try:
                self.emit(res.T_out)
            except Exception as exc:
                self.halt(f"emit failed: {type(exc).__name__}: {exc}")
                raise
        self._state = state
        if now is not None:
            self._t_last = now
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

    def _always_halts(self, exc: UnsafeCommandError) -> bool:
        halting = (StaleCommandError, TrackingErrorExceededError, CycleTimeError, NoFeasibleCommandError)
        return isinstance(exc, (*halting, MeasurementFailedError))

    def filter(self, T_world_eef_target: ArrayLike, *, measured: ArrayLike | None = None) -> GuardResult:
        """Check one absolute EEF target; emit it (possibly reduced) or raise and emit nothing.
        ``measured``: the measured EEF pose now (default: the guard's robot's), for the tracking error."""
        with self._lock:
            try:
                state = self._check_running()
                now = self._check_timing(state, measured)
                res, new_state = self._decide_safely(T_world_eef_target, state, self._first)
            except UnsafeCommandError as exc:
                self._reject(exc, halt=self.limits.halt_on_reject or self._always_halts(exc))
                raise
            self._commit(res, new_state, now)
            return res

    def filter_chunk(self, T_world_eef_targets: ArrayLike) -> tuple[GuardResult, ...]:
        """Check a chunk ``(K, 4, 4)`` of consecutive targets as a whole: if any of them is rejected,
        none is emitted. Each one is checked against the previous (reduced) one, as if filtered in turn
        one ``control_dt`` apart."""
        with self._lock:
            try:
                state = self._check_running()
                now = self._check_timing(state, None)
                chunk = validate_command(T_world_eef_targets, "pose")
                if chunk.ndim == 2:
                    chunk = chunk[None]
                first = self._first
                out = []
                for k in range(len(chunk)):
                    res, state = self._decide_safely(chunk[k], state, first)
                    out.append((replace(res, cycle=self._cycle + k), state))
                    first = False
            except UnsafeCommandError as exc:
                self._reject(exc, halt=self.limits.halt_on_reject or self._always_halts(exc))
                raise
            for k, (res, st) in enumerate(out):
                self._commit(res, st, None if now is None else now + k * self.limits.control_dt)
            return tuple(r for r, _ in out)

    def validate_incoming(self, command: ArrayLike, kind: str, *, frame: str | None = None) -> F64:
        """:func:`validate_command` for a command *received* at the adapter's boundary (before it is
        rewritten with ``C``), counted and logged by this guard: a malformed one is rejected like a
        filtered command (and halts, with ``limits.halt_on_reject``); a halted guard refuses every one."""
        with self._lock:
            try:
                self._check_running()
                return validate_command(command, kind, frame=frame)
            except UnsafeCommandError as exc:
                self._reject(exc, halt=self.limits.halt_on_reject)
                raise

    def filter_command(self, command: ArrayLike, kind: str) -> GuardResult:
        """One command of any kind (:mod:`skilladapt.geometry.commands`), made absolute against the last
        emitted target (twists held for ``control_dt``), then :meth:`filter`."""
        with self._lock:
            try:
                state = self._check_running()
                T = command_to_pose(command, kind, state.T, self.limits.control_dt)
                if T.ndim != 2:
                    raise CommandShapeError(
                        f"filter_command takes one {kind} command, not a chunk of {len(T)}"
                    )
            except UnsafeCommandError as exc:
                self._reject(exc, halt=self.limits.halt_on_reject)
                raise
            return self.filter(T)

    def plan_transition(self, T_world_eef_goal: ArrayLike, profile: str = "min_jerk") -> F64:
        """A bounded path ``(N, 4, 4)`` from the last emitted target to ``T_world_eef_goal`` (the start
        excluded), to be fed to :meth:`filter` one sample per cycle. Refusals halt the guard."""
        with self._lock:
            try:
                state = self._check_running()
                path = plan_transition(state.T, T_world_eef_goal, self.limits, profile=profile)
            except UnsafeCommandError as exc:
                self._reject(exc, halt=True)
                raise
            return path[1:]

"""Replay recorded skills on any :class:`skilladapt.protocols.Robot`, adapted or not.

* :func:`replay_pose_trajectory` — stream a :class:`PoseTrajectory`'s targets, one per cycle.
* :func:`replay_twists` — integrate EEF-frame twists into pose targets from the start pose and
  stream them (what a Cartesian velocity controller does, without drift from measurement noise).
* :func:`replay_dome` — DOME-style: move to the bottleneck pose, then replay the demonstration's
  twists.

Every replay is resampled from the skill's own ``dt`` to the robot's cycle time ``robot.control_dt``
(a 0.3 m/s skill stays a 0.3 m/s skill on a 1 kHz robot); a ``dt`` outside
[:data:`MIN_SKILL_DT`, :data:`MAX_SKILL_DT`] s or twists beyond :data:`skilladapt.safety.MAX_ABS_VALUE`
are typed errors.

Pass ``C_eef`` (an adapter :class:`~skilladapt.adaptation.adapter.Correction`, a
:class:`~skilladapt.safety.CorrectionStamp`, or a bare 4x4) to replay the skill adapted to the grasp
held now; it is checked before use: a Correction by :meth:`~skilladapt.adaptation.adapter.Correction.check`
(confidence, age in robot time, trained range), a stamp by
:func:`~skilladapt.safety.validate_correction` (its age against ``robot.now()``), a bare matrix for
rigidity (it carries no age, object or grasp: pass a Correction or a stamp for those checks).
``expect`` (:class:`Expect`): the object, grasp, trained range and minimum confidence the correction
must match; a bare matrix is refused when any of object, grasp or confidence is expected.

``guard``: by default a :class:`skilladapt.safety.CommandGuard` built for the robot (its cycle time,
clock and measured pose): the start is reached by a planned, bounded transition and every streamed
command passes the guard's limits. Pass your own guard (without ``emit``), or ``guard=None`` to
disable it (with a warning): the move to the start is then an interpolated ``move_eef_to``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from skilladapt.adaptation.skills import DomeSkill, PoseTrajectory, TwistSequence
from skilladapt.errors import InvalidInputError, SkillAdaptError, UnsafeCommandError
from skilladapt.geometry import se3
from skilladapt.geometry.commands import resolve_correction
from skilladapt.protocols import Robot
from skilladapt.safety import (
    DEFAULT_GUARD,
    CorrectionBounds,
    CorrectionOutOfRangeError,
    CorrectionStamp,
    JumpLimitExceededError,
    MissingCorrectionError,
    SafetyLimits,
    check_control_dt,
    resolve_guard,
    validate_command,
    validate_correction,
    validate_pose,
)
from skilladapt.types import F64

StepCallback = Callable[[int, F64], None]

#: The shortest and longest sample period (s) a recorded skill may have.
MIN_SKILL_DT = 1e-4
MAX_SKILL_DT = 10.0


@dataclass
class ReplayLog:
    """What a replay commanded and measured, cycle by cycle."""

    commanded: list[F64] = field(default_factory=list)
    measured: list[F64] = field(default_factory=list)
    times: list[float] = field(default_factory=list)

    def as_arrays(self) -> tuple[F64, F64, F64]:
        return np.array(self.commanded), np.array(self.measured), np.array(self.times)


def _skill_dt(dt: Any) -> float:
    try:
        d = float(dt)
    except (TypeError, ValueError):
        raise InvalidInputError(f"skill dt must be a number of seconds; got {dt!r}") from None
    if not (MIN_SKILL_DT <= d <= MAX_SKILL_DT):
        raise InvalidInputError(f"skill dt = {d!r} s is absurd; expected {MIN_SKILL_DT:g} s to {MAX_SKILL_DT:g} s")
    return d


def resample_poses(poses: ArrayLike, dt_from: float, dt_to: float) -> F64:
    """Poses sampled every ``dt_from`` s, resampled every ``dt_to`` s over the same duration (linear
    translation, geodesic rotation between neighbours; the first and last pose kept)."""
    P = validate_command(poses, "pose")
    if P.ndim == 2:
        P = P[None]
    dt_from, dt_to = _skill_dt(dt_from), check_control_dt(dt_to, "robot.control_dt")
    if abs(dt_from - dt_to) <= 1e-12 * dt_to or len(P) < 2:
        return P.copy()
    duration = (len(P) - 1) * dt_from
    n = round(duration / dt_to)
    t = np.minimum(np.arange(n + 1) * dt_to, duration)
    u = t / dt_from
    i = np.minimum(np.floor(u).astype(int), len(P) - 2)
    out = se3.interpolate(P[i], P[i + 1], u - i)
    out[0], out[-1] = P[0], P[-1]
    return out


@dataclass(frozen=True)
class Expect:
    """What the correction given to a replay must be valid for: the object, the deployment grasp
    (as a string), the trained range, the minimum confidence and the largest age (s of robot time;
    default the guard's ``max_correction_age_s``), each optional."""

    object: str | None = None
    grasp_id: str | None = None
    bounds: CorrectionBounds | None = None
    min_confidence: float | None = None
    max_age_s: float | None = None


def _resolve_C(C_eef: Any, robot: Robot, guard: Any, expect: Expect | None = None) -> F64 | None:
    """The checked corrective transform (see the module docstring); a refusal latches the guard."""
    e = expect or Expect()
    if C_eef is None:
        if e.object is None and e.grasp_id is None:
            return None  # an unadapted replay
        exc = MissingCorrectionError(f"no correction given; expected one for {e.object!r}, grasp {e.grasp_id!r}")
        if guard is not None:
            guard.refuse(exc)
        raise exc
    max_age = guard.limits.max_correction_age_s if guard is not None else SafetyLimits().max_correction_age_s
    if e.max_age_s is not None:
        max_age = min(max_age, float(e.max_age_s))

    def check(c: Any) -> F64 | None:
        """A Correction (checked, then stamped) or a stamp: validated as a stamp; other objects: as matrices."""
        age = max_age
        if callable(getattr(c, "stamp", None)):  # an adapter Correction
            c.check(now=robot.now())
            c = c.stamp()
            age = min(age, float(getattr(c, "max_age_s", age)))
        if not isinstance(c, CorrectionStamp):
            return validate(c)
        return validate_correction(
            c,
            expected_object=c.object if e.object is None else e.object,
            expected_grasp_id=c.grasp_id if e.grasp_id is None else e.grasp_id,
            now=robot.now(),
            max_age_s=age,
            bounds=e.bounds,
            min_confidence=e.min_confidence,
        )

    def validate(c: Any) -> F64:
        """A bare matrix: rigid, in range; it carries no object, grasp, time or confidence to check."""
        if e.object is not None or e.grasp_id is not None or e.min_confidence is not None:
            raise MissingCorrectionError(
                f"a bare {type(c).__name__} carries no object, grasp, time or confidence; expected a Correction "
                "or a CorrectionStamp for these checks"
            )
        C = validate_pose(c, "C_eef (corrective transform)")
        if e.bounds is not None:
            why = e.bounds.violation(C)
            if why is not None:
                raise CorrectionOutOfRangeError(f"C_eef is outside the trained range: {why}")
        return C

    try:
        return resolve_correction(C_eef, check=check, validate=validate, call=False)
    except UnsafeCommandError as exc:
        if guard is not None:
            guard.refuse(exc)
        raise


def preflight(poses: F64, limits: SafetyLimits) -> None:
    """Refuse a whole path before anything is sent when one of its steps is a jump (beyond
    ``limits.max_jump_m`` / ``max_jump_rad``): a skill that jumps is malformed, not a stream to clamp."""
    if len(poses) < 2:
        return
    dp = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=-1)
    dth = se3.geodesic_angle(np.swapaxes(poses[:-1, :3, :3], -1, -2) @ poses[1:, :3, :3])
    bad = np.flatnonzero((dp > limits.max_jump_m) | (dth > limits.max_jump_rad))
    if len(bad):
        k = int(bad[0])
        raise JumpLimitExceededError(
            f"the skill jumps {dp[k] * 1e3:.2f} mm / {float(dth[k]):.4f} rad between samples {k} and {k + 1}; expected "
            f"within {limits.max_jump_m * 1e3:g} mm / {limits.max_jump_rad:g} rad per cycle; nothing was sent"
        )


def _guard_for(guard: Any, robot: Robot, route: str) -> Any:
    g = resolve_guard(guard, route=route, robot=robot)
    if g is not None and g.emit is not None:
        raise InvalidInputError(
            "the replay sends every command itself; give it a CommandGuard without emit= (emit would send twice)"
        )
    return g


def _stream(robot: Robot, targets: F64, guard: Any, on_step: StepCallback | None, log: ReplayLog) -> ReplayLog:
    for i, T in enumerate(targets):
        cmd = np.asarray(guard.filter(T).T_out) if guard is not None else T
        robot.servo_eef(cmd)
        log.commanded.append(cmd)
        log.measured.append(robot.eef_pose())
        log.times.append(robot.now())
        if on_step is not None:
            try:
                on_step(i, cmd)
            except Exception as exc:
                if guard is not None:
                    from skilladapt.safety import PolicyFailedError

                    raise guard.refuse(PolicyFailedError(f"on_step raised {type(exc).__name__}: {exc}")) from exc
                raise
    return log


def _start(robot: Robot, T_start: F64, guard: Any, approach_max_s: float | None) -> None:
    """Reach the (adapted) start pose: an interpolated move, or with a guard a planned, speed- and
    acceleration-limited transition streamed through it (armed from the pose the robot reports)."""
    if guard is None:
        robot.move_eef_to(T_start, max_duration_s=approach_max_s)
        return
    if guard.robot is not None:
        guard.reset()
    else:
        guard.start(robot.eef_pose())
    for T in guard.plan_transition(T_start):
        robot.servo_eef(np.asarray(guard.filter(T).T_out))


def _run(robot: Robot, guard: Any, body: Callable[[], ReplayLog]) -> ReplayLog:
    """Every refusal latches the guard, whatever raised it."""
    try:
        return body()
    except SkillAdaptError as exc:
        if guard is not None and not guard.halted:
            guard.refuse(exc if isinstance(exc, UnsafeCommandError) else UnsafeCommandError(str(exc)))
        raise


def replay_pose_trajectory(
    robot: Robot,
    trajectory: PoseTrajectory,
    *,
    C_eef: Any = None,
    expect: Expect | None = None,
    guard: Any = DEFAULT_GUARD,
    move_to_start: bool = True,
    approach_max_s: float | None = None,
    on_step: StepCallback | None = None,
) -> ReplayLog:
    """Replay a pose trajectory (adapted by ``C_eef`` when given), resampled to ``robot.control_dt``."""
    if not isinstance(trajectory, PoseTrajectory):
        raise InvalidInputError(f"expected a PoseTrajectory; got {type(trajectory).__name__}")
    g = _guard_for(guard, robot, "replay_pose_trajectory")

    def body() -> ReplayLog:
        C = _resolve_C(C_eef, robot, g, expect)
        traj = trajectory if C is None else trajectory.adapted(C)
        poses = resample_poses(traj.world_poses(), trajectory.dt, robot.control_dt)
        preflight(poses, g.limits if g is not None else SafetyLimits.for_robot(robot))
        if move_to_start:
            _start(robot, poses[0], g, approach_max_s)
        elif g is not None:
            g.start(robot.eef_pose()) if g.robot is None else g.reset()
        return _stream(robot, poses, g, on_step, ReplayLog())

    return _run(robot, g, body)


def _twist_targets(twists: TwistSequence, start: F64, robot: Robot, guard: Any) -> F64:
    validate_command(twists.twists_eef, "twist_eef")  # NaN, inf, |entries| > 1e6: typed errors
    dt = _skill_dt(twists.dt)
    out = resample_poses(twists.integrate(start), dt, robot.control_dt)
    preflight(out, guard.limits if guard is not None else SafetyLimits.for_robot(robot))
    return out


def replay_twists(
    robot: Robot,
    twists: TwistSequence,
    *,
    T_world_start: ArrayLike | None = None,
    C_eef: Any = None,
    expect: Expect | None = None,
    guard: Any = DEFAULT_GUARD,
    on_step: StepCallback | None = None,
) -> ReplayLog:
    """Replay EEF-frame twists from ``T_world_start`` (default: the measured pose, taken as the
    skill's start under the skill grasp — with ``C_eef`` the adapted start is ``T_world_start · C``
    and the robot first moves there), resampled to ``robot.control_dt``."""
    if not isinstance(twists, TwistSequence):
        raise InvalidInputError(f"expected a TwistSequence; got {type(twists).__name__}")
    g = _guard_for(guard, robot, "replay_twists")

    def body() -> ReplayLog:
        C = _resolve_C(C_eef, robot, g, expect)
        start = validate_pose(robot.eef_pose() if T_world_start is None else T_world_start, "T_world_start")
        seq = twists
        if C is not None:
            start = start @ C
            seq = twists.adapted(C)
        targets = _twist_targets(seq, start, robot, g)
        _start(robot, start, g, None)
        return _stream(robot, targets[1:], g, on_step, ReplayLog())

    return _run(robot, g, body)


def replay_dome(
    robot: Robot,
    skill: DomeSkill,
    *,
    C_eef: Any = None,
    expect: Expect | None = None,
    guard: Any = DEFAULT_GUARD,
    approach_max_s: float | None = None,
    on_step: StepCallback | None = None,
) -> ReplayLog:
    """DOME-style replay: bottleneck pose (a planned transition, or an interpolated move without a
    guard), then the demonstration's twists, resampled to ``robot.control_dt``."""
    if not isinstance(skill, DomeSkill):
        raise InvalidInputError(f"expected a DomeSkill; got {type(skill).__name__}")
    g = _guard_for(guard, robot, "replay_dome")

    def body() -> ReplayLog:
        C = _resolve_C(C_eef, robot, g, expect)
        s = skill if C is None else skill.adapted(C)
        targets = _twist_targets(s.twists, s.T_world_bottleneck, robot, g)
        _start(robot, s.T_world_bottleneck, g, approach_max_s)
        return _stream(robot, targets[1:], g, on_step, ReplayLog())

    return _run(robot, g, body)

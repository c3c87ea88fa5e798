"""Replay recorded skills on any :class:`skilladapt.protocols.Robot`, adapted or not.

* :func:`replay_pose_trajectory` — stream a :class:`PoseTrajectory`'s targets, one per cycle.
* :func:`replay_twists` — integrate EEF-frame twists into pose targets from the start pose and
  stream them (what a Cartesian velocity controller does, without drift from measurement noise).
* :func:`replay_dome` — DOME-style: move to the bottleneck pose, then replay the demonstration's
  twists.

Pass ``C_eef`` (or an adapter :class:`~skilladapt.adapter.Correction`) to replay the skill adapted
to the grasp held now. The move to the (adapted) start pose is always a separate, interpolated,
blocking ``move_eef_to`` — never a jump inside the streamed commands. ``guard``: an optional
:class:`skilladapt.safety.CommandGuard` (without ``emit``): the start is then reached by a planned,
bounded transition and every streamed command passes the guard's limits.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from skilladapt import se3
from skilladapt.errors import InvalidInputError
from skilladapt.protocols import Robot
from skilladapt.skills import DomeSkill, PoseTrajectory, TwistSequence

F64 = NDArray[np.float64]
StepCallback = Callable[[int, F64], None]


@dataclass
class ReplayLog:
    """What a replay commanded and measured, cycle by cycle."""

    commanded: list[F64] = field(default_factory=list)
    measured: list[F64] = field(default_factory=list)
    times: list[float] = field(default_factory=list)

    def as_arrays(self) -> tuple[F64, F64, F64]:
        return np.array(self.commanded), np.array(self.measured), np.array(self.times)


def _resolve_C(C_eef: Any) -> F64 | None:
    if C_eef is None:
        return None
    if hasattr(C_eef, "C_eef"):  # an adapter Correction
        C_eef = C_eef.C_eef
    return se3.check_rigid(C_eef, "C_eef")


def _check_guard(guard: Any | None) -> None:
    if guard is not None and getattr(guard, "emit", None) is not None:
        raise InvalidInputError(
            "the replay sends every command itself; give it a CommandGuard without emit= (emit would send twice)"
        )


def _stream(robot: Robot, targets: F64, guard: Any | None, on_step: StepCallback | None, log: ReplayLog) -> ReplayLog:
    for i, T in enumerate(targets):
        cmd = np.asarray(guard.filter(T).T_out) if guard is not None else T
        robot.servo_eef(cmd)
        log.commanded.append(cmd)
        log.measured.append(robot.eef_pose())
        log.times.append(robot.now())
        if on_step is not None:
            on_step(i, cmd)
    return log


def _start(robot: Robot, T_start: F64, guard: Any | None, approach_max_s: float | None) -> None:
    """Reach the (adapted) start pose: an interpolated move, or with a guard a planned, speed- and
    acceleration-limited transition streamed through it (the first command equals the measured pose)."""
    if guard is None:
        robot.move_eef_to(T_start, max_duration_s=approach_max_s)
        return
    guard.start(robot.eef_pose())
    for T in guard.plan_transition(T_start):
        robot.servo_eef(np.asarray(guard.filter(T).T_out))


def replay_pose_trajectory(
    robot: Robot,
    trajectory: PoseTrajectory,
    *,
    C_eef: Any = None,
    guard: Any | None = None,
    move_to_start: bool = True,
    approach_max_s: float | None = None,
    on_step: StepCallback | None = None,
) -> ReplayLog:
    """Replay a pose trajectory (adapted by ``C_eef`` when given)."""
    if not isinstance(trajectory, PoseTrajectory):
        raise InvalidInputError(f"expected a PoseTrajectory; got {type(trajectory).__name__}")
    _check_guard(guard)
    C = _resolve_C(C_eef)
    traj = trajectory if C is None else trajectory.adapted(C)
    if move_to_start:
        _start(robot, traj.T_world_start, guard, approach_max_s)
    return _stream(robot, traj.world_poses(), guard, on_step, ReplayLog())


def replay_twists(
    robot: Robot,
    twists: TwistSequence,
    *,
    T_world_start: ArrayLike | None = None,
    C_eef: Any = None,
    guard: Any | None = None,
    on_step: StepCallback | None = None,
) -> ReplayLog:
    """Replay EEF-frame twists from ``T_world_start`` (default: the measured pose, taken as the
    skill's start under the skill grasp — with ``C_eef`` the adapted start is ``T_world_start · C``
    and the robot first moves there)."""
    if not isinstance(twists, TwistSequence):
        raise InvalidInputError(f"expected a TwistSequence; got {type(twists).__name__}")
    _check_guard(guard)
    C = _resolve_C(C_eef)
    start = robot.eef_pose() if T_world_start is None else se3.check_rigid(T_world_start, "T_world_start")
    seq = twists
    if C is not None:
        start = start @ C
        seq = twists.adapted(C)
    _start(robot, start, guard, None)
    targets = seq.integrate(start)[1:]
    return _stream(robot, targets, guard, on_step, ReplayLog())


def replay_dome(
    robot: Robot,
    skill: DomeSkill,
    *,
    C_eef: Any = None,
    guard: Any | None = None,
    approach_max_s: float | None = None,
    on_step: StepCallback | None = None,
) -> ReplayLog:
    """DOME-style replay: bottleneck pose (interpolated move), then the demonstration's twists."""
    if not isinstance(skill, DomeSkill):
        raise InvalidInputError(f"expected a DomeSkill; got {type(skill).__name__}")
    _check_guard(guard)
    C = _resolve_C(C_eef)
    s = skill if C is None else skill.adapted(C)
    _start(robot, s.T_world_bottleneck, guard, approach_max_s)
    targets = s.twists.integrate(s.T_world_bottleneck)[1:]
    return _stream(robot, targets, guard, on_step, ReplayLog())

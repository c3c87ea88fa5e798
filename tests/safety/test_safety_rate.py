"""Streamed acceleration and jerk limits (finite differences of emitted targets, per second of robot time),
the 1 kHz case, the hand-off from a transition into a skill, and the tool point."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mock_rig import KinematicRobot

from skilladapt import safety as sf
from skilladapt.geometry import se3

HOME = se3.make(se3.so3_exp(np.array([math.pi, 0.0, 0.0])), np.array([0.5, 0.0, 0.3]))
INF = math.inf


def _along_x(T: np.ndarray, dx: float) -> np.ndarray:
    out = T.copy()
    out[0, 3] += dx
    return out


def test_alternating_steps_are_clamped_to_the_acceleration_and_jerk_limits() -> None:
    """The issue's probe: 0 / +4 mm alternating every cycle (80 m/s², 16,000 m/s³ unguarded)."""
    lim = sf.SafetyLimits()
    sent: list[np.ndarray] = []
    g = sf.CommandGuard(lim, emit=sent.append)
    g.start(HOME)
    g.filter(HOME)
    for k in range(200):
        g.filter(_along_x(HOME, 0.004 * (k % 2)))
    prof = sf.measure_profile(np.asarray([HOME, *sent]), lim.control_dt)
    assert prof["peak_linear_speed"] <= lim.max_linear_speed * (1 + 1e-9)
    assert prof["peak_linear_accel"] <= lim.max_stream_linear_accel * (1 + 1e-9)
    assert prof["peak_linear_jerk"] <= lim.max_stream_linear_jerk * (1 + 1e-9)
    assert g.stats.clamped > 100


def test_alternating_steps_are_refused_in_reject_mode() -> None:
    g = sf.CommandGuard(sf.SafetyLimits(on_step_violation="reject"))
    g.start(HOME)
    g.filter(HOME)
    with pytest.raises(sf.AccelerationLimitExceededError):
        g.filter(_along_x(HOME, 0.004))  # 0.4 m/s from rest in one cycle: 40 m/s²
    assert g.halted


@pytest.mark.parametrize("factor,ok", [(1 - 1e-6, True), (1 + 1e-6, False)])
def test_acceleration_limit_two_sided(factor: float, ok: bool) -> None:
    lim = sf.SafetyLimits(on_step_violation="reject", max_stream_linear_jerk=INF, max_stream_angular_jerk=INF)
    g = sf.CommandGuard(lim)
    g.start(HOME)
    g.filter(HOME)
    step = lim.max_stream_linear_accel * lim.control_dt**2 * factor  # v = A·dt after one cycle from rest
    if ok:
        assert g.filter(_along_x(HOME, step)).status == "ok"
    else:
        with pytest.raises(sf.AccelerationLimitExceededError):
            g.filter(_along_x(HOME, step))


@pytest.mark.parametrize("factor,ok", [(1 - 1e-6, True), (1 + 1e-6, False)])
def test_jerk_limit_two_sided(factor: float, ok: bool) -> None:
    lim = sf.SafetyLimits(on_step_violation="reject", max_stream_linear_accel=INF, max_stream_angular_accel=INF,
                          max_stream_linear_jerk=2000.0)
    g = sf.CommandGuard(lim)
    g.start(HOME)
    g.filter(HOME)
    step = lim.max_stream_linear_jerk * lim.control_dt**3 * factor  # j = v / dt² after one cycle from rest
    if ok:
        assert g.filter(_along_x(HOME, step)).status == "ok"
    else:
        with pytest.raises(sf.JerkLimitExceededError):
            g.filter(_along_x(HOME, step))


def test_at_1khz_the_limits_are_per_second_of_the_robots_clock() -> None:
    """3.99 mm per call at 1 kHz would be 3.99 m/s: with the robot's cycle time it stays under 0.4 m/s."""
    robot = KinematicRobot(HOME, control_dt=0.001)
    g = sf.CommandGuard(robot=robot)
    assert g.limits.control_dt == 0.001 and g.limits.step_m == pytest.approx(0.0004)
    g.reset()
    robot.servo_eef(g.filter(robot.eef_pose()).T_out)  # the first command: the measured pose
    sent = [robot.eef_pose()]
    for _ in range(300):
        T = g.filter(_along_x(robot.eef_pose(), 0.00399)).T_out
        robot.servo_eef(T)
        sent.append(T)
    prof = sf.measure_profile(np.asarray([HOME, *sent]), 0.001)
    assert prof["peak_linear_speed"] <= 0.4 * (1 + 1e-9)
    assert prof["peak_linear_accel"] <= 10.0 * (1 + 1e-9) and prof["peak_linear_jerk"] <= 5000.0 * (1 + 1e-9)
    assert robot.T[0, 3] - HOME[0, 3] > 0.05  # it did move, at the limits, for 0.3 s


def test_the_hand_off_from_a_transition_into_a_skill_stays_within_the_stream_limits() -> None:
    """A min-jerk transition ends at rest; the skill starts at 0.3 m/s at once (30 m/s² unguarded)."""
    lim = sf.SafetyLimits()
    sent: list[np.ndarray] = []
    g = sf.CommandGuard(lim, emit=sent.append)
    g.start(HOME)
    goal = _along_x(HOME, 0.05)
    path = list(g.plan_transition(goal))
    skill = [_along_x(goal, 0.003 * (k + 1)) for k in range(60)]
    for T in [*path, *skill]:
        g.filter(T)
    prof = sf.measure_profile(np.asarray([HOME, *sent]), lim.control_dt)
    assert prof["peak_linear_accel"] <= lim.max_stream_linear_accel * (1 + 1e-9)
    assert prof["peak_linear_jerk"] <= lim.max_stream_linear_jerk * (1 + 1e-9)
    unguarded = sf.measure_profile(np.asarray([HOME, *path, *skill]), lim.control_dt)
    assert unguarded["peak_linear_accel"] > 25.0  # what the guard shaped
    np.testing.assert_allclose(sent[-1], skill[-1], atol=1e-9)  # and it caught up with the skill


def test_tool_point_limits_apply_to_the_held_tools_tip() -> None:
    """Rotating about the EEF with a tool 0.3 m long: the EEF origin does not move, the tip does."""
    lim = sf.SafetyLimits(tool_point_eef=(0.0, 0.0, 0.3), on_step_violation="reject",
                          max_stream_angular_accel=INF, max_stream_angular_jerk=INF,
                          max_stream_linear_accel=INF, max_stream_linear_jerk=INF)
    g = sf.CommandGuard(lim)
    g.start(HOME)
    g.filter(HOME)
    # 6 mrad per cycle is within 0.8 rad/s, but moves the tip 1.8 mm per cycle: 0.18 m/s, fine
    g.filter(HOME @ se3.make(se3.so3_exp([0.006, 0.0, 0.0]), np.zeros(3)))
    lim2 = sf.SafetyLimits(tool_point_eef=(0.0, 0.0, 0.3), max_linear_speed=0.1, on_step_violation="reject",
                           max_stream_angular_accel=INF, max_stream_angular_jerk=INF,
                           max_stream_linear_accel=INF, max_stream_linear_jerk=INF)
    g2 = sf.CommandGuard(lim2)
    g2.start(HOME)
    g2.filter(HOME)
    with pytest.raises(sf.StepLimitExceededError, match="tool-point speed"):
        g2.filter(HOME @ se3.make(se3.so3_exp([0.006, 0.0, 0.0]), np.zeros(3)))  # tip at 0.18 m/s > 0.1


def test_bad_stream_limits_are_refused() -> None:
    for kw in ({"max_stream_linear_accel": 0.0}, {"max_stream_linear_jerk": math.nan},
               {"tool_point_eef": (0.0, math.nan, 0.0)}, {"control_dt": 1e6}, {"control_dt": "0.01x"},
               {"min_cycle_fraction": 1.0}):
        with pytest.raises(sf.InvalidInputError):
            sf.SafetyLimits(**kw)  # type: ignore[arg-type]

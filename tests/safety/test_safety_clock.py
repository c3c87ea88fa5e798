"""Checks against the robot's clock and measured pose: stale-command timeout, cycle time, tracking error;
re-arming only from the pose the robot reports; the cycle time taken from the robot and checked."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mock_rig import KinematicRobot

from skilladapt import safety as sf
from skilladapt.geometry import se3

HOME = se3.make(se3.so3_exp(np.array([math.pi, 0.0, 0.0])), np.array([0.5, 0.0, 0.3]))


class Clock:
    def __init__(self) -> None:
        self.t = 10.0

    def __call__(self) -> float:
        return self.t


def _running(**kw: object) -> tuple[sf.CommandGuard, Clock, list[str]]:
    clock, halts = Clock(), []
    g = sf.CommandGuard(sf.SafetyLimits(**kw), clock=clock, on_halt=halts.append)  # type: ignore[arg-type]
    g.start(HOME)
    clock.t += 0.01
    g.filter(HOME)
    return g, clock, halts


@pytest.mark.parametrize("gap,stale", [(0.0999, False), (0.1001, True)])
def test_stale_command_timeout_two_sided(gap: float, stale: bool) -> None:
    g, clock, halts = _running()
    clock.t += gap
    if stale:
        with pytest.raises(sf.StaleCommandError, match="robot time"):
            g.filter(HOME)
        assert g.halted and "stale_command" in halts[0]
    else:
        assert g.filter(HOME).status == "ok"


def test_watchdog_halts_a_stream_that_stopped_sending() -> None:
    g, clock, halts = _running()
    clock.t += 0.05
    assert g.check_alive()
    clock.t += 0.06
    assert not g.check_alive() and g.halted and len(halts) == 1
    with pytest.raises(sf.GuardHaltedError):
        g.filter(HOME)


@pytest.mark.parametrize("fraction,ok", [(0.51, True), (0.49, False)])
def test_commands_faster_than_the_cycle_time_are_refused(fraction: float, ok: bool) -> None:
    g, clock, _ = _running()
    clock.t += fraction * g.limits.control_dt
    if ok:
        g.filter(HOME)
    else:
        with pytest.raises(sf.CycleTimeError):
            g.filter(HOME)
        assert g.halted


@pytest.mark.parametrize("off,ok", [(0.0499, True), (0.0501, False)])
def test_tracking_error_two_sided(off: float, ok: bool) -> None:
    g, clock, _ = _running()
    clock.t += 0.01
    measured = HOME.copy()
    measured[1, 3] += off
    if ok:
        g.filter(HOME, measured=measured)
    else:
        with pytest.raises(sf.TrackingErrorExceededError, match="not following"):
            g.filter(HOME, measured=measured)
        assert g.halted


def test_a_stuck_robot_halts_the_stream_instead_of_running_away() -> None:
    """The issue's probe: the robot does not move, the policy keeps asking for 4 mm more."""

    class Stuck(KinematicRobot):
        def servo_eef(self, T_world_eef_target) -> None:
            self._t += self._dt  # time passes, the arm does not move

    robot = Stuck(HOME)
    g = sf.CommandGuard(robot=robot, emit=robot.servo_eef)
    g.reset()
    g.filter(HOME)
    with pytest.raises(sf.TrackingErrorExceededError):
        for _ in range(1000):
            target = g.last_emitted @ se3.make(np.eye(3), [0.0039, 0.0, 0.0])  # type: ignore[operator]
            g.filter(target)
    dp, _ = sf.pose_distance(g.last_emitted, robot.eef_pose())  # type: ignore[arg-type]
    assert dp <= g.limits.max_tracking_error_m + g.limits.step_m


def test_reset_rearms_only_from_the_pose_the_robot_reports() -> None:
    robot = KinematicRobot(HOME)
    g = sf.CommandGuard(robot=robot)
    g.reset()
    assert np.array_equal(g.last_emitted, HOME)
    g.halt("operator")
    robot.T = HOME @ se3.make(np.eye(3), [0.02, 0.0, 0.0])
    g.reset()
    assert np.array_equal(g.last_emitted, robot.T)
    with pytest.raises(sf.FirstCommandJumpError, match="robot reports"):
        g.start(HOME)  # a claimed pose that is not the measured one
    bare = sf.CommandGuard()
    with pytest.raises(sf.InvalidInputError, match="robot"):
        bare.reset()
    bare.reset(robot)  # a robot given explicitly
    assert np.array_equal(bare.last_emitted, robot.T)


def test_cycle_time_is_taken_from_the_robot_and_checked() -> None:
    robot = KinematicRobot(HOME, control_dt=0.004)
    assert sf.CommandGuard(robot=robot).limits.control_dt == 0.004
    with pytest.raises(sf.CycleTimeError, match=r"robot runs at 0\.004"):
        sf.CommandGuard(sf.SafetyLimits(), robot=robot)  # limits for 10 ms on a 4 ms robot
    for bad in (0.0, -0.01, math.nan, 1e6, "0.01"):
        with pytest.raises(sf.InvalidInputError):
            sf.SafetyLimits.for_robot(KinematicRobot(HOME, control_dt=bad))  # type: ignore[arg-type]
    with pytest.raises(sf.InvalidInputError, match="from the robot"):
        sf.SafetyLimits.for_robot(robot, control_dt=0.01)


def test_a_broken_clock_is_a_typed_refusal() -> None:
    g = sf.CommandGuard(clock=lambda: math.nan)
    with pytest.raises(sf.CycleTimeError):
        g.start(HOME)

"""A wrapped closed-loop policy that emits one NaN action is stopped before the robot receives it.

The wrapper here is the minimal version of what the adapter does (docs/design.md §2, closed-loop
policies): show the policy the virtual EEF ``T · C⁻¹``, validate the action it returns, map it back
to the real EEF with ``· C`` and send it through the guard, whose output is the robot.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from skilladapt import safety as sf
from skilladapt.geometry import se3
from skilladapt.geometry.correction import adapt_pose, virtual_eef

T_START = se3.make(se3.so3_exp(np.array([math.pi, 0.0, 0.0])), np.array([0.5, 0.0, 0.3]))
C = se3.from_xyz_rotvec([0.03, -0.02, 0.01, 0.2, 0.0, -0.4])


class FakeRobot:
    control_dt = 0.01

    def __init__(self, T: np.ndarray) -> None:
        self.T = T.copy()
        self.received: list[np.ndarray] = []
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def eef_pose(self) -> np.ndarray:
        return self.T.copy()

    def servo_eef(self, T_target: np.ndarray) -> None:
        assert np.isfinite(T_target).all()
        self.received.append(T_target.copy())
        self.T = T_target.copy()  # a perfect tracker
        self.t += self.control_dt


class FakePolicy:
    """Moves its (virtual) EEF 2 mm along world x per step, as ``[x, y, z, rx, ry, rz]``; step
    ``nan_at`` returns NaN in one entry."""

    def __init__(self, nan_at: int, entry: int = 2) -> None:
        self.nan_at, self.entry, self.calls = nan_at, entry, 0

    def __call__(self, T_world_eef_virtual: np.ndarray) -> np.ndarray:
        target = T_world_eef_virtual.copy()
        if self.calls > 0:
            target[0, 3] += 0.002
        action = se3.to_xyz_rotvec(target)
        if self.calls == self.nan_at:
            action[self.entry] = math.nan
        self.calls += 1
        return action


def run_wrapped(policy: FakePolicy, robot: FakeRobot, steps: int) -> tuple[sf.CommandGuard, list[str], int]:
    halts: list[str] = []
    # 2 mm steps from rest: the streamed acceleration limit is off here (this test is about NaN, not rates)
    rate_off = {k: math.inf for k in ("max_stream_linear_accel", "max_stream_angular_accel",
                                      "max_stream_linear_jerk", "max_stream_angular_jerk")}
    guard = sf.CommandGuard(sf.SafetyLimits.for_robot(robot, **rate_off), emit=robot.servo_eef, on_halt=halts.append)
    guard.start(robot.eef_pose())
    stopped = 0
    for _ in range(steps):
        try:
            action = guard.validate_incoming(policy(virtual_eef(robot.eef_pose(), C)), "xyz_rotvec")
            guard.filter(adapt_pose(se3.from_xyz_rotvec(action), C))
        except sf.UnsafeCommandError:
            stopped += 1
    return guard, halts, stopped


def test_nan_in_the_first_action_reaches_nothing() -> None:
    robot = FakeRobot(T_START)
    guard, halts, stopped = run_wrapped(FakePolicy(nan_at=0), robot, steps=10)
    assert robot.received == []
    assert len(halts) == 1 and "non_finite" in halts[0] and stopped == 10 and guard.halted


@pytest.mark.parametrize("entry", range(6))
def test_nan_mid_run_stops_the_stream_before_it(entry: int) -> None:
    robot = FakeRobot(T_START)
    guard, halts, stopped = run_wrapped(FakePolicy(nan_at=5, entry=entry), robot, steps=30)
    assert len(robot.received) == 5  # the five good actions, then nothing: not the NaN one, not after it
    assert len(halts) == 1 and stopped == 25
    # what it did receive is the adapted motion: the tool followed the policy's virtual EEF
    x_expected = virtual_eef(T_START, C)[0, 3] + 4 * 0.002
    assert virtual_eef(robot.received[-1], C)[0, 3] == pytest.approx(x_expected, abs=1e-12)
    guard.start(robot.eef_pose())  # an operator restarts from the measured pose: it runs again
    policy = FakePolicy(nan_at=-1)
    action = guard.validate_incoming(policy(virtual_eef(robot.eef_pose(), C)), "xyz_rotvec")
    guard.filter(adapt_pose(se3.from_xyz_rotvec(action), C))
    assert len(robot.received) == 6


def test_without_nan_the_robot_gets_every_adapted_action() -> None:
    robot = FakeRobot(T_START)
    _, halts, stopped = run_wrapped(FakePolicy(nan_at=-1), robot, steps=30)
    assert len(robot.received) == 30 and halts == [] and stopped == 0
    # the tool pose (virtual EEF) moved 2 mm per step along x, as the policy asked
    xs = [virtual_eef(T, C)[0, 3] for T in robot.received]
    assert np.allclose(np.diff(xs), 0.002, atol=1e-12)

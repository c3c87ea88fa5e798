"""The adapter and the replays with the motion-safety guard in the loop (issue 7)."""

from __future__ import annotations

import numpy as np
import pytest
from mock_rig import BlankCamera, KinematicRobot, TrueGraspAligner

from skilladapt.adaptation.adapter import GraspAdapter
from skilladapt.adaptation.skills import DomeSkill, TwistSequence
from skilladapt.errors import InvalidInputError, UnsafeCommandError
from skilladapt.geometry import se3
from skilladapt.geometry.correction import corrective_from_grasps
from skilladapt.integrations.policy import grasp_adapted
from skilladapt.integrations.replay import replay_dome
from skilladapt.safety import (
    CommandGuard,
    CorrectionMismatchError,
    GuardHaltedError,
    NonFiniteCommandError,
    SafetyLimits,
    StaleCorrectionError,
    measure_profile,
)

R_REF = se3.exp(np.array([0.0, 0.0, 0.02, 0.0, 0.0, 0.0]))
S = se3.exp(np.array([0.02, 0.0, 0.0, 0.0, 0.3, 0.0]))
D = se3.exp(np.array([-0.03, 0.0, 0.01, 0.0, -0.9, 0.0]))


class FakeClock:
    def __init__(self):
        self.t = 1000.0

    def __call__(self):
        return self.t


def _adapter(clock=None):
    aligner = TrueGraspAligner(R_REF)
    adapter = GraspAdapter({"hammer": aligner}, clock=clock or FakeClock())
    robot = KinematicRobot(se3.exp(np.r_[0.5, 0.0, 0.4, np.pi, 0, 0]))
    aligner.grasp = S
    adapter.record_skill_grasp("nail", "hammer", robot, BlankCamera())
    aligner.grasp = D
    adapter.deploy("hammer", robot, BlankCamera())
    return adapter, aligner, robot


@pytest.mark.parametrize("kind", ["pose", "delta_eef", "twist_eef", "twist_world", "xyz_rotvec"])
def test_guarded_policy_returns_the_unguarded_commands_within_limits(kind):
    adapter, _, robot = _adapter()
    small = se3.exp(np.r_[0.0004, 0.0002, 0.0, 0.0, 0.002, 0.0])  # first command: within 1 mm

    def policy(T_virtual):
        target = T_virtual @ small
        if kind == "pose":
            return target
        if kind == "xyz_rotvec":
            return se3.to_xyz_rotvec(target)
        if kind == "delta_eef":
            return small
        if kind == "twist_eef":
            return se3.log(small) / 0.01
        return np.r_[0.05, 0.0, 0.0, 0.0, 0.0, 0.1]

    guard = CommandGuard(SafetyLimits(control_dt=0.01))
    plain = adapter.wrap_policy(policy, "nail", command=kind)
    guarded = adapter.wrap_policy(policy, "nail", command=kind, guard=guard)
    T = robot.eef_pose()
    np.testing.assert_allclose(guarded(T), plain(T), atol=1e-9)
    assert guard.stats.ok == 1 and guard.stats.clamped == 0


def test_one_nan_action_stops_the_policy_before_the_robot_receives_anything():
    adapter, _, robot = _adapter()
    sent = []
    guard = CommandGuard(SafetyLimits(control_dt=0.01), emit=sent.append)
    calls = {"n": 0}

    def policy(T_virtual):
        calls["n"] += 1
        chunk = np.stack([T_virtual] * 3)
        chunk[2, 0, 3] = np.nan  # one NaN, late in the chunk
        return chunk

    wrapped = adapter.wrap_policy(policy, "nail", guard=guard)
    with pytest.raises(NonFiniteCommandError):
        wrapped(robot.eef_pose())
    assert sent == [] and guard.halted
    with pytest.raises(GuardHaltedError):
        wrapped(robot.eef_pose())
    assert sent == []
    wrapped.reset()  # an explicit restart from the measured pose re-arms it
    assert calls["n"] == 1


def test_regrasp_mid_stream_halts_until_reset():
    adapter, aligner, robot = _adapter()
    sent = []
    guard = CommandGuard(SafetyLimits(control_dt=0.01), emit=sent.append)
    wrapped = adapter.wrap_policy(lambda T: T, "nail", guard=guard)
    wrapped(robot.eef_pose())
    assert len(sent) == 1
    aligner.grasp = S  # the object was regrasped and re-aligned: a new grasp id
    adapter.deploy("hammer", robot, BlankCamera())
    with pytest.raises(CorrectionMismatchError, match=r"re-align|grasp"):
        wrapped(robot.eef_pose())
    assert len(sent) == 1 and guard.halted
    wrapped.reset()
    wrapped(robot.eef_pose())
    assert len(sent) == 2


def test_stale_correction_is_not_applied():
    clock = FakeClock()
    adapter, _, robot = _adapter(clock)
    sent = []
    guard = CommandGuard(SafetyLimits(control_dt=0.01, max_correction_age_s=5.0), emit=sent.append)
    wrapped = adapter.wrap_policy(lambda T: T, "nail", guard=guard)
    wrapped(robot.eef_pose())
    clock.t += 6.0
    with pytest.raises(StaleCorrectionError, match="old"):
        wrapped(robot.eef_pose())
    assert len(sent) == 1


def test_dict_policy_decorator_with_guard():
    adapter, _, robot = _adapter()
    guard = CommandGuard(SafetyLimits(control_dt=0.01))

    @grasp_adapted(adapter, "nail", pose_key="ee", action_key="target", guard=guard)
    def policy(obs):
        return {"target": obs["ee"], "gripper": 0.5}

    out = policy({"ee": robot.eef_pose()})
    assert out["gripper"] == 0.5
    np.testing.assert_allclose(out["target"], robot.eef_pose(), atol=1e-9)


def test_guarded_dome_replay_reaches_the_adapted_start_smoothly():
    C = corrective_from_grasps(S, D)
    T0 = se3.exp(np.r_[0.6, 0.0, 0.3, np.pi, 0.0, 0.0])
    poses = [T0]
    for _ in range(40):
        poses.append(poses[-1] @ se3.exp(np.r_[0.001, 0.0, 0.0005, 0.0, 0.002, 0.0]))
    skill = DomeSkill(T0, TwistSequence.from_world_poses(np.array(poses), 0.01))
    robot = KinematicRobot(se3.exp(np.r_[0.5, 0.1, 0.4, np.pi, 0, 0]))
    limits = SafetyLimits(control_dt=0.01)
    guard = CommandGuard(limits)
    log = replay_dome(robot, skill, C_eef=C, guard=guard)
    sent = np.array(robot.commands)
    prof = measure_profile(sent, 0.01)
    assert prof["peak_linear_speed"] <= limits.max_linear_speed * (1 + 1e-6)
    assert prof["peak_angular_speed"] <= limits.max_angular_speed * (1 + 1e-6)
    # the hand-off from the transition (at rest) into the skill (0.1 m/s at once) is shaped by the
    # streamed acceleration and jerk limits too; then the skill exactly
    assert prof["peak_linear_accel"] <= limits.max_stream_linear_accel * (1 + 1e-6)
    assert prof["peak_linear_jerk"] <= limits.max_stream_linear_jerk * (1 + 1e-6)
    assert guard.stats.clamped >= 1
    _, measured, _ = log.as_arrays()
    np.testing.assert_allclose(measured[-20:] @ D, np.array(poses[-20:]) @ S, atol=1e-9)
    with pytest.raises(InvalidInputError, match="emit"):
        replay_dome(robot, skill, C_eef=C, guard=CommandGuard(limits, emit=robot.servo_eef))


def test_guard_errors_are_unsafe_command_errors():
    assert issubclass(StaleCorrectionError, UnsafeCommandError)


def test_camera_check_false_skips_the_models_reference_view():
    """camera_check=False: an aligner's stored reference view is not checked (benchmarks score it apart)."""

    class Refusing:
        def check(self, camera):
            raise AssertionError("the camera check ran")

    _, aligner, robot = _adapter()
    aligner.camera_reference = Refusing()
    off = GraspAdapter({"hammer": aligner}, camera_check=False)
    off.record_skill_grasp("nail", "hammer", robot, BlankCamera())
    with pytest.raises(AssertionError, match="camera check ran"):
        GraspAdapter({"hammer": aligner}).record_skill_grasp("nail", "hammer", robot, BlankCamera())

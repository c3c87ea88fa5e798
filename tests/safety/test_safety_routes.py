"""Every route guarded by default and checking the correction before use; every refusal latching."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from mock_rig import BlankCamera, KinematicRobot

from skilladapt import safety as sf
from skilladapt.adaptation.adapter import DEFAULT_MIN_CONFIDENCE, GraspAdapter
from skilladapt.adaptation.aligner import FixedAligner
from skilladapt.adaptation.camera_check import CameraMovedError
from skilladapt.adaptation.skills import DomeSkill, PoseTrajectory, TwistSequence
from skilladapt.errors import InvalidInputError, LowConfidenceError
from skilladapt.geometry import se3
from skilladapt.integrations.policy import grasp_adapted
from skilladapt.integrations.replay import Expect, replay_dome, replay_pose_trajectory, replay_twists, resample_poses

HOME = se3.make(se3.so3_exp(np.array([math.pi, 0.0, 0.0])), np.array([0.5, 0.0, 0.3]))
C_SMALL = se3.from_xyz_rotvec([0.01, 0.0, 0.005, 0.0, 0.05, 0.0])


def _adapter(robot: KinematicRobot, D_X: np.ndarray = C_SMALL, confidence: float = 1.0, **kw: object) -> GraspAdapter:
    aligner = FixedAligner(np.eye(4))
    adapter = GraspAdapter({"hammer": aligner}, **kw)  # type: ignore[arg-type]
    adapter.record_skill_grasp("nail", "hammer", robot, BlankCamera())
    aligner.X_eef, aligner.confidence = D_X, confidence
    adapter.deploy("hammer", robot, BlankCamera())
    return adapter


def _path(n: int = 40, step: float = 0.002) -> np.ndarray:
    return np.stack([HOME @ se3.make(np.eye(3), [step * k, 0.0, 0.0]) for k in range(n)])


# --- safe by default ------------------------------------------------------------------------------


def test_every_route_is_guarded_unless_guard_none_and_that_warns_once() -> None:
    robot = KinematicRobot(HOME)
    adapter = _adapter(robot)
    policy = adapter.wrap_policy(lambda T: T @ se3.make(np.eye(3), [5.0, 0.0, 0.0]), "nail")  # a 5 m jump
    with pytest.raises(sf.FirstCommandJumpError):
        policy(robot.eef_pose())
    assert policy.guard is not None and policy.guard.robot is robot and policy.guard.halted
    sf.routes._WARNED.discard("AdaptedPolicy")
    with pytest.warns(sf.GuardDisabledWarning, match="guard=None"):
        adapter.wrap_policy(lambda T: T, "nail", guard=None)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        adapter.wrap_policy(lambda T: T, "nail", guard=None)  # once per route and process
    with pytest.raises(InvalidInputError, match="CommandGuard or None"):
        adapter.wrap_policy(lambda T: T, "nail", guard="yes")


def test_replays_are_guarded_by_default() -> None:
    robot = KinematicRobot(HOME)
    jump = _path(10)
    jump[5:, 0, 3] += 5.0  # a 5 m jump inside the skill
    with pytest.raises(sf.JumpLimitExceededError, match="nothing was sent"):
        replay_pose_trajectory(robot, PoseTrajectory.from_world_poses(jump, 0.01))
    assert robot.commands == []
    twists = np.zeros((5, 6))
    twists[2, 0] = 1e300
    with pytest.raises(sf.ImplausibleCommandError):
        replay_twists(robot, TwistSequence(twists, 0.01))
    assert robot.commands == []
    log = replay_pose_trajectory(robot, PoseTrajectory.from_world_poses(_path(), 0.01))  # a good one runs
    assert len(log.commanded) == 40


def test_replays_resample_the_skill_to_the_robots_cycle_time() -> None:
    """A 0.30 m/s skill recorded at dt = 0.1 s streams at 0.30 m/s on a 10 ms robot, not 3.0 m/s."""
    robot = KinematicRobot(HOME, control_dt=0.01)
    skill = PoseTrajectory.from_world_poses(_path(11, 0.03), 0.1)
    log = replay_pose_trajectory(robot, skill)
    cmd = np.asarray(log.commanded)
    prof = sf.measure_profile(cmd[10:-10], 0.01)
    assert prof["peak_linear_speed"] == pytest.approx(0.30, rel=1e-6)
    np.testing.assert_allclose(cmd[-1], skill.world_poses()[-1], atol=1e-9)
    assert len(cmd) == 101
    out = resample_poses(_path(3), 0.02, 0.01)
    assert len(out) == 5 and np.allclose(out[1][:3, 3], (HOME[:3, 3] + [0.001, 0, 0]))


@pytest.mark.parametrize("dt", [1e6, 50.0, 1e-5])
def test_absurd_skill_dt_is_a_typed_error(dt: float) -> None:
    robot = KinematicRobot(HOME)
    with pytest.raises(InvalidInputError, match="absurd"):
        replay_twists(robot, TwistSequence(np.zeros((3, 6)), dt))
    assert robot.commands == []


# --- the correction, checked on every route ---------------------------------------------------------


def test_min_confidence_defaults_to_the_calibrated_threshold() -> None:
    robot = KinematicRobot(HOME)
    assert GraspAdapter().min_confidence == DEFAULT_MIN_CONFIDENCE == 0.5
    with pytest.raises(LowConfidenceError):
        _adapter(robot, confidence=0.49)
    _adapter(robot, confidence=0.51)


@pytest.mark.parametrize("bad", [math.nan, None, "0.9", -0.1, 1.5, True])
def test_a_confidence_that_is_not_a_number_in_0_1_never_fails_open(bad: object) -> None:
    robot = KinematicRobot(HOME)
    with pytest.raises(sf.UntrustedCorrectionError):
        _adapter(robot, confidence=bad)  # type: ignore[arg-type]
    adapter = _adapter(robot)
    with pytest.raises(sf.UntrustedCorrectionError):
        adapter.set_deployment_alignment("hammer", C_SMALL, confidence=bad)  # type: ignore[arg-type]


def test_a_nan_confidence_recorded_anyway_is_not_read_as_trusted() -> None:
    robot = KinematicRobot(HOME)
    adapter = _adapter(robot)
    adapter._deployments["hammer"].confidence = math.nan  # min(1.0, nan) would read 1.0
    assert math.isnan(adapter.correction("nail").confidence)
    with pytest.raises(sf.UntrustedCorrectionError):
        adapter.adapt("nail", PoseTrajectory.from_world_poses(_path(), 0.01))


def test_created_at_is_robot_time_and_adapt_checks_the_age() -> None:
    robot = KinematicRobot(HOME)
    robot._t = 1234.5
    adapter = _adapter(robot, max_correction_age_s=10.0)
    corr = adapter.correction("nail")
    assert corr.created_at == pytest.approx(robot.now())
    adapter.adapt("nail", PoseTrajectory.from_world_poses(_path(), 0.01))
    robot._t += 10.01
    with pytest.raises(sf.StaleCorrectionError, match="robot time"):
        adapter.adapt("nail", PoseTrajectory.from_world_poses(_path(), 0.01))
    with pytest.raises(sf.StaleCorrectionError):
        replay_pose_trajectory(robot, PoseTrajectory.from_world_poses(_path(), 0.01), C_eef=corr)


def test_the_learned_aligners_trained_range_is_checked_on_every_route() -> None:
    robot = KinematicRobot(HOME)
    aligner = FixedAligner(np.eye(4))
    aligner.correction_bounds = sf.CorrectionBounds(0.02, 0.1)  # type: ignore[attr-defined]
    adapter = GraspAdapter({"hammer": aligner})
    adapter.record_skill_grasp("nail", "hammer", robot, BlankCamera())
    aligner.X_eef = se3.from_xyz_rotvec([0.03, 0.0, 0.0, 0.0, 0.0, 0.0])  # 30 mm > 20 mm
    adapter.deploy("hammer", robot, BlankCamera())
    skill = PoseTrajectory.from_world_poses(_path(), 0.01)
    with pytest.raises(sf.CorrectionOutOfRangeError):
        adapter.adapt("nail", skill)
    with pytest.raises(sf.CorrectionOutOfRangeError):
        replay_pose_trajectory(robot, skill, C_eef=adapter.correction("nail"))
    policy = adapter.wrap_policy(lambda T: T, "nail")
    with pytest.raises(sf.CorrectionOutOfRangeError):
        policy(robot.eef_pose())
    assert policy.guard.halted and robot.commands == []


def test_a_replay_checks_object_and_grasp_when_told_what_to_expect() -> None:
    robot = KinematicRobot(HOME)
    stamp = sf.CorrectionStamp(C_SMALL, "hammer", "3", robot.now(), 0.9)
    dome = DomeSkill(HOME, TwistSequence(np.zeros((3, 6)), 0.01))
    with pytest.raises(sf.CorrectionMismatchError):
        replay_dome(robot, dome, C_eef=stamp, expect=Expect(object="spoon"))
    with pytest.raises(sf.CorrectionMismatchError):
        replay_dome(robot, dome, C_eef=stamp, expect=Expect(object="hammer", grasp_id="4"))
    with pytest.raises(sf.MissingCorrectionError):
        replay_dome(robot, dome, C_eef=C_SMALL, expect=Expect(object="hammer"))  # a bare matrix
    assert robot.commands == []


def test_the_camera_check_runs_whenever_the_model_carries_a_reference_view() -> None:
    robot = KinematicRobot(HOME)
    aligner = FixedAligner(np.eye(4))

    class MovedCamera:
        calls = 0

        def check(self, camera: object) -> None:
            MovedCamera.calls += 1
            raise CameraMovedError("the background moved 12 px")

    aligner.camera_reference = MovedCamera()  # type: ignore[attr-defined]
    adapter = GraspAdapter({"hammer": aligner})  # no camera_reference given to the adapter
    with pytest.raises(CameraMovedError):
        adapter.record_skill_grasp("nail", "hammer", robot, BlankCamera())
    assert MovedCamera.calls == 1


# --- every refusal latches ---------------------------------------------------------------------------


def test_a_policy_that_raises_latches_the_guard() -> None:
    robot = KinematicRobot(HOME)
    adapter = _adapter(robot)
    calls = {"n": 0}

    def flaky(T_virtual: np.ndarray) -> np.ndarray:
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("camera timeout")
        return T_virtual

    policy = adapter.wrap_policy(flaky, "nail")
    policy(robot.eef_pose())
    robot._t += 0.01
    with pytest.raises(sf.PolicyFailedError, match="camera timeout"):
        policy(robot.eef_pose())
    robot._t += 0.01
    with pytest.raises(sf.GuardHaltedError):
        policy(robot.eef_pose())  # latched: the next call does not run the policy
    assert calls["n"] == 2


def test_a_missing_action_key_latches_the_guard() -> None:
    robot = KinematicRobot(HOME)
    adapter = _adapter(robot)
    guard = sf.CommandGuard()

    @grasp_adapted(adapter, "nail", action_key="target", guard=guard)
    def policy(obs: dict) -> dict:
        return {"gripper": 1.0}  # no "target"

    with pytest.raises(sf.PolicyFailedError, match="target"):
        policy({"T_world_eef": robot.eef_pose()})
    assert guard.halted
    guard2 = sf.CommandGuard()
    wrapped = grasp_adapted(adapter, "nail", guard=guard2)(lambda obs: obs["T_world_eef"])
    wrapped({"T_world_eef": robot.eef_pose()})
    with pytest.raises(sf.MissingActionKeyError):
        wrapped({"wrong": 1})
    assert guard2.halted


def test_a_pose_inside_the_old_guard_tolerance_but_outside_se3s_is_refused_and_latches() -> None:
    """One rule: a column 1 + 0.8e-5 long passed the old guard (1e-5 on the length) but not se3.check_rigid."""
    T = HOME.copy()
    T[:3, 0] *= 1.0 + 0.8e-5
    with pytest.raises(sf.InvalidTransformError):
        se3.check_rigid(T)
    g = sf.CommandGuard()
    g.start(HOME)
    with pytest.raises(sf.NonRigidCommandError):
        g.filter(T)
    assert g.halted


def test_a_torch_tensor_that_requires_grad_is_detached_not_a_bare_runtime_error() -> None:
    torch = pytest.importorskip("torch")
    g = sf.CommandGuard()
    g.start(HOME)
    t = torch.tensor(HOME, dtype=torch.float64, requires_grad=True)
    assert g.filter(t).status == "ok"
    bad = torch.tensor(HOME, dtype=torch.float32, requires_grad=True) * float("nan")
    with pytest.raises(sf.NonFiniteCommandError):
        sf.validate_command(bad, "pose")


def test_the_learned_aligner_exposes_its_trained_range_as_correction_bounds() -> None:
    from types import SimpleNamespace

    from skilladapt.learning.align.servo import ServoConfig, VisualServoAligner
    from skilladapt.learning.dataset import Ranges

    stub = SimpleNamespace(coarse=SimpleNamespace(ranges=Ranges((0.03, 0.04, 0.0), (0.0, 0.3, 0.4))),
                           config=ServoConfig())
    b = VisualServoAligner.correction_bounds.fget(stub)  # type: ignore[attr-defined]
    s = 2.0 * ServoConfig().clip_scale
    np.testing.assert_allclose(b.max_translation_m, s * 0.05)
    np.testing.assert_allclose(b.max_rotation_rad, s * 0.5)
    assert b.violation(se3.from_xyz_rotvec([s * 0.05 * 0.99, 0, 0, 0, 0, 0])) is None
    assert b.violation(se3.from_xyz_rotvec([s * 0.05 * 1.01, 0, 0, 0, 0, 0])) is not None

"""Visual servoing (eq. 9) on synthetic predictors: converges, and stops on divergence."""

from __future__ import annotations

import numpy as np
import pytest
import synthetic_rig as sr

from skilladapt.adaptation.aligner import Aligner
from skilladapt.errors import AlignmentError
from skilladapt.geometry import se3
from skilladapt.learning.align.servo import ServoConfig, VisualServoAligner
from skilladapt.learning.dataset import Ranges

RANGES = Ranges((0.06, 0.015, 0.04), (0.8, 0.8, 0.2))


class FullMask:
    def __init__(self, area=100, lose_after=None):
        self.area, self.calls, self.lose_after = area, 0, lose_after

    def predict(self, frame):
        self.calls += 1
        m = np.zeros((8, 8 * 100), bool)
        if self.lose_after is None or self.calls <= self.lose_after:
            m.flat[: self.area] = True
        return m


class ExactPredictor:
    """p_t = R_eef_obj · grasp⁻¹ · P_t⁻¹ (what a perfect network predicts), plus noise."""

    def __init__(self, robot, grasp, R_world_eef, noise_m=0.0, noise_rad=0.0, seed=0, sign=1.0):
        self.robot, self.grasp, self.R = robot, grasp, R_world_eef
        self.R_world_eef, self.ranges = R_world_eef, RANGES
        self.rng = np.random.default_rng(seed)
        self.noise = (noise_m, noise_rad)
        self.sign = sign

    def predict(self, frame, mask):
        P = se3.inverse(self.R) @ self.robot.eef_pose()
        p = se3.inverse(self.grasp) @ se3.inverse(P)  # R_eef_obj = identity
        if self.sign < 0:  # a broken network: pushes the wrong way, harder every step
            p = se3.inverse(p) @ se3.inverse(p)
        n = np.concatenate([self.rng.normal(0, self.noise[0], 3), self.rng.normal(0, self.noise[1], 3)])
        return p @ se3.from_xyz_rotvec(n)


def _setup(grasp, noise=(0.0, 0.0), sign=1.0, **cfg):
    robot = sr.SyntheticRobot()
    cam = sr.SyntheticCamera(robot, sr.SyntheticScene((16, 16)))
    R = sr.DEFAULT_R_WORLD_EEF
    f = ExactPredictor(robot, grasp, R, noise[0] * 3, noise[1] * 3, seed=1, sign=sign)
    g = ExactPredictor(robot, grasp, R, *noise, seed=2, sign=sign)
    al = VisualServoAligner(FullMask(), f, g, ServoConfig(**cfg))
    return robot, cam, al


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_servo_converges_with_a_noisy_exact_predictor(seed):
    rng = np.random.default_rng(seed)
    grasp = se3.random_uniform_box(rng, [0.05, 0.01, 0.03], np.deg2rad([40, 40, 8]))
    robot, cam, al = _setup(grasp, noise=(0.0005, np.deg2rad(0.2)))
    assert isinstance(al, Aligner)
    a = al.align(robot, cam)
    X_true = se3.inverse(grasp)
    e = se3.inverse(X_true) @ a.X_eef
    assert np.linalg.norm(e[:3, 3]) < 0.002
    assert np.rad2deg(se3.geodesic_angle(e[:3, :3])) < 0.5
    assert a.info["converged"] and a.info["phase"] == "fine"
    assert a.info["robot_seconds"] <= 5.0 + 0.3
    assert 0 < a.confidence <= 1
    # the paper's X = R⁻¹ · T(Λ) is close too
    e2 = se3.inverse(X_true) @ np.array(a.info["X_pose"])
    assert np.linalg.norm(e2[:3, 3]) < 0.004


def test_servo_respects_step_limits_and_time_budget():
    grasp = se3.from_xyz_rotvec([0.05, 0.0, 0.03, 0.6, -0.5, 0.0])
    robot, cam, al = _setup(grasp, max_step_m=0.004, max_step_rad=np.deg2rad(1.0), time_budget_s=0.3)
    poses = []
    orig = robot.move_eef_to

    def spy(T, **kw):
        poses.append(robot.eef_pose())
        orig(T, **kw)
        poses.append(robot.eef_pose())

    robot.move_eef_to = spy
    a = al.align(robot, cam)
    steps = [se3.inverse(poses[i]) @ poses[i + 1] for i in range(2, len(poses) - 1, 2)]
    assert max(np.linalg.norm(s[:3, 3]) for s in steps) <= 0.004 + 1e-9
    assert max(se3.geodesic_angle(s[:3, :3]) for s in steps) <= np.deg2rad(1.0) + 1e-9
    assert not a.info["converged"]  # not enough time to get there with such small steps
    assert a.info["robot_seconds"] < 0.3 + 0.1


def test_servo_stops_and_raises_on_a_diverging_predictor():
    grasp = se3.from_xyz_rotvec([0.02, 0.0, 0.01, 0.2, 0.1, 0.0])
    robot, cam, al = _setup(grasp, sign=-1.0)
    with pytest.raises(AlignmentError, match=r"growing|left the servo workspace|outside the trained range"):
        al.align(robot, cam)
    assert robot.servo_commands, "the robot was not told to stop"
    np.testing.assert_allclose(robot.servo_commands[-1], robot.eef_pose(), atol=1e-9)


def test_servo_raises_when_the_object_is_lost():
    grasp = se3.from_xyz_rotvec([0.02, 0.0, 0.01, 0.2, 0.1, 0.0])
    robot, cam, al = _setup(grasp)
    al.segmenter = FullMask(lose_after=3)
    with pytest.raises(AlignmentError, match="lost"):
        al.align(robot, cam)


def test_servo_in_streaming_mode_converges():
    grasp = se3.from_xyz_rotvec([0.03, 0.0, 0.02, 0.3, -0.2, 0.05])
    robot, cam, al = _setup(grasp, command="servo", time_budget_s=5.0)
    a = al.align(robot, cam)
    e = se3.inverse(se3.inverse(grasp)) @ a.X_eef
    assert np.linalg.norm(e[:3, 3]) < 0.002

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


def test_a_blocked_arm_is_named_when_the_eef_leaves_the_workspace():
    """A contact shoves the arm 5 cm along E y on the third move (the bread's fixture under the
    reference pose did, at 72-80° of grasp change): the stop names the arm not following the command,
    not the estimates; an arm that follows is not blamed, and the servo reports how closely it followed."""
    grasp = se3.from_xyz_rotvec([0.03, 0.0, 0.02, 0.0, 0.6, 0.0])
    robot, cam, al = _setup(grasp)
    orig, calls = robot.move_eef_to, []

    def shoved(T, **kw):
        calls.append(T)
        orig(T @ se3.from_xyz_rotvec([0.0, 0.05, 0.0, 0.0, 0.0, 0.0]) if len(calls) == 3 else T, **kw)

    robot.move_eef_to = shoved
    blocked = r"left the servo workspace.*did not follow the last servo command \(50\.0 mm"
    with pytest.raises(AlignmentError, match=blocked):
        al.align(robot, cam)

    robot, cam, al = _setup(se3.from_xyz_rotvec([0.02, 0.0, 0.01, 0.2, 0.1, 0.0]), sign=-1.0)
    with pytest.raises(AlignmentError) as e:
        al.align(robot, cam)
    assert "did not follow" not in str(e.value)

    robot, cam, al = _setup(grasp)
    a = al.align(robot, cam)
    assert a.info["converged"] and 0.0 <= a.info["follow_mm"] < 0.1 and a.info["follow_deg"] < 0.01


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


# --------------------------------------------------------------------------------------------
# a goal outside the trained range: the prior and the cascade (skilladapt.learning.align.cascade)
# --------------------------------------------------------------------------------------------

WIDE = Ranges((0.11, 0.015, 0.04), (0.8, 1.6, 0.2))
#: 75° about E y and 4 cm along E x: beyond RANGES (0.8 rad ≈ 46°), inside WIDE
FAR_GRASP = se3.from_xyz_rotvec([0.04, 0.0, 0.01, 0.0, np.deg2rad(75.0), 0.05])


class BiasedPredictor(ExactPredictor):
    """An exact predictor over ``ranges`` whose every prediction is off by a fixed ``bias``
    (what a model trained over a wide range does at the edge of it)."""

    def __init__(self, robot, grasp, R_world_eef, ranges, bias=None, **kw):
        super().__init__(robot, grasp, R_world_eef, **kw)
        self.ranges = ranges
        self.bias = se3.identity() if bias is None else bias

    def predict(self, frame, mask):
        return super().predict(frame, mask) @ self.bias


def _err(X, grasp):
    e = se3.inverse(se3.inverse(grasp)) @ X
    return float(np.linalg.norm(e[:3, 3])), float(np.rad2deg(se3.geodesic_angle(e[:3, :3])))


NARROW_NOISE = (0.0003, float(np.deg2rad(0.1)))


def _narrow(robot, grasp, noise=NARROW_NOISE):
    R = sr.DEFAULT_R_WORLD_EEF
    f = BiasedPredictor(robot, grasp, R, RANGES, noise_m=noise[0] * 3, noise_rad=noise[1] * 3, seed=1)
    g = BiasedPredictor(robot, grasp, R, RANGES, noise_m=noise[0], noise_rad=noise[1], seed=2)
    return VisualServoAligner(FullMask(), f, g, ServoConfig(time_budget_s=5.0))


def _wide(robot, grasp, bias):
    R = sr.DEFAULT_R_WORLD_EEF
    f = BiasedPredictor(robot, grasp, R, WIDE, bias=bias)
    return VisualServoAligner(FullMask(), f, None, ServoConfig(time_budget_s=5.0, max_step_rad=np.deg2rad(12.0)))


BIAS = se3.from_xyz_rotvec([0.004, -0.002, 0.003, 0.0, np.deg2rad(3.0), np.deg2rad(1.0)])


def test_narrow_models_alone_cannot_reach_a_goal_beyond_their_range():
    robot = sr.SyntheticRobot()
    cam = sr.SyntheticCamera(robot, sr.SyntheticScene((16, 16)))
    al = _narrow(robot, FAR_GRASP)
    try:
        _, ddeg = _err(al.align(robot, cam).X_eef, FAR_GRASP)
    except AlignmentError:
        return  # stopping is as good a failure here
    assert ddeg > 10.0, "the goal clip should hold it inside its range"


def test_a_prior_centres_the_servo_so_narrow_models_finish_far_from_the_reference():
    robot = sr.SyntheticRobot()
    cam = sr.SyntheticCamera(robot, sr.SyntheticScene((16, 16)))
    al = _narrow(robot, FAR_GRASP)
    prior = se3.inverse(FAR_GRASP) @ se3.from_xyz_rotvec([0.008, 0.003, -0.005, 0.05, -0.08, 0.03])
    a = al.align(robot, cam, prior=prior)
    dm, ddeg = _err(a.X_eef, FAR_GRASP)
    assert dm < 0.0015 and ddeg < 0.3
    # it started at R · prior, not at the reference pose
    assert robot.n_moves >= 1
    with pytest.raises(Exception, match="prior"):
        al.align(robot, cam, prior=np.eye(3))


def test_a_cascade_is_as_precise_as_the_narrow_models_beyond_their_range():
    from skilladapt.learning.align.cascade import CascadeAligner

    robot = sr.SyntheticRobot()
    cam = sr.SyntheticCamera(robot, sr.SyntheticScene((16, 16)))
    outer_alone = _wide(robot, FAR_GRASP, BIAS).align(robot, cam)
    dm_o, ddeg_o = _err(outer_alone.X_eef, FAR_GRASP)
    assert dm_o > 0.003 and ddeg_o > 2.0  # the wide model's bias stays in its own answer

    robot = sr.SyntheticRobot()
    cam = sr.SyntheticCamera(robot, sr.SyntheticScene((16, 16)))
    cascade = CascadeAligner(_wide(robot, FAR_GRASP, BIAS), _narrow(robot, FAR_GRASP), time_budget_s=5.0)
    assert isinstance(cascade, Aligner)
    a = cascade.align(robot, cam)
    dm, ddeg = _err(a.X_eef, FAR_GRASP)
    assert dm < 0.0015 and ddeg < 0.3
    assert a.info["aligner"] == "cascade" and "inner_failure" not in a.info
    assert a.info["robot_seconds"] <= 5.0 + 0.3
    assert "iterations" in a.info["outer"]


def test_a_cascade_falls_back_to_the_outer_answer_when_the_inner_stage_fails():
    from skilladapt.learning.align.cascade import CascadeAligner

    robot = sr.SyntheticRobot()
    cam = sr.SyntheticCamera(robot, sr.SyntheticScene((16, 16)))
    inner = _narrow(robot, FAR_GRASP)
    inner.segmenter = FullMask(area=5)  # the object looks lost to the inner stage's segmenter
    inner.reference_area_px = 100.0
    cascade = CascadeAligner(_wide(robot, FAR_GRASP, BIAS), inner)
    a = cascade.align(robot, cam)
    assert "lost" in a.info["inner_failure"]
    dm, ddeg = _err(a.X_eef, FAR_GRASP)
    assert dm < 0.012 and ddeg < 6.0  # the outer's (biased) answer, not the identity


def test_a_cascade_refuses_model_sets_with_different_reference_poses_and_bad_budgets():
    from skilladapt.errors import InvalidInputError
    from skilladapt.learning.align.cascade import CascadeAligner

    robot = sr.SyntheticRobot()
    outer, inner = _wide(robot, FAR_GRASP, BIAS), _narrow(robot, FAR_GRASP)
    with pytest.raises(InvalidInputError, match="outer_budget_s"):
        CascadeAligner(outer, inner, time_budget_s=2.0, outer_budget_s=3.0)
    inner.R_world_eef = inner.R_world_eef @ se3.from_xyz_rotvec([0.01, 0, 0, 0, 0, 0])
    with pytest.raises(InvalidInputError, match="reference pose"):
        CascadeAligner(outer, inner)


# --------------------------------------------------------------------------------------------
# servoing within a grasp family (skilladapt.geometry.grasp_family)
# --------------------------------------------------------------------------------------------

#: a parallel-jaw grasp change: 30° about the closing axis E y, 3 cm along E x, 1 cm along E z
PLANAR_GRASP = se3.from_xyz_rotvec([0.03, 0.0, 0.01, 0.0, np.deg2rad(30.0), 0.0])
#: what RGB barely sees: the models place the object 3 cm off along E y (the line of sight)
LINE_OF_SIGHT_BIAS = se3.from_xyz_rotvec([0.0, 0.03, 0.0, 0.0, 0.0, 0.0])


def _blind_along_y(robot, family=None):
    R = sr.DEFAULT_R_WORLD_EEF
    f = BiasedPredictor(robot, PLANAR_GRASP, R, RANGES, bias=LINE_OF_SIGHT_BIAS)
    g = BiasedPredictor(robot, PLANAR_GRASP, R, RANGES, bias=LINE_OF_SIGHT_BIAS)
    al = VisualServoAligner(FullMask(), f, g, ServoConfig(time_budget_s=5.0))
    al.grasp_family = family
    return al


def test_the_servo_moves_only_within_a_declared_grasp_family():
    from skilladapt.adaptation.aligner import capabilities
    from skilladapt.geometry.grasp_family import PlanarGrasps

    robot = sr.SyntheticRobot()
    cam = sr.SyntheticCamera(robot, sr.SyntheticScene((16, 16)))
    # without a family it chases the bias along E y, outside what it was trained on, and gives up
    with pytest.raises(AlignmentError, match="outside the trained range"):
        _blind_along_y(robot).align(robot, cam)
    poses = []
    orig = robot.move_eef_to

    def spy(T, **kw):
        orig(T, **kw)
        poses.append(se3.inverse(sr.DEFAULT_R_WORLD_EEF) @ robot.eef_pose())

    robot.move_eef_to = spy
    within = _blind_along_y(robot, PlanarGrasps("y"))
    assert capabilities(within).family_aware
    a = within.align(robot, cam)
    dm, ddeg = _err(a.X_eef, PLANAR_GRASP)
    assert dm < 1.5e-3 and ddeg < 0.3 and a.X_eef[1, 3] == 0.0
    # every servo pose was a member of the family: no turn about E x / E z, no move along E y
    assert max(abs(P[1, 3]) for P in poses) < 1e-9
    assert max(abs(se3.to_xyz_rotvec(P)[[3, 5]]).max() for P in poses) < 1e-9
    # told "no family" (what an adapter declaring None passes), it ignores its own declaration
    with pytest.raises(AlignmentError, match="outside the trained range"):
        within.align(robot, cam, grasp_family=None)


def test_a_cascade_servos_both_stages_within_the_family():
    from skilladapt.geometry.grasp_family import PlanarGrasps
    from skilladapt.learning.align.cascade import CascadeAligner

    robot = sr.SyntheticRobot()
    cam = sr.SyntheticCamera(robot, sr.SyntheticScene((16, 16)))
    R = sr.DEFAULT_R_WORLD_EEF
    wide = VisualServoAligner(
        FullMask(), BiasedPredictor(robot, PLANAR_GRASP, R, WIDE, bias=LINE_OF_SIGHT_BIAS), None, ServoConfig()
    )
    cascade = CascadeAligner(wide, _blind_along_y(robot))
    with pytest.raises(AlignmentError, match="outside the trained range"):  # chasing the bias, as above
        cascade.align(robot, cam)
    cascade.grasp_family = PlanarGrasps("y")
    dm, ddeg = _err(cascade.align(robot, cam).X_eef, PLANAR_GRASP)
    assert dm < 1.5e-3 and ddeg < 0.3

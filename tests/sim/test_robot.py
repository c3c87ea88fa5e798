"""SimRobot: the Robot protocol, IK accuracy, joint limits, unreachable poses, motion."""

from __future__ import annotations

import numpy as np
import pytest

from skilladapt.errors import InvalidTransformError, UnreachablePoseError
from skilladapt.geometry import se3
from skilladapt.protocols import Robot
from skilladapt.sim import IKSolver, SimRobot
from skilladapt.sim.robot import joint_move_time
from skilladapt.sim.scene import RobotRealism


def test_is_a_robot(box_world):
    robot = SimRobot(box_world)
    assert isinstance(robot, Robot)
    assert robot.control_dt == pytest.approx(box_world.config.control_dt)


def test_ik_reaches_random_reachable_targets(fresh_box_world):
    world = fresh_box_world
    ik = IKSolver(world, seed=1)
    rng = np.random.default_rng(0)
    q_ref = ik.solve_or_raise(world.T_world_ref)
    lo, hi = world.arm_limits[:, 0], world.arm_limits[:, 1]
    for _ in range(25):
        # a reachable target: forward kinematics of a random posture around the reference one
        q_true = np.clip(q_ref + rng.uniform(-0.5, 0.5, 7), lo, hi)
        T = ik.fk(q_true)
        r = ik.solve(T, q_ref)
        assert r.success
        T_got = ik.fk(r.q)
        assert np.linalg.norm(T_got[:3, 3] - T[:3, 3]) < 1e-4  # 0.1 mm
        assert np.degrees(se3.geodesic_angle(se3.inverse(T_got) @ T)) < 0.05
        assert np.all(r.q >= lo - 1e-12) and np.all(r.q <= hi + 1e-12)


def test_ik_keeps_away_from_joint_limits(fresh_box_world):
    world = fresh_box_world
    ik = IKSolver(world)
    rng = np.random.default_rng(2)
    lo, hi = world.arm_limits[:, 0], world.arm_limits[:, 1]
    margins = []
    for _ in range(15):
        T = world.T_world_ref @ se3.random_uniform_box(rng, 0.1, np.radians(25))
        q = ik.solve_or_raise(T)
        margins.append(np.minimum(q - lo, hi - q).min())
    assert np.min(margins) > 0.05  # rad


@pytest.mark.parametrize(
    "T",
    [
        se3.make(np.eye(3), [2.0, 0.0, 1.0]),  # 2 m away: outside the workspace
        se3.make(np.eye(3), [0.0, 0.0, 0.2]),  # inside the pedestal / below the base
    ],
)
def test_unreachable_pose_raises(fresh_box_world, T):
    world = fresh_box_world
    robot = SimRobot(world)
    q0 = world.arm_qpos
    with pytest.raises(UnreachablePoseError, match="cannot reach"):
        robot.teleport_eef_to(T)
    with pytest.raises(UnreachablePoseError):
        robot.move_eef_to(T)
    np.testing.assert_array_equal(world.arm_qpos, q0)  # nothing moved


def test_invalid_matrix_raises(box_world):
    with pytest.raises(InvalidTransformError):
        SimRobot(box_world).teleport_eef_to(np.full((4, 4), np.nan))


def test_move_eef_to_reaches_and_time_advances(fresh_box_world):
    world = fresh_box_world
    robot = SimRobot(world)
    T = world.T_world_ref @ se3.from_xyz_rotvec([0.05, -0.04, 0.03, 0.2, -0.1, 0.3])
    t0 = robot.now()
    robot.move_eef_to(T)
    assert robot.last_move is not None and robot.last_move.reached
    T_got = robot.eef_pose()
    assert np.linalg.norm(T_got[:3, 3] - T[:3, 3]) < 5e-4
    assert np.degrees(se3.geodesic_angle(se3.inverse(T_got) @ T)) < 0.1
    assert robot.now() > t0 + 0.1


def test_short_moves_past_the_ik_branch_end_still_arrive(fresh_box_world):
    """Servo-like 8° steps (0.25 s each) turning about +E y: the local IK branch ends near +48°
    (joint 4 at its limit). The move that needs another branch takes the time the joint speed needs
    and arrives; before, it stopped between the branches, 0.3 m / 139° from its goal."""
    world = fresh_box_world
    robot = SimRobot(world)
    robot.teleport_eef_to(world.T_world_ref)
    robot.hold(0.3)
    reconfigured = []
    for deg in range(8, 89, 8):
        T = world.T_world_ref @ se3.make(se3.so3_exp(np.deg2rad([0.0, deg, 0.0])), np.zeros(3))
        robot.move_eef_to(T, max_duration_s=0.25)
        m = robot.last_move
        assert m is not None
        reconfigured.append(m.reconfigured)
        assert m.pos_err_m < 6e-3 and np.degrees(m.rot_err_rad) < 1.0, (deg, m)
        assert m.reconfigured or m.duration_s <= 0.25 + 2 * robot.control_dt
    assert sum(reconfigured) == 1  # one change of branch on the way, and the steps after it stay on it
    robot.hold(0.5)
    T_got = robot.eef_pose()
    assert np.linalg.norm(T_got[:3, 3] - T[:3, 3]) < 1e-3
    assert np.degrees(se3.geodesic_angle(se3.inverse(T_got) @ T)) < 0.2


def test_servo_eef_is_one_control_cycle_towards_the_target(fresh_box_world):
    world = fresh_box_world
    robot = SimRobot(world)
    start = robot.eef_pose()
    target = start @ se3.make(np.eye(3), [0.0, 0.0, 0.03])
    t0 = robot.now()
    for k in range(1, 41):
        robot.servo_eef(target)
        assert robot.now() == pytest.approx(t0 + k * robot.control_dt)
    assert np.linalg.norm(robot.eef_pose()[:3, 3] - target[:3, 3]) < 1e-3


def test_teleport_is_kinematic_and_exact_on_a_perfect_arm(fresh_box_world):
    world = fresh_box_world
    robot = SimRobot(world, realism=RobotRealism.off())
    T = world.T_world_ref @ se3.from_xyz_rotvec([0.1, 0.05, -0.05, 0.3, 0.2, -0.4])
    t0 = robot.now()
    robot.teleport_eef_to(T)
    assert robot.now() == t0
    np.testing.assert_allclose(robot.eef_pose(), T, atol=2e-5)
    np.testing.assert_array_equal(robot.eef_pose(), robot.true_eef_pose())


def test_teleport_on_the_default_arm_takes_robot_time_and_reports_the_command(fresh_box_world):
    world = fresh_box_world
    robot = SimRobot(world)
    robot.teleport_eef_to(world.T_world_ref)
    q0 = robot.commanded_q
    T = world.T_world_ref @ se3.from_xyz_rotvec([0.1, 0.05, -0.05, 0.3, 0.2, -0.4])
    t0 = robot.now()
    q = robot.teleport_eef_to(T)
    r = robot.realism
    expected = joint_move_time(q - q0, r.joint_speed_rad_s, r.joint_accel_rad_s2, r.settle_s)
    # the warm start is the landed pose (q0 plus its arrival error, a few 1e-5 rad): same time to 1 ms
    assert robot.now() - t0 == pytest.approx(expected, abs=1e-3)
    assert robot.now() - t0 > r.settle_s + 0.1
    # the arm reports (about) the command, within the encoder noise and the arrival error ...
    assert np.linalg.norm(robot.eef_pose()[:3, 3] - T[:3, 3]) < 3e-4
    # ... while the true EEF is off by the calibration error
    assert np.linalg.norm(robot.true_eef_pose()[:3, 3] - T[:3, 3]) > 2e-4


def _track(world, robot, path):
    errs = []
    for T in path:
        robot.servo_eef(T)
        errs.append(float(np.linalg.norm(world.eef_pose()[:3, 3] - T[:3, 3])))
    return np.array(errs)


def test_velocity_feedforward_cuts_the_tracking_lag_and_holds_without_offset(fresh_box_world):
    world = fresh_box_world
    T0 = world.T_world_ref
    s = np.linspace(0.0, 1.0, 60)
    s = s**3 * (10 - 15 * s + 6 * s * s)
    path = np.stack([T0 @ se3.make(np.eye(3), [0.0, 0.1 * si, -0.06 * si]) for si in s])  # 10 cm in 1.2 s
    lag = {}
    for ff in (False, True):
        robot = SimRobot(world, velocity_feedforward=ff, realism=RobotRealism.off())
        robot.teleport_eef_to(T0)
        lag[ff] = _track(world, robot, path).max()
        robot.hold(0.6)
        # holding after the stream: the commanded joints themselves, no feed-forward left over
        np.testing.assert_array_equal(world.data.ctrl[world.arm_actuators], robot.commanded_q)
        assert np.linalg.norm(world.eef_pose()[:3, 3] - path[-1][:3, 3]) < 2e-4
    assert lag[True] < 0.4 * lag[False], lag
    assert lag[True] < 0.003  # ~0.18 m/s peak


def test_ik_restarts_do_not_depend_on_what_was_solved_before(fresh_box_world):
    """Issue 15: the same target from the same warm start gives bit-identical joints on a fresh
    solver and on one that solved other targets first (the restarts are seeded by the solve's inputs)."""
    world = fresh_box_world
    T_ref = world.T_world_ref
    lo, hi = world.arm_limits[:, 0], world.arm_limits[:, 1]
    q_ref = IKSolver(world).solve_or_raise(T_ref)
    # a warm start (and rest posture) from which the local solve fails: the random restarts decide
    q_far = np.clip(q_ref + 0.6 * np.array([1, -1, 1, -1, 1, -1, 1]), lo, hi)
    A = T_ref @ se3.from_xyz_rotvec([0.05, -0.1, 0.08, 0.6, -0.4, 1.0])
    B = T_ref @ se3.from_xyz_rotvec([-0.08, 0.06, 0.1, -0.5, 0.7, -1.2])

    def solver(seed=0):
        return IKSolver(world, seed=seed, q_rest=q_far)

    def run(ik, T):
        r = ik.solve(T, q_far, max_iters=20)
        return r.q, r.restarts, r.success, ik.solve_nearest(T, q_far)

    fresh = run(solver(), A)
    used = solver()
    first = run(used, A)
    run(used, B)
    again = run(used, A)
    assert fresh[2] and fresh[1] >= 2  # converged on a random restart (not the warm start, not q_rest) ...
    assert np.abs(run(solver(seed=1), A)[0] - fresh[0]).max() > 0.5  # ... whose draw decides the branch
    for got in (first, again):
        np.testing.assert_array_equal(got[0], fresh[0])
        assert got[1:3] == fresh[1:3]
        np.testing.assert_array_equal(got[3], fresh[3])

"""Motion safety on the simulated Sawyer (issue 7): guarded replays, a correction applied mid-run, NaN commands.

Every command goes through a :class:`skilladapt.safety.CommandGuard` with the sim's limits and workspace box
(:func:`skilladapt.sim.tasks.replay.sim_guard`) before ``SimRobot.servo_eef``.
"""

from __future__ import annotations

import numpy as np
import pytest

from skilladapt.geometry import se3
from skilladapt.geometry.correction import corrective_from_grasps
from skilladapt.safety import NonFiniteCommandError, measure_profile
from skilladapt.sim.skills_scripted import record_demo
from skilladapt.sim.tasks import get_task
from skilladapt.sim.tasks.evaluate import RobotRunner
from skilladapt.sim.tasks.replay import plan_start_posture, replay_on_robot, sim_guard, sim_workspace, switch_path

TOL = 1.05  # measured (tracked) peaks may exceed the plan by a few per cent; the plan keeps a 10 % margin


@pytest.fixture(scope="module")
def peg():
    task = get_task("peg_8mm")
    runner = RobotRunner(task)
    yield task, runner
    runner.close()


def _grasp_change(task):
    S = task.skill_grasp
    D = se3.make(se3.so3_exp([0.0, np.radians(30.0), 0.0]), np.zeros(3)) @ S @ se3.make(np.eye(3), [0.012, 0, 0])
    return S, D, corrective_from_grasps(S, D)


def _reset(runner, task, T_fix, grasp):
    w = runner.world
    w.reset()
    task.place_fixture(w.model, w.data, T_fix)
    w.set_grasp(grasp)


def _within(prof, lim, tol=TOL):
    return (prof["peak_linear_speed"] <= tol * lim.max_linear_speed
            and prof["peak_angular_speed"] <= tol * lim.max_angular_speed
            and prof["peak_linear_accel"] <= tol * lim.max_linear_accel
            and prof["peak_angular_accel"] <= tol * lim.max_angular_accel)


def test_sim_workspace_is_the_box_above_the_table(peg):
    _, runner = peg
    box = sim_workspace(runner.world)
    cfg = runner.world.config
    assert box.lo[2] > cfg.table_height and box.contains(runner.world.T_world_ref[:3, 3])
    assert not box.contains([cfg.table_center[0], 0.0, cfg.table_height - 0.01])


def test_guarded_replay_on_the_robot_succeeds_and_passes_every_command(peg):
    task, runner = peg
    T_fix = task.sample_fixture_pose(np.random.default_rng(2))
    S, D, C = _grasp_change(task)
    _reset(runner, task, T_fix, D)
    guard = sim_guard(runner.robot)
    log: dict = {}
    poses = record_demo(task, T_fix, S).eef_poses(C)
    res = replay_on_robot(runner.robot, task, poses, guard=guard, log=log)
    assert res.success, res.info
    assert guard.stats.rejected == 0 and guard.stats.ok == len(poses) - 1
    assert len(log["commanded"]) == len(poses) - 1 and log["transition_steps"] == 0


def test_first_command_transition_to_the_adapted_start_stays_within_the_limits(peg):
    task, runner = peg
    T_fix = task.nominal_T_world_fixture
    S, D, C = _grasp_change(task)
    demo = record_demo(task, T_fix, S)
    T0 = demo.eef_poses()[0]
    _reset(runner, task, T_fix, D)
    guard = sim_guard(runner.robot)
    log: dict = {}
    res = replay_on_robot(runner.robot, task, demo.eef_poses(C), guard=guard, start_pose=T0, log=log)
    assert res.success, res.info
    n = log["transition_steps"]
    assert n > 10
    start = log["measured_start"]  # the true pose (the calibration error: not T0 itself)
    prof = measure_profile(np.concatenate([start[None], np.asarray(log["measured"][:n + 1])]), runner.robot.control_dt)
    assert _within(prof, guard.limits), prof
    # the first streamed command was the measured pose (within the guard's first-command tolerance)
    assert np.linalg.norm(log["commanded"][0][:3, 3] - T0[:3, 3]) < guard.limits.first_command_tol_m + 1e-3


def test_skill_adapted_mid_run_moves_smoothly_to_its_new_path(peg):
    """Replay unadapted, apply C half-way through the approach (the correction blended in by a planned
    minimum-jerk switch while the skill keeps moving), every command through the guard: bounded speed
    and acceleration, then the tool on the skill's path and the task done."""
    task, runner = peg
    robot, w = runner.robot, runner.world
    T_fix = task.sample_fixture_pose(np.random.default_rng(5))
    S = task.skill_grasp
    D = se3.make(se3.so3_exp([0.0, np.radians(15.0), 0.0]), np.zeros(3)) @ S @ se3.make(np.eye(3), [0.01, 0, 0])
    C = corrective_from_grasps(S, D)
    demo = record_demo(task, T_fix, S)
    plain, adapted = demo.eef_poses(), demo.eef_poses(C)
    k = task.bottleneck_index // 2
    guard = sim_guard(robot)
    lim = guard.limits
    path, n = switch_path(plain, adapted, k, lim)
    assert k + n <= task.bottleneck_index + 10  # the correction is in before the peg reaches the block (15 mm)
    _reset(runner, task, T_fix, D)
    q0, feasible = plan_start_posture(robot, path)
    assert feasible
    robot.place_joints(q0)  # q0: the controller's joint coordinates (its IK)
    mon = task.monitor(w.model)
    guard.start(robot.eef_pose())
    measured = [robot.true_eef_pose()]  # the motion itself (the encoders add their noise to eef_pose)
    for T in path[1:]:
        robot.servo_eef(guard.filter(T).T_out)
        mon.update(w.data)
        measured.append(robot.true_eef_pose())
    measured = np.asarray(measured)
    assert guard.stats.rejected == 0 and guard.stats.clamped == 0
    prof = measure_profile(measured[k - 5: k + n + 5], robot.control_dt)  # around the switch
    assert _within(prof, lim), prof
    assert _within(measure_profile(measured, robot.control_dt), lim)  # and the whole run
    # the commands really changed: from the unadapted to the adapted path
    np.testing.assert_allclose(path[k], plain[k], atol=1e-12)
    np.testing.assert_allclose(path[k + n:], adapted[k + n:], atol=1e-9)
    # after the switch the tool follows the skill's (demonstrated) tool path
    tool_want = task.tool_path(T_fix)[k + n + 5:]
    tool_meas = measured[k + n + 5:] @ D
    err = np.linalg.norm(tool_meas[:, :3, 3] - tool_want[:, :3, 3], axis=1)
    assert err.max() < 0.003, err.max()
    res = mon.result(w.data)
    assert res.success, res.info


def test_a_nan_command_never_reaches_the_sim_robot(peg):
    task, runner = peg
    robot = runner.robot
    T_fix = task.nominal_T_world_fixture
    S = task.skill_grasp
    _reset(runner, task, T_fix, S)
    poses = record_demo(task, T_fix, S).eef_poses().copy()
    poses[20, 0, 3] = np.nan
    sent: list[np.ndarray] = []
    servo = robot.servo_eef

    def spy(T):
        sent.append(np.array(T, copy=True))
        servo(T)

    robot.servo_eef = spy  # type: ignore[method-assign]
    try:
        guard = sim_guard(robot)
        res = replay_on_robot(robot, task, poses, guard=guard)
    finally:
        del robot.servo_eef
    assert not res.success and res.info.get("rejected") == 1.0
    assert len(sent) == 19 and all(np.isfinite(T).all() for T in sent)
    assert guard.halted and guard.stats.rejected_by.get("non_finite") == 1
    g = sim_guard(robot)
    g.start(robot.eef_pose())
    with pytest.raises(NonFiniteCommandError):
        g.filter(poses[20])

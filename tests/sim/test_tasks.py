"""Tasks: fixtures compile and randomise with the seed, scripted runs succeed, misaligned runs fail.

The physics checks use the arm-less mocap world (fast); one slow test replays on the Sawyer scene.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from skilladapt.errors import UnknownObjectError
from skilladapt.geometry import se3
from skilladapt.sim.skills_scripted import eef_path, record_demo
from skilladapt.sim.tasks import TASKS, get_task
from skilladapt.sim.tasks.testworld import MocapWorld

NAMES = tuple(TASKS)


def test_registry_and_unknown_task():
    assert {"peg_2mm", "peg_4mm", "peg_8mm", "peg_12mm", "hammer", "screwdriver", "bread", "spoon", "wrench",
            "glass"} == set(NAMES)
    with pytest.raises(UnknownObjectError) as exc:
        get_task("juggle")
    assert "juggle" in str(exc.value) and "peg_2mm" in str(exc.value)


@pytest.mark.parametrize("name", NAMES)
def test_fixture_compiles_and_randomises_with_the_seed(name):
    task = get_task(name)
    spec = mujoco.MjSpec()
    root = task.add_fixtures(spec, np.random.default_rng(3))
    model = spec.compile()
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, task.fixture_body_name) >= 0
    assert root.name == task.fixture_body_name
    a = task.sample_fixture_pose(np.random.default_rng(7))
    b = task.sample_fixture_pose(np.random.default_rng(7))
    c = task.sample_fixture_pose(np.random.default_rng(8))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    se3.check_rigid(a)
    # stays on the table, upright, near the nominal pose
    nominal = task.nominal_T_world_fixture
    assert np.isclose(a[2, 3], nominal[2, 3]) and np.isclose(a[2, 2], 1.0)
    assert np.abs(a[:2, 3] - nominal[:2, 3]).max() <= task.fixture_xy_range_m + 1e-12


@pytest.mark.parametrize("name", NAMES)
def test_tool_path_is_smooth_and_follows_the_fixture(name):
    task = get_task(name)
    T_fix = task.sample_fixture_pose(np.random.default_rng(1))
    path = task.tool_path(T_fix)
    se3.check_rigid(path, batch=True)
    assert 0 < task.bottleneck_index < len(path) - 1
    steps = se3.inverse(path[:-1]) @ path[1:]
    assert np.linalg.norm(steps[:, :3, 3], axis=1).max() < 0.02  # < 1 m/s at dt = 0.02 s
    assert se3.geodesic_angle(steps).max() < 0.1
    # the path is defined in the fixture frame
    moved = se3.make(np.eye(3), [0.01, -0.02, 0.0]) @ T_fix
    np.testing.assert_allclose(task.tool_path(moved), se3.make(np.eye(3), [0.01, -0.02, 0.0]) @ path, atol=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_scripted_run_succeeds_and_misaligned_run_fails(name):
    task = get_task(name)
    world = MocapWorld(task, camera=False)
    T_fix = task.sample_fixture_pose(np.random.default_rng(0))
    world.place_fixture(T_fix)
    demo = record_demo(task, T_fix)
    ok = world.run(demo.eef_poses())
    assert ok.success, ok.info
    # the tool displaced by the task's misalignment (in O) at every step
    bad_path = task.tool_path(T_fix) @ task.misalignment @ se3.inverse(task.skill_grasp)
    bad = world.run(bad_path)
    assert not bad.success, bad.info


@pytest.mark.parametrize("name", ["peg_2mm", "screwdriver", "wrench", "spoon"])
def test_exact_correction_restores_success_under_a_new_grasp(name):
    task = get_task(name)
    world = MocapWorld(task, camera=False)
    T_fix = task.nominal_T_world_fixture
    S = task.skill_grasp
    D = S @ se3.make(se3.so3_exp([0.0, 0.0, 0.0]), [0.015, 0.0, 0.0])  # slid 15 mm along the handle
    D = se3.make(se3.so3_exp([0.0, np.radians(25.0), 0.0]), [0.0, 0.0, 0.0]) @ D  # turned 25° about E y
    demo = record_demo(task, T_fix, S)
    world.set_grasp(D)
    assert not world.run(demo.eef_poses()).success
    C = S @ se3.inverse(D)
    assert world.run(demo.eef_poses(C)).success


def test_demo_records_consistent_skills():
    task = get_task("hammer")
    T_fix = task.nominal_T_world_fixture
    demo = record_demo(task, T_fix)
    full = eef_path(task, T_fix, task.skill_grasp)
    np.testing.assert_allclose(demo.trajectory.world_poses(), full, atol=1e-12)
    np.testing.assert_allclose(demo.eef_poses(), full, atol=1e-9)  # approach + DOME twists replay the path
    np.testing.assert_allclose(demo.eef_poses(kind="pose"), full, atol=1e-12)
    np.testing.assert_allclose(demo.dome.T_world_bottleneck, full[task.bottleneck_index])
    C = se3.from_xyz_rotvec([0.01, 0.0, -0.02, 0.0, 0.3, 0.0])
    np.testing.assert_allclose(demo.eef_poses(C), full @ C, atol=1e-9)
    np.testing.assert_allclose(demo.eef_poses(C, kind="pose"), full @ C, atol=1e-9)


def test_hammer_drives_the_nail_and_reset_pulls_it_out():
    task = get_task("hammer")
    world = MocapWorld(task, camera=False)
    res = world.run(record_demo(task, task.nominal_T_world_fixture).eef_poses())
    assert res.info["nail_driven_mm"] >= 12.0
    task.reset(world.model, world.data)
    assert task.nail_drive_m(world.model, world.data) == 0.0


@pytest.mark.sim
@pytest.mark.parametrize("name", ["peg_2mm", "hammer", "glass"])
def test_scripted_run_on_the_sawyer(name):
    from skilladapt.errors import InvalidInputError
    from skilladapt.sim import assets

    try:
        assets.assets_dir()
    except InvalidInputError:
        pytest.skip("needs robosuite's robot assets")
    from skilladapt.sim.tasks.evaluate import RobotRunner
    from skilladapt.sim.tasks.replay import replay_on_robot

    task = get_task(name)
    runner = RobotRunner(task)
    try:
        T_fix = task.sample_fixture_pose(np.random.default_rng(0))
        w = runner.world
        w.reset()
        task.place_fixture(w.model, w.data, T_fix)
        w.set_grasp(task.skill_grasp)
        res = replay_on_robot(runner.robot, task, record_demo(task, T_fix).eef_poses())
        assert res.success, res.info
    finally:
        runner.close()


@pytest.mark.sim
def test_deployment_grasps_that_put_the_hand_into_the_fixture_are_redrawn():
    from skilladapt.geometry.correction import corrective_from_grasps
    from skilladapt.sim.tasks.evaluate import RobotRunner, sample_deployment_grasp
    from skilladapt.sim.tasks.replay import hand_clearance

    task = get_task("glass")
    runner = RobotRunner(task)
    try:
        seed = 7  # its first draw holds the stem low with the gripper tilted up: the palm under the foot
        T_fix = task.sample_fixture_pose(np.random.default_rng(seed))
        S = task.skill_grasp
        demo = record_demo(task, T_fix, S)
        first = runner.sampler(seed).sample()
        assert runner.hand_clearance(T_fix, first, demo.eef_poses(corrective_from_grasps(S, first))) < 0
        D, redrawn = sample_deployment_grasp(runner, task, T_fix, seed)
        assert redrawn >= 1
        assert hand_clearance(runner.world, task, demo.eef_poses(corrective_from_grasps(S, D))) >= 0
        # a grasp that is fine is kept as drawn (the same trials as before for the others)
        D0, r0 = sample_deployment_grasp(runner, task, task.sample_fixture_pose(np.random.default_rng(0)), 0)
        assert r0 == 0 and np.allclose(D0, runner.sampler(0).sample())
    finally:
        runner.close()


def test_hammer_blow_on_the_sleeve_is_a_miss():
    task = get_task("hammer")
    world = MocapWorld(task, camera=False)
    T_fix = task.nominal_T_world_fixture
    # struck 20 mm off the nail's axis: the head lands on the guide sleeve's rim
    bad = task.tool_path(T_fix) @ trans_x(0.02) @ se3.inverse(task.skill_grasp)
    res = world.run(bad)
    assert not res.success and res.info["nail_driven_mm"] < 12.0, res.info


def trans_x(x):
    return se3.make(np.eye(3), [x, 0.0, 0.0])

"""The camera-moved check on the simulated rig: a fixed camera passes, a bumped one is refused."""

from __future__ import annotations

import numpy as np
import pytest

from skilladapt.adaptation.camera_check import CameraMovedError, CameraReference
from skilladapt.errors import CorruptStateError
from skilladapt.geometry import se3
from skilladapt.sim import SceneConfig, SimCamera, SimRobot, build_world
from skilladapt.sim.camera import randomize_appearance


@pytest.fixture(scope="module")
def rig():
    world = build_world(SceneConfig(backdrop="textured"))
    robot = SimRobot(world)
    robot.teleport_eef_to(world.T_world_ref)
    yield world, robot, SimCamera(world, "rgb", seed=0)
    world.close()


def _bump_camera(world, translation_m=(0.0, 0.0, 0.0), yaw_rad=0.0):
    cid = world.model.camera("external").id
    pos0 = world.model.cam_pos[cid].copy()
    quat0 = world.model.cam_quat[cid].copy()
    world.model.cam_pos[cid] = pos0 + np.asarray(translation_m)
    R = se3.quat_to_matrix(quat0) @ se3.so3_exp([0.0, yaw_rad, 0.0])
    world.model.cam_quat[cid] = se3.matrix_to_quat(R)
    world.forward()
    return pos0, quat0


def test_fixed_camera_passes_while_the_robot_moves_and_lights_change(rig, tmp_path):
    world, robot, cam = rig
    ref = CameraReference.capture(cam)
    ref = CameraReference.load(ref.save(tmp_path / "camref"))
    rng = np.random.default_rng(0)
    for _ in range(3):
        robot.teleport_eef_to(world.T_world_ref @ se3.random_uniform_box(rng, 0.05, 0.3))
        res = ref.check(cam)
        assert not res.moved and res.shift_px < 0.5, res.describe()
    randomize_appearance(world, rng, strength=0.3)
    assert not ref.measure(cam.capture()).moved
    world.reset_appearance()


@pytest.mark.parametrize("bump", [dict(translation_m=(0.01, 0.0, 0.0)), dict(yaw_rad=np.radians(1.0))])
def test_a_bumped_camera_is_refused(rig, bump):
    world, robot, cam = rig
    robot.teleport_eef_to(world.T_world_ref)
    ref = CameraReference.capture(cam)
    pos0, quat0 = _bump_camera(world, **bump)
    try:
        with pytest.raises(CameraMovedError, match="camera moved"):
            ref.check(cam)
    finally:
        cid = world.model.camera("external").id
        world.model.cam_pos[cid], world.model.cam_quat[cid] = pos0, quat0
        world.forward()


def test_corrupt_reference_is_refused(tmp_path):
    (tmp_path / "x.json").write_text("{}")
    with pytest.raises(CorruptStateError):
        CameraReference.load(tmp_path / "x")


def test_adapter_refuses_to_align_after_the_camera_moved(rig):
    from skilladapt.adaptation.adapter import GraspAdapter
    from skilladapt.sim import OracleAligner

    world, robot, cam = rig
    robot.teleport_eef_to(world.T_world_ref)
    adapter = GraspAdapter({"thing": OracleAligner(world, np.eye(4))}, camera_reference=CameraReference.capture(cam))
    adapter.record_skill_grasp("s", "thing", robot, cam)
    pos0, quat0 = _bump_camera(world, translation_m=(0.0, 0.0, 0.01))
    try:
        with pytest.raises(CameraMovedError):
            adapter.deploy("thing", robot, cam)
    finally:
        cid = world.model.camera("external").id
        world.model.cam_pos[cid], world.model.cam_quat[cid] = pos0, quat0
        world.forward()

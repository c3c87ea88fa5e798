"""Scene composition: it builds, renders, holds its pose, and the object sits at T_world_eef · T_eef_obj."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.sim import CameraConfig, ObjectModel, SceneConfig, SimCamera, SimRobot, Task, build_world
from skilladapt.sim.oracle import Oracle


def test_builds_without_object_and_renders_non_blank():
    with build_world() as world:
        assert world.model.nu == 9  # 7 arm servos + 2 fingers
        assert world.obj is None and world.object_geoms.size == 0
        rgb = SimCamera(world, "rgb", resolution=(64, 64)).capture().rgb
        assert rgb.shape == (64, 64, 3) and rgb.dtype == np.uint8
        assert rgb.std() > 10  # not blank


def test_object_visible_at_reference_pose(box_world):
    cam = SimCamera(box_world, "rgb")
    rgb = cam.capture().rgb
    masks = Oracle(box_world, cam).masks()
    H, W = cam.resolution
    assert masks["object"].sum() > 0.02 * H * W  # shown large: > 2 % of the frame
    assert masks["eef"].sum() > 0
    assert not (masks["object"] & masks["eef"]).any()
    # the object's pixels differ from the background's
    obj_mean = rgb[masks["object"]].mean(axis=0)
    bg = ~(masks["object"] | masks["robot"])
    assert np.abs(obj_mean - rgb[bg].mean(axis=0)).max() > 20


def test_object_pose_is_eef_pose_times_grasp(fresh_box_world):
    world = fresh_box_world
    robot = SimRobot(world)
    rng = np.random.default_rng(3)
    grasps = [se3.identity(), se3.make(se3.so3_exp([0.0, 0.6, 0.0]), [0.0, 0.0, 0.004]),
              se3.make(np.eye(3), [0.03, 0.0, 0.0]) @ se3.make(se3.so3_exp([np.pi, 0, 0]), [0, 0, 0])]
    for G in grasps:
        world.set_grasp(G)
        for _ in range(3):
            robot.teleport_eef_to(world.T_world_ref @ se3.random_uniform_box(rng, 0.1, np.radians(20)))
            T_world_obj = world.object_pose()
            np.testing.assert_allclose(T_world_obj, world.eef_pose() @ G, atol=1e-6)
    # also under dynamics
    world.set_grasp(grasps[1])
    robot.hold(0.2)
    np.testing.assert_allclose(world.object_pose(), world.eef_pose() @ grasps[1], atol=1e-6)


def test_holds_pose_under_physics(fresh_box_world):
    world = fresh_box_world
    robot = SimRobot(world)
    T0 = world.eef_pose()
    robot.hold(1.0)
    T1 = world.eef_pose()
    assert np.linalg.norm(T1[:3, 3] - T0[:3, 3]) < 5e-4
    assert np.degrees(se3.geodesic_angle(se3.inverse(T0) @ T1)) < 0.1
    assert np.isfinite(world.data.qvel).all()


class _BlockTask:
    """A fixed block on the table, top 10 cm below the tool at the reference pose."""

    name = "block"

    def __init__(self) -> None:
        self.layout = None
        self.compiled = False

    def add_fixtures(self, spec: mujoco.MjSpec, layout) -> None:
        self.layout = layout
        top = spec.site("table_top")
        assert top is not None
        body = spec.worldbody.add_body(name="block_fixture", pos=[0.6, 0.0, 0.95])
        body.add_geom(name="block_geom", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.1, 0.1, 0.05], rgba=[0.3, 0.6, 0.3, 1])

    def after_compile(self, world) -> None:
        self.compiled = True


def test_task_hook_and_stable_contact(tools):
    task = _BlockTask()
    assert isinstance(task, Task)
    with build_world(obj=tools.BoxTool(), task=task) as world:
        assert isinstance(task.layout, np.random.Generator) and task.compiled
        robot = SimRobot(world)
        robot.move_eef_to(world.T_world_ref)
        # press the tool down onto the block (tool bottom at ~1.12 m, block top at 1.0 m)
        target = se3.make(np.eye(3), [0.0, 0.0, -0.16]) @ world.T_world_ref
        robot.move_eef_to(target, max_duration_s=2.0)
        assert np.isfinite(world.data.qpos).all() and np.abs(world.data.qvel).max() < 5.0
        assert world.data.ncon > 0
        z = world.eef_pose()[2, 3]
        assert z > target[2, 3] + 0.02  # stopped by the block, did not go through it
    # an explicit layout is passed through
    task2 = _BlockTask()
    with build_world(task=task2, task_layout="nominal"):
        assert task2.layout == "nominal"


def test_rejects_what_is_not_an_object_model():
    with pytest.raises(InvalidInputError, match="ObjectModel"):
        build_world(obj=object())  # type: ignore[arg-type]


def test_test_objects_implement_the_protocol(tools):
    assert isinstance(tools.BoxTool(), ObjectModel)
    assert isinstance(tools.RodTool(), ObjectModel)


def test_camera_config_changes_the_camera():
    cfg = SceneConfig(camera=CameraConfig(pos=(0.64, -0.9, 1.3), lookat=(0.64, 0.0, 1.1), fovy=30.0,
                                          resolution=(48, 80)))
    with build_world(cfg) as world:
        cam = SimCamera(world, "rgb")
        assert cam.resolution == (48, 80)
        assert world.model.cam_fovy[world.camera_id] == pytest.approx(30.0)
        np.testing.assert_allclose(world.data.cam_xpos[world.camera_id], [0.64, -0.9, 1.3], atol=1e-9)
        assert cam.capture().rgb.shape == (48, 80, 3)


def test_shadows_on_by_default_and_switchable():
    """On by default (the key light casts them; tests/sim/test_lighting.py checks they show)."""
    with build_world() as world:
        assert world.model.light_castshadow.sum() == 1
    with build_world(SceneConfig(shadows=False)) as world:
        assert not world.model.light_castshadow.any()

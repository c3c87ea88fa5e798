"""MuJoCo simulation of the rig: Sawyer + Rethink gripper, one fixed external camera, a
time-of-flight depth model, grasps set at run time and an evaluation-only oracle.

The core package (``skilladapt``) never imports this one. Usage::

    from skilladapt.sim import SceneConfig, build_world, SimRobot, SimCamera
    world = build_world(SceneConfig(), obj=my_object)          # obj implements ObjectModel
    robot, camera = SimRobot(world), SimCamera(world, "rgb")
    robot.move_eef_to(world.T_world_ref)
    frame = camera.capture()

Offscreen rendering uses EGL unless ``MUJOCO_GL`` is already set (it must be set before
``mujoco`` is first imported; importing ``skilladapt.sim`` first takes care of it).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from skilladapt.sim.camera import SimCamera, randomize_appearance
from skilladapt.sim.depth_sensor import ToFDepthModel
from skilladapt.sim.grasp import GraspSampler, check_grasp, get_grasp, set_grasp
from skilladapt.sim.oracle import Oracle, OracleAligner
from skilladapt.sim.robot import IKSolver, SimRobot
from skilladapt.sim.scene import (
    CameraConfig,
    ObjectModel,
    SceneConfig,
    SimWorld,
    Task,
    build_world,
    default_reference_pose,
)

__all__ = [
    "CameraConfig",
    "GraspSampler",
    "IKSolver",
    "ObjectModel",
    "Oracle",
    "OracleAligner",
    "SceneConfig",
    "SimCamera",
    "SimRobot",
    "SimWorld",
    "Task",
    "ToFDepthModel",
    "build_world",
    "check_grasp",
    "default_reference_pose",
    "get_grasp",
    "randomize_appearance",
    "set_grasp",
]

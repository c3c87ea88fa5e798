"""The evaluation-only oracle: true poses, corrective transforms, masks, K, extrinsics, clouds."""

from __future__ import annotations

import numpy as np

from skilladapt.adaptation.aligner import Aligner
from skilladapt.geometry import se3
from skilladapt.geometry.correction import corrective_transform
from skilladapt.sim import GraspSampler, Oracle, OracleAligner, SimCamera, SimRobot, set_grasp
from skilladapt.sim.scene import RobotRealism


def test_true_poses(box_world):
    oracle = Oracle(box_world)
    np.testing.assert_allclose(oracle.T_world_obj(), oracle.T_world_eef() @ oracle.T_eef_obj(), atol=1e-9)
    np.testing.assert_allclose(oracle.T_eef_obj(), se3.identity(), atol=1e-9)


def test_corrective_transform_and_oracle_aligner(fresh_box_world):
    world = fresh_box_world
    # a perfect arm: commanding T puts the EEF at T (the calibration error is the arm's, not the oracle's)
    robot, cam = SimRobot(world, realism=RobotRealism.off()), SimCamera(world, "rgb", resolution=(32, 32))
    R = se3.identity()  # reference grasp
    S, D = GraspSampler(world, seed=0).samples(2)
    aligner = OracleAligner(world, R)
    assert isinstance(aligner, Aligner)
    set_grasp(world, S)
    S_X = aligner.align(robot, cam).X_eef
    set_grasp(world, D)
    D_X = aligner.align(robot, cam).X_eef
    C = corrective_transform(S_X, D_X)
    np.testing.assert_allclose(C, Oracle.corrective_transform(S, D), atol=1e-9)
    # commanding T·C puts the tool where the skill grasp put it
    T = world.T_world_ref
    robot.teleport_eef_to(T @ C)
    np.testing.assert_allclose(world.object_pose(), T @ S, atol=1e-4)
    # aligning the reference grasp itself gives the identity
    set_grasp(world, R)
    np.testing.assert_allclose(aligner.align(robot, cam).X_eef, se3.identity(), atol=1e-9)


def test_intrinsics_extrinsics_and_point_cloud(box_world):
    cam = SimCamera(box_world, "depth", depth_model=None)
    oracle = Oracle(box_world, cam)
    masks = oracle.masks()
    # the centre of the head's camera-facing face projects into the object mask
    T_wo = box_world.object_pose()
    T_wc = oracle.T_world_cam()
    face_centres = [se3.transform_points(T_wo, np.array([0.12, s * 0.03, 0.0])) for s in (-1, 1)]
    visible = min(face_centres, key=lambda p: np.linalg.norm(p - T_wc[:3, 3]))
    u, v = oracle.project(visible)
    assert masks["object"][round(v), round(u)]
    # points back-projected from the ideal depth lie on the object's geometry (in O)
    pts_o = se3.transform_points(se3.inverse(T_wo), oracle.point_cloud())
    assert len(pts_o) > 200
    on_head = np.all(np.abs(pts_o - [0.12, 0, 0]) <= 0.03 + 1.5e-3, axis=1)
    on_handle = np.all(np.abs(pts_o) <= [0.09 + 1.5e-3, 0.01 + 1.5e-3, 0.012 + 1.5e-3], axis=1)
    assert (on_head | on_handle).mean() > 0.99
    # the camera looks at the workspace: optical axis points from the camera towards the EEF
    to_eef = box_world.eef_pose()[:3, 3] - T_wc[:3, 3]
    assert np.dot(T_wc[:3, 2], to_eef / np.linalg.norm(to_eef)) > 0.95
    K = oracle.K()
    assert K[0, 0] == K[1, 1] and K[0, 2] == (cam.resolution[1] - 1) / 2

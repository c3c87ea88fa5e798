"""The paper's central identity, property-tested: under the adapted commands the tool follows the
poses it followed under the skill grasp (float64, 1e-9), for every kind of command."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import rigid, trajectories

from skilladapt.adaptation.skills import DomeSkill, PoseTrajectory, TwistSequence, adapt
from skilladapt.geometry import se3
from skilladapt.geometry.correction import (
    adapt_delta,
    adapt_pose,
    adapt_twist,
    adapt_world_twist,
    corrective_from_grasps,
    corrective_transform,
    virtual_eef,
)

#: this file's hypothesis settings, applied per test (a loaded profile would be global to the run)
SETTINGS = settings(max_examples=120, deadline=None)

grasps = rigid(max_translation=0.15, max_angle=np.pi)
TOL = 1e-9


@SETTINGS
@given(grasps, grasps, grasps)
def test_C_from_alignments_equals_C_from_grasps_and_ignores_reference(S, D, R):
    # X = R · grasp⁻¹ for both grasps; C must not depend on the reference grasp R
    S_X, D_X = R @ se3.inverse(S), R @ se3.inverse(D)
    C = corrective_transform(S_X, D_X)
    np.testing.assert_allclose(C, corrective_from_grasps(S, D), atol=TOL)
    # for any EEF pose, the deployment tool pose under C equals the skill tool pose
    np.testing.assert_allclose(C @ D, S, atol=TOL)


@SETTINGS
@given(grasps, grasps)
def test_C_of_identical_grasps_is_identity(S, R):
    S_X = R @ se3.inverse(S)
    np.testing.assert_allclose(corrective_transform(S_X, S_X), np.eye(4), atol=1e-12)


@SETTINGS
@given(grasps, grasps, trajectories())
def test_pose_trajectory_tool_poses_match(S, D, T_world_eef):
    C = corrective_from_grasps(S, D)
    traj = PoseTrajectory.from_world_poses(T_world_eef, dt=0.05)
    adapted = adapt(traj, C)
    np.testing.assert_allclose(adapted.world_poses() @ D, traj.world_poses() @ S, atol=TOL)


@SETTINGS
@given(grasps, grasps, trajectories())
def test_twist_sequence_integrated_tool_poses_match(S, D, T_world_eef):
    C = corrective_from_grasps(S, D)
    tw = TwistSequence.from_world_poses(T_world_eef, dt=0.02)
    skill_tool = tw.integrate(T_world_eef[0]) @ S
    adapted_tool = adapt(tw, C).integrate(T_world_eef[0] @ C) @ D
    np.testing.assert_allclose(adapted_tool, skill_tool, atol=TOL)
    np.testing.assert_allclose(skill_tool, T_world_eef @ S, atol=TOL)


@SETTINGS
@given(grasps, grasps, trajectories())
def test_dome_skill_tool_poses_match(S, D, T_world_eef):
    C = corrective_from_grasps(S, D)
    skill = DomeSkill(T_world_eef[0], TwistSequence.from_world_poses(T_world_eef, dt=0.02))
    np.testing.assert_allclose(adapt(skill, C).world_poses() @ D, skill.world_poses() @ S, atol=TOL)


@SETTINGS
@given(grasps, grasps, trajectories(), st.sampled_from(["pose", "delta", "twist_eef", "twist_world"]))
def test_closed_loop_policy_tool_poses_match(S, D, T_world_eef, kind):
    """A closed-loop policy that drives the *tool* along a path, seeing the virtual EEF.

    Under the skill grasp it sees the real EEF; under the deployment grasp the virtual one. Either
    way the tool must visit the same poses."""
    tool_path = T_world_eef @ S
    dt = 0.05

    def policy(T_seen: np.ndarray, i: int):
        target = tool_path[i + 1] @ se3.inverse(S)  # EEF target under the skill grasp
        if kind == "pose":
            return target
        if kind == "delta":
            return se3.inverse(T_seen) @ target
        if kind == "twist_eef":
            return se3.log(se3.inverse(T_seen) @ target) / dt
        # world twist at the EEF origin: v = dp/dt, w = world-frame angular velocity
        v_world = (target[:3, 3] - T_seen[:3, 3]) / dt
        w_world = se3.so3_log(target[:3, :3] @ T_seen[:3, :3].T) / dt
        return np.concatenate([v_world, w_world])

    def step(T_real: np.ndarray, cmd: np.ndarray) -> np.ndarray:
        if kind == "pose":
            return cmd
        if kind == "delta":
            return T_real @ cmd
        if kind == "twist_eef":
            return T_real @ se3.exp(cmd * dt)
        R_next = se3.so3_exp(cmd[3:] * dt) @ T_real[:3, :3]
        return se3.make(R_next, T_real[:3, 3] + cmd[:3] * dt)

    def rollout(grasp: np.ndarray, C: np.ndarray) -> np.ndarray:
        T = T_world_eef[0] @ C
        tools = [T @ grasp]
        for i in range(len(T_world_eef) - 1):
            cmd = policy(virtual_eef(T, C), i)
            if kind == "pose":
                cmd = adapt_pose(cmd, C)
            elif kind == "delta":
                cmd = adapt_delta(cmd, C)
            elif kind == "twist_eef":
                cmd = adapt_twist(cmd, C)
            else:
                cmd = adapt_world_twist(cmd, T, C)
            T = step(T, cmd)
            tools.append(T @ grasp)
        return np.array(tools)

    under_skill = rollout(S, np.eye(4))
    under_deploy = rollout(D, corrective_from_grasps(S, D))
    np.testing.assert_allclose(under_skill, tool_path, atol=TOL)
    if kind == "twist_world":
        # a world twist held for dt is a first-order command: the real EEF's origin moves on a
        # chord instead of an arc, so the tool matches to first order in dt, not exactly.
        np.testing.assert_allclose(under_deploy, tool_path, atol=0.05)
    else:
        np.testing.assert_allclose(under_deploy, tool_path, atol=TOL)


@SETTINGS
@given(grasps, grasps, st.lists(st.floats(-1, 1, allow_nan=False), min_size=6, max_size=6))
def test_world_twist_mapping_is_exact_for_instantaneous_velocity(S, D, xi):
    """At the velocity level (dt -> 0) the world-twist map is exact: the real EEF's velocity makes
    the virtual EEF move with the commanded twist."""
    C = corrective_from_grasps(S, D)
    T = se3.exp(np.array([0.1, -0.2, 0.3, 0.2, 0.1, -0.3]))
    xi = np.array(xi)
    xi_real = adapt_world_twist(xi, T, C)
    h = 1e-6
    # real EEF after a tiny step under xi_real (world frame, about its own origin)
    R1 = se3.so3_exp(xi_real[3:] * h) @ T[:3, :3]
    T1 = se3.make(R1, T[:3, 3] + xi_real[:3] * h)
    V0, V1 = virtual_eef(T, C), virtual_eef(T1, C)
    v_virtual = (V1[:3, 3] - V0[:3, 3]) / h
    np.testing.assert_allclose(v_virtual, xi[:3], atol=1e-5)


def test_batched_adaptation_equals_looped():
    rng = np.random.default_rng(3)
    C = se3.exp(rng.normal(size=6) * 0.3)
    T = se3.exp(rng.normal(size=(9, 6)))
    xi = rng.normal(size=(9, 6))
    np.testing.assert_allclose(adapt_pose(T, C), np.array([adapt_pose(t, C) for t in T]), atol=1e-14)
    np.testing.assert_allclose(adapt_delta(T, C), np.array([adapt_delta(t, C) for t in T]), atol=1e-13)
    np.testing.assert_allclose(adapt_twist(xi, C), np.array([adapt_twist(x, C) for x in xi]), atol=1e-13)
    np.testing.assert_allclose(
        adapt_world_twist(xi, T, C),
        np.array([adapt_world_twist(x, t, C) for x, t in zip(xi, T, strict=True)]),
        atol=1e-13,
    )

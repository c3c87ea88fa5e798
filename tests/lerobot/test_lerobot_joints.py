"""Joint-space robots: the adapter's steps between LeRobot's own forward and inverse kinematics steps,
on the simulated Sawyer's kinematics (MuJoCo's model, the sim's IK)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("skilladapt.sim.policy_env")

from skilladapt.errors import InvalidInputError, UnsafeCommandError
from skilladapt.geometry import se3
from skilladapt.integrations.lerobot import EE_POSE_KEYS, joint_space_pipelines
from skilladapt.sim.lerobot_env.kinematics import MOTOR_NAMES, SawyerKinematics

NAMES = [*MOTOR_NAMES, "gripper"]


@pytest.fixture(scope="module")
def kin():
    k = SawyerKinematics()
    yield k
    k.close()


def _observation(q_rad: np.ndarray, gripper: float = 0.4) -> dict[str, float]:
    joints = {f"{n}.pos": float(np.degrees(v)) for n, v in zip(MOTOR_NAMES, q_rad, strict=True)}
    return {**joints, "gripper.pos": gripper}


def _pose(d: dict[str, float]) -> np.ndarray:
    return se3.from_xyz_rotvec(np.array([d[k] for k in EE_POSE_KEYS]))


def test_fk_and_ik_in_degrees(kin) -> None:
    q0 = kin.ik.solve_or_raise(kin.world.T_world_ref)
    T = kin.forward_kinematics(np.degrees(q0))
    np.testing.assert_allclose(T, kin.world.T_world_ref, atol=1e-4)
    T2 = T @ se3.exp(np.array([0.01, -0.02, 0.0, 0.05, 0.0, -0.1]))
    q = kin.inverse_kinematics(np.concatenate([np.degrees(q0), [0.3]]), T2)
    assert q.shape == (8,) and q[7] == 0.3  # the gripper's entry is passed through
    np.testing.assert_allclose(kin.forward_kinematics(q), T2, atol=1e-4)
    with pytest.raises(InvalidInputError, match="7 arm joints"):
        kin.forward_kinematics([0.0] * 3)


def test_policy_sees_the_virtual_eef_and_the_robot_gets_joints_reaching_T_C(kin) -> None:
    rng = np.random.default_rng(0)
    q0 = kin.ik.solve_or_raise(kin.world.T_world_ref)
    C = se3.exp(np.concatenate([rng.normal(0, 0.02, 3), rng.normal(0, 0.2, 3)]))
    obs_pipe, act_pipe = joint_space_pipelines(kin, NAMES, C)
    for _ in range(5):
        q = q0 + rng.uniform(-0.2, 0.2, 7)
        robot_obs = _observation(q)
        seen = obs_pipe(dict(robot_obs))
        assert not any(k.endswith(".pos") for k in seen)  # the joints are replaced by the EEF pose
        T_real = kin.forward_kinematics(np.degrees(q))
        np.testing.assert_allclose(_pose(seen), T_real @ se3.inverse(C), atol=1e-9)  # the virtual EEF
        assert seen["ee.gripper_pos"] == 0.4
        # the policy asks the virtual EEF to move a little; the robot gets joints that put the real EEF at V · C
        V = _pose(seen) @ se3.exp(rng.normal(0, 0.005, 6))
        action = {**dict(zip(EE_POSE_KEYS, se3.to_xyz_rotvec(V), strict=True)), "ee.gripper_pos": 0.1}
        joints = act_pipe((action, dict(robot_obs)))
        assert set(joints) == {f"{n}.pos" for n in NAMES}
        assert joints["gripper.pos"] == 0.1
        q_cmd = np.array([joints[f"{n}.pos"] for n in MOTOR_NAMES])
        T_cmd = kin.forward_kinematics(q_cmd)
        np.testing.assert_allclose(T_cmd[:3, 3], (V @ C)[:3, 3], atol=1e-4)
        assert np.degrees(se3.geodesic_angle(se3.inverse(T_cmd) @ V @ C)) < 0.05
        # without the correction the joints would put the real EEF at V instead
        assert np.linalg.norm(T_cmd[:3, 3] - V[:3, 3]) > 1e-3 or np.degrees(se3.geodesic_angle(C)) > 1


def test_the_guard_sits_before_the_inverse_kinematics(kin) -> None:
    q0 = kin.ik.solve_or_raise(kin.world.T_world_ref)
    C = se3.make(np.eye(3), [0.0, 0.0, 0.01])
    obs_pipe, act_pipe = joint_space_pipelines(kin, NAMES, C, control_dt=0.02)
    robot_obs = _observation(q0)
    V = _pose(obs_pipe(dict(robot_obs)))
    ok = act_pipe(({**dict(zip(EE_POSE_KEYS, se3.to_xyz_rotvec(V), strict=True)), "ee.gripper_pos": 0.0}, robot_obs))
    assert "right_j0.pos" in ok
    act_pipe.reset()
    far = V @ se3.make(np.eye(3), [0.0, 0.0, 0.05])  # the first command 5 cm from where the arm is
    with pytest.raises(UnsafeCommandError):
        act_pipe(({**dict(zip(EE_POSE_KEYS, se3.to_xyz_rotvec(far), strict=True)), "ee.gripper_pos": 0.0}, robot_obs))
    with pytest.raises(InvalidInputError, match="RobotKinematics"):
        joint_space_pipelines(object(), NAMES, C)

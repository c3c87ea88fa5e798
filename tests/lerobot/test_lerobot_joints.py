"""Joint-space robots: the adapter's steps between LeRobot's own forward and inverse kinematics steps,
on the simulated Sawyer's kinematics (MuJoCo's model, the sim's IK)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("skilladapt.sim.policy_env")

from skilladapt.errors import InvalidInputError, UnsafeCommandError
from skilladapt.geometry import se3
from skilladapt.integrations.lerobot import EE_POSE_KEYS, joint_space_pipelines
from skilladapt.safety import GuardDisabledWarning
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
    # random postures, far apart: this checks the kinematics, so without the guard (on purpose, warned)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GuardDisabledWarning)
        obs_pipe, act_pipe = joint_space_pipelines(kin, NAMES, C, guard=None)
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
    # the guard is on by default: it needs the robot's cycle, and a guard must be a CommandGuard
    with pytest.raises(InvalidInputError, match="control_dt"):
        joint_space_pipelines(kin, NAMES, C)
    with pytest.raises(InvalidInputError, match="CommandGuard"):
        joint_space_pipelines(kin, NAMES, C, guard="strict")


class _FakeLeRobotArm:
    """A connected LeRobot robot: joint positions in degrees, each observation a step towards the last
    command (``lag`` of the way left), on a simulated clock."""

    def __init__(self, q_deg: np.ndarray, lag: float = 0.0) -> None:
        self.q = np.asarray(q_deg, float).copy()
        self.target = self.q.copy()
        self.lag = lag
        self.sent: list[dict[str, float]] = []
        self.t = 0.0

    def get_observation(self) -> dict[str, float]:
        self.q = self.target + self.lag * (self.q - self.target)
        return {**{f"{n}.pos": float(v) for n, v in zip(MOTOR_NAMES, self.q, strict=True)}, "gripper.pos": 0.25}

    def now(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.t += seconds

    def send_action(self, action: dict[str, float]) -> dict[str, float]:
        self.sent.append(dict(action))
        self.target = np.array([action[f"{n}.pos"] for n in MOTOR_NAMES])
        return action


def test_a_lerobot_robot_is_a_skilladapt_robot(kin) -> None:
    from skilladapt.errors import UnreachablePoseError
    from skilladapt.integrations.lerobot.robot import LeRobotArm
    from skilladapt.protocols import Robot

    q0 = np.degrees(kin.ik.solve_or_raise(kin.world.T_world_ref))
    for lag in (0.0, 0.6):
        fake = _FakeLeRobotArm(q0, lag=lag)
        arm = LeRobotArm(fake, kin, NAMES, control_dt=0.02, clock=fake.now, sleep=fake.sleep)
        assert isinstance(arm, Robot)
        np.testing.assert_allclose(arm.eef_pose(), kin.forward_kinematics(q0), atol=1e-9)
        goal = arm.eef_pose() @ se3.exp(np.array([0.03, 0.0, -0.02, 0.0, 0.2, 0.0]))
        n_before = len(fake.sent)
        arm.move_eef_to(goal)
        T = arm.eef_pose()
        assert np.linalg.norm(T[:3, 3] - goal[:3, 3]) <= 1e-3
        assert np.degrees(se3.geodesic_angle(se3.inverse(T) @ goal)) <= 0.5
        # streamed, not jumped: at 0.1 m/s and 0.5 rad/s the 36 mm / 0.2 rad move takes >= 19 cycles
        assert len(fake.sent) - n_before >= 19
        assert all(a["gripper.pos"] == 0.25 for a in fake.sent)  # the gripper is left as it is
        assert fake.t >= 19 * 0.02 - 1e-9  # paced at control_dt
        # one servo cycle towards a nearby target: one action, whose joints reach it
        near = T @ se3.make(np.eye(3), [0.0, 0.0, 0.002])
        n_before = len(fake.sent)
        arm.servo_eef(near)
        assert len(fake.sent) == n_before + 1
        sent_q = np.array([fake.sent[-1][f"{n}.pos"] for n in MOTOR_NAMES])
        assert np.linalg.norm(kin.forward_kinematics(sent_q)[:3, 3] - near[:3, 3]) <= 1e-4
        # a pose out of reach: refused before anything moves
        sent = len(fake.sent)
        with pytest.raises(UnreachablePoseError, match="Nothing was moved"):
            arm.move_eef_to(se3.make(np.eye(3), [3.0, 0.0, 0.5]))
        assert len(fake.sent) == sent
    with pytest.raises(InvalidInputError, match="get_observation"):
        LeRobotArm(object(), kin, NAMES, control_dt=0.02)
    with pytest.raises(InvalidInputError, match="control_dt"):
        LeRobotArm(_FakeLeRobotArm(q0), kin, NAMES, control_dt=0.0)


class _OneStepKinematics:
    """LeRobot's placo solver as it behaves: each ``inverse_kinematics`` call is one damped step from
    the given joints (here a third of the way to the full solution), weights as LeRobot's."""

    def __init__(self, kin) -> None:
        self.kin, self.calls, self.weights = kin, 0, []

    def forward_kinematics(self, q):
        return self.kin.forward_kinematics(q)

    def inverse_kinematics(self, q, T, position_weight=1.0, orientation_weight=0.01):
        self.calls += 1
        self.weights.append((position_weight, orientation_weight))
        q = np.asarray(q, float)
        return q + (self.kin.inverse_kinematics(q, T) - q) / 3.0


def test_the_arm_works_with_a_one_step_solver_and_bounds_every_cycle(kin) -> None:
    from skilladapt.integrations.lerobot.robot import LeRobotArm

    q0 = np.degrees(kin.ik.solve_or_raise(kin.world.T_world_ref))
    one_step = _OneStepKinematics(kin)
    fake = _FakeLeRobotArm(q0)
    arm = LeRobotArm(fake, one_step, NAMES, control_dt=0.02, clock=fake.now, sleep=fake.sleep)
    goal = arm.eef_pose() @ se3.exp(np.array([0.02, -0.01, 0.01, 0.1, 0.0, -0.1]))
    arm.move_eef_to(goal)  # the pre-check and every cycle iterate the one-step solver
    T = arm.eef_pose()
    assert np.linalg.norm(T[:3, 3] - goal[:3, 3]) <= 1e-3
    assert np.degrees(se3.geodesic_angle(se3.inverse(T) @ goal)) <= 0.5
    assert one_step.calls > len(fake.sent) and set(one_step.weights) == {(1.0, 1.0)}  # the full pose is asked
    # a target 20 cm away in one servo cycle: the arm moves at most 0.1 m/s x 0.02 s = 2 mm
    here = arm.eef_pose()
    far = here @ se3.make(se3.so3_exp(np.array([0.0, 0.0, 0.5])), [0.2, 0.0, 0.0])
    arm.servo_eef(far)
    sent_q = np.array([fake.sent[-1][f"{n}.pos"] for n in MOTOR_NAMES])
    step = kin.forward_kinematics(sent_q)
    assert np.linalg.norm(step[:3, 3] - here[:3, 3]) <= 2e-3 + 1e-4
    assert se3.geodesic_angle(se3.inverse(here) @ step) <= 0.5 * 0.02 + 1e-3
    # a clock that jumps back an hour: the next cycle waits one control_dt, not an hour
    t = fake.t
    fake.t -= 3600.0
    arm.servo_eef(here)
    assert fake.t - (t - 3600.0) <= 0.02 + 1e-9

"""The simulated Sawyer's kinematics in the interface of LeRobot's ``RobotKinematics``.

LeRobot's kinematics steps (``ForwardKinematicsJointsToEEObservation``, ``InverseKinematicsEEToJoints``)
take a model with ``forward_kinematics(q_deg) -> T`` and ``inverse_kinematics(q_deg, T, ...) -> q_deg``
(degrees; on a real arm LeRobot's own, placo on the URDF). :class:`SawyerKinematics` gives them the
simulated Sawyer's: forward kinematics of MuJoCo's model of the arm and the damped-least-squares IK of
:class:`skilladapt.sim.robot.IKSolver`, in the world frame of the simulator (the robot's base frame
here). :func:`skilladapt.integrations.lerobot.joint_space_pipelines` composes them with the adapter's
steps; ``tests/lerobot/test_lerobot_joints.py`` checks the composition on this model.

The joint vector is the seven arm joints ``right_j0 … right_j6`` (:data:`MOTOR_NAMES`), in degrees;
a longer vector (LeRobot's IK step passes every ``*.pos`` of the observation, the gripper's last)
keeps its extra entries unchanged.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.types import F64

#: the arm's motors, in the kinematics' joint order (``gripper`` passes through as ``gripper.pos``)
MOTOR_NAMES = ("right_j0", "right_j1", "right_j2", "right_j3", "right_j4", "right_j5", "right_j6")


class SawyerKinematics:
    """FK and IK of the simulated Sawyer (degrees), as LeRobot's ``RobotKinematics`` offers them.

    ``world``: a :class:`~skilladapt.sim.world.SimWorld` (default: a bare one with the peg, built here
    and closed by :meth:`close`)."""

    def __init__(self, world: Any = None) -> None:
        from skilladapt.sim.robot import IKSolver

        self._own = world is None
        if world is None:
            from skilladapt.sim.scene import build_world
            from skilladapt.sim.tasks import get_task

            world = build_world(obj=get_task("peg_4mm").obj)
        self.world = world
        self.ik = IKSolver(world)

    def _arm(self, q_deg: ArrayLike, what: str) -> np.ndarray:
        q = np.asarray(q_deg, dtype=float).reshape(-1)
        if q.shape[0] < len(MOTOR_NAMES) or not np.all(np.isfinite(q)):
            raise InvalidInputError(
                f"{what} needs the {len(MOTOR_NAMES)} arm joints {list(MOTOR_NAMES)} in degrees (finite); got {q!r}"
            )
        return q

    def forward_kinematics(self, joint_pos_deg: ArrayLike) -> F64:
        """``T_world_eef`` of the arm joints (degrees)."""
        q = self._arm(joint_pos_deg, "forward_kinematics")
        return self.ik.fk(np.radians(q[: len(MOTOR_NAMES)]))

    def inverse_kinematics(
        self,
        current_joint_pos: ArrayLike,
        desired_ee_pose: ArrayLike,
        position_weight: float = 1.0,
        orientation_weight: float = 0.01,
    ) -> np.ndarray:
        """Arm joints (degrees) reaching ``desired_ee_pose``, from ``current_joint_pos``; the full pose is
        solved (the weights of LeRobot's interface are accepted, not used: the Sawyer has seven joints
        for six constraints). An unreachable pose keeps the best attempt, as LeRobot's solver does."""
        q = self._arm(current_joint_pos, "inverse_kinematics")
        T = se3.check_rigid(np.asarray(desired_ee_pose, float), "desired_ee_pose")
        n = len(MOTOR_NAMES)
        r = self.ik.solve(T, np.radians(q[:n]))
        out = q.copy()
        out[:n] = np.degrees(r.q)
        return out

    def close(self) -> None:
        if self._own:
            self.world.close()


__all__ = ["MOTOR_NAMES", "SawyerKinematics"]

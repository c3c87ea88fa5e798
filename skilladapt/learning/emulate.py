"""Emulated grasps: a robot whose kinematics lie by a known EEF-frame displacement ``M``.

Moving the EEF by ``M`` while the robot believes it is at the commanded pose makes the camera see
the grasp ``M · G`` instead of ``G`` (the paper's accuracy protocol, appendix II-A, and the data
collection itself). Used by the self-supervised confidence calibration
(:mod:`skilladapt.learning.align.calibrate`) and by the simulated experiments; the true corrective
transform is ``M⁻¹``. Needs only the :class:`skilladapt.protocols.Robot` protocol.
"""

from __future__ import annotations

from typing import Any

from skilladapt.geometry import se3
from skilladapt.types import F64


class DisplacedRobot:
    """A robot whose reported EEF pose is off by the EEF-frame displacement ``M`` (protocol (a)).

    Reports ``T_true · M⁻¹``; executes ``move_eef_to(T)`` / ``servo_eef(T)`` as ``T · M``. With ``M``
    set after the skill grasp was aligned, the next alignment sees the emulated deployment grasp
    ``M · S_eef_obj``; the true corrective transform is ``M⁻¹``. Everything else is forwarded.
    """

    def __init__(self, robot: Any, M: F64 | None = None) -> None:
        self.robot = robot
        self.M = se3.identity() if M is None else se3.check_rigid(M, "M")

    @property
    def control_dt(self) -> float:
        return float(self.robot.control_dt)

    def now(self) -> float:
        return float(self.robot.now())

    def eef_pose(self) -> F64:
        return self.robot.eef_pose() @ se3.inverse(self.M)

    def move_eef_to(self, T_world_eef: F64, *, max_duration_s: float | None = None) -> None:
        self.robot.move_eef_to(se3.check_rigid(T_world_eef, "T_world_eef") @ self.M, max_duration_s=max_duration_s)

    def servo_eef(self, T_world_eef_target: F64) -> None:
        self.robot.servo_eef(se3.check_rigid(T_world_eef_target, "T_world_eef_target") @ self.M)

    def teleport_eef_to(self, T_world_eef: F64) -> Any:
        return self.robot.teleport_eef_to(se3.check_rigid(T_world_eef, "T_world_eef") @ self.M)

    def __getattr__(self, name: str) -> Any:
        if name == "robot":
            raise AttributeError(name)
        return getattr(self.robot, name)

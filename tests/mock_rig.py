"""A kinematic mock rig for the adaptation-layer tests: the EEF goes exactly where it is told."""

from __future__ import annotations

import numpy as np

from skilladapt.adaptation.aligner import Alignment
from skilladapt.geometry import se3
from skilladapt.protocols import Frame


class KinematicRobot:
    """Robot protocol with perfect tracking; records every command it receives."""

    def __init__(self, T_world_eef: np.ndarray | None = None, control_dt: float = 0.01) -> None:
        self.T = np.eye(4) if T_world_eef is None else np.array(T_world_eef, dtype=float)
        self._dt = control_dt
        self._t = 0.0
        self.commands: list[np.ndarray] = []
        self.moves: list[np.ndarray] = []

    @property
    def control_dt(self) -> float:
        return self._dt

    def now(self) -> float:
        return self._t

    def eef_pose(self) -> np.ndarray:
        return self.T.copy()

    def move_eef_to(self, T_world_eef, *, max_duration_s=None) -> None:
        self.T = se3.check_rigid(T_world_eef, "T_world_eef").copy()
        self.moves.append(self.T.copy())
        self._t += 1.0

    def servo_eef(self, T_world_eef_target) -> None:
        self.T = se3.check_rigid(T_world_eef_target, "T_world_eef_target").copy()
        self.commands.append(self.T.copy())
        self._t += self._dt


class BlankCamera:
    resolution = (4, 4)

    def capture(self) -> Frame:
        return Frame(rgb=np.zeros((4, 4, 3), np.uint8), depth=None)


class TrueGraspAligner:
    """Oracle-style aligner for tests: knows the true grasp held now and the reference grasp."""

    def __init__(self, R_eef_obj: np.ndarray) -> None:
        self.R_eef_obj = R_eef_obj
        self.grasp: np.ndarray = R_eef_obj.copy()
        self.calls = 0

    def align(self, robot, camera) -> Alignment:
        self.calls += 1
        return Alignment(self.R_eef_obj @ se3.inverse(self.grasp), 1.0, {"aligner": "true-grasp"})

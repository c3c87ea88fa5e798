"""A LeRobot robot as skilladapt's :class:`~skilladapt.protocols.Robot`: the aligner on a real LeRobot arm.

:class:`LeRobotArm` wraps a connected LeRobot robot (``get_observation()`` with ``<motor>.pos``,
``send_action({<motor>.pos: ...})``, joint positions in degrees, LeRobot's convention) and a
kinematics model with LeRobot's ``RobotKinematics`` interface (on a real arm LeRobot's own, placo on
the arm's URDF; :class:`skilladapt.sim.lerobot_env.kinematics.SawyerKinematics` on the simulated
Sawyer). What the method needs of a robot — the measured EEF pose, a blocking interpolated move, one
streaming servo cycle, a clock — then comes from forward kinematics of the observed joints and
inverse kinematics of the targets. Poses are in the kinematics' base frame (the ``world`` of the
protocol: a fixed frame, which is all the method needs).

Every command is bounded where it leaves: one :meth:`~LeRobotArm.servo_eef` cycle moves the target at
most ``max_speed_m_s`` / ``max_speed_rad_s`` × ``control_dt`` from the measured pose (a distant target
is approached over several cycles, never jumped to), and the joints sent are those the inverse
kinematics reaches from the observed ones, iterated (LeRobot's placo solver takes one step per call)
until forward kinematics meets the target within a tenth of the tolerance or ``ik_iterations`` run
out. ``orientation_weight`` is the IK's weight on orientation (1: the full pose, which the aligner
needs; LeRobot's default 0.01 is meant for 5-DoF arms that cannot reach every orientation).

``move_eef_to`` checks the target first (inverse kinematics must reach it within the tolerance, else
:class:`~skilladapt.errors.UnreachablePoseError` and nothing moves), then streams an interpolated path
(over ``max_duration_s`` if given, never faster than the speed limits above) and waits until the
measured pose is within the tolerance (``settle_timeout_s``). The gripper's position is sent back as
observed. ``now()`` is the Unix time by default (the adapter stamps corrections with it, and
:class:`skilladapt.SavedCorrection` in another process compares ages with it); one cycle never waits
longer than ``control_dt``, whatever the clock does.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import InvalidInputError, UnreachablePoseError
from skilladapt.geometry import se3
from skilladapt.integrations.lerobot.joints import checked_kinematics, joint_positions, measured_eef_from_joints
from skilladapt.types import F64

__all__ = ["LeRobotArm"]


class LeRobotArm:
    """A LeRobot robot and its kinematics as a :class:`~skilladapt.protocols.Robot` (module docstring).

    ``motor_names``: the arm's motors in the kinematics' joint order (``gripper``, if named, is passed
    through); ``control_dt``: the cycle of :meth:`servo_eef` (s); ``clock`` / ``sleep``: the robot's
    time (default the Unix time; see the module docstring)."""

    def __init__(
        self,
        robot: Any,
        kinematics: Any,
        motor_names: Sequence[str],
        *,
        control_dt: float,
        max_speed_m_s: float = 0.10,
        max_speed_rad_s: float = 0.5,
        tolerance_m: float = 1e-3,
        tolerance_rad: float = math.radians(0.5),
        settle_timeout_s: float = 2.0,
        orientation_weight: float = 1.0,
        ik_iterations: int = 20,
        clock: Callable[[], float] = time.time,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        for method in ("get_observation", "send_action"):
            if not callable(getattr(robot, method, None)):
                raise InvalidInputError(f"robot must be a LeRobot robot with {method}(); got {type(robot).__name__}")
        names = checked_kinematics(kinematics, motor_names)
        for name, v in (
            ("control_dt", control_dt),
            ("max_speed_m_s", max_speed_m_s),
            ("max_speed_rad_s", max_speed_rad_s),
            ("tolerance_m", tolerance_m),
            ("tolerance_rad", tolerance_rad),
            ("settle_timeout_s", settle_timeout_s),
            ("orientation_weight", orientation_weight),
        ):
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InvalidInputError(f"{name} must be a positive number; got {v!r}")
        self.robot, self.kinematics, self.motor_names = robot, kinematics, names
        self._dt = float(control_dt)
        self.max_speed_m_s, self.max_speed_rad_s = float(max_speed_m_s), float(max_speed_rad_s)
        self.tolerance_m, self.tolerance_rad = float(tolerance_m), float(tolerance_rad)
        self.settle_timeout_s = float(settle_timeout_s)
        if isinstance(ik_iterations, bool) or not isinstance(ik_iterations, int) or ik_iterations < 1:
            raise InvalidInputError(f"ik_iterations must be a positive integer; got {ik_iterations!r}")
        self.orientation_weight, self.ik_iterations = float(orientation_weight), ik_iterations
        self._clock, self._sleep = clock, sleep
        self._fk = measured_eef_from_joints(kinematics, names)
        self._last_cycle: float | None = None

    # ---- the Robot protocol -----------------------------------------------------------------------

    @property
    def control_dt(self) -> float:
        return self._dt

    def now(self) -> float:
        return float(self._clock())

    def eef_pose(self) -> F64:
        return self._fk(self.robot.get_observation())

    def servo_eef(self, T_world_eef_target: NDArray[np.float64]) -> None:
        """One cycle: towards the target by at most the speed limits × ``control_dt`` from the measured
        pose, the joints that reach that step (from the observed ones) sent, then the rest of
        ``control_dt`` waited."""
        T = se3.check_rigid(np.asarray(T_world_eef_target, float), "T_world_eef_target")
        obs = self.robot.get_observation()
        q = self._joints(obs)
        here = se3.check_rigid(np.asarray(self.kinematics.forward_kinematics(q), float), "forward_kinematics(q)")
        dp, da = self._distance(here, T)
        s = min(
            1.0,
            self.max_speed_m_s * self._dt / dp if dp > 0 else 1.0,
            self.max_speed_rad_s * self._dt / da if da > 0 else 1.0,
        )
        step = T if s >= 1.0 else se3.interpolate(here, T, s)
        self.robot.send_action(self._joint_action(obs, self._solve(q, step)))
        self._pace()

    def move_eef_to(self, T_world_eef: NDArray[np.float64], *, max_duration_s: float | None = None) -> None:
        T = se3.check_rigid(np.asarray(T_world_eef, float), "T_world_eef")
        if max_duration_s is not None and not (math.isfinite(float(max_duration_s)) and float(max_duration_s) > 0):
            raise InvalidInputError(f"max_duration_s must be a positive number of seconds; got {max_duration_s!r}")
        obs = self.robot.get_observation()
        q_goal = self._solve(self._joints(obs), T)
        reached = np.asarray(self.kinematics.forward_kinematics(q_goal), float)
        dp, da = self._distance(reached, T)
        if dp > self.tolerance_m or da > self.tolerance_rad:
            p = np.round(T[:3, 3], 4).tolist()
            raise UnreachablePoseError(
                f"the arm cannot reach T_world_eef at {p} m: inverse kinematics gets within {dp * 1e3:.2f} mm / "
                f"{math.degrees(da):.2f}°; expected {self.tolerance_m * 1e3:.2f} mm / "
                f"{math.degrees(self.tolerance_rad):.2f}°. Nothing was moved."
            )
        start = self._fk(obs)
        dp, da = self._distance(start, T)
        duration = max(dp / self.max_speed_m_s, da / self.max_speed_rad_s, self._dt)
        if max_duration_s is not None:  # a shorter path in time; servo_eef still bounds every cycle
            duration = min(duration, max(float(max_duration_s), self._dt))
        n = max(1, math.ceil(duration / self._dt))
        for s in np.arange(1, n + 1) / n:
            self.servo_eef(se3.interpolate(start, T, s))
        t_end = self.now() + self.settle_timeout_s
        while True:
            dp, da = self._distance(self.eef_pose(), T)
            if dp <= self.tolerance_m and da <= self.tolerance_rad:
                return
            if self.now() >= t_end:
                raise UnreachablePoseError(
                    f"the arm did not settle at the target within {self.settle_timeout_s:.1f} s: it is "
                    f"{dp * 1e3:.2f} mm / {math.degrees(da):.2f}° away"
                )
            self.servo_eef(T)

    # ---- helpers ----------------------------------------------------------------------------------

    def _joints(self, obs: Any) -> np.ndarray:
        return joint_positions(obs, self.motor_names)

    def _solve(self, q0: np.ndarray, T: F64) -> np.ndarray:
        """Joints reaching ``T`` from ``q0``: the IK iterated from its own answer (a one-step solver such
        as LeRobot's placo converges over calls) until within a tenth of the tolerance."""
        q = np.asarray(q0, float)
        for _ in range(self.ik_iterations):
            q = np.asarray(
                self.kinematics.inverse_kinematics(
                    q, T, position_weight=1.0, orientation_weight=self.orientation_weight
                ),
                float,
            ).reshape(-1)
            if q.shape[0] < len(self.motor_names) or not np.all(np.isfinite(q)):
                raise UnreachablePoseError(f"inverse kinematics gave no finite joint positions for the target: {q!r}")
            dp, da = self._distance(np.asarray(self.kinematics.forward_kinematics(q), float), T)
            if dp <= 0.1 * self.tolerance_m and da <= 0.1 * self.tolerance_rad:
                break
        return q

    def _joint_action(self, obs: Any, q: np.ndarray) -> dict[str, float]:
        action = {f"{n}.pos": float(v) for n, v in zip(self.motor_names, q, strict=False)}
        if "gripper" in self.motor_names:
            action["gripper.pos"] = float(obs["gripper.pos"])
        return action

    @staticmethod
    def _distance(A: F64, B: F64) -> tuple[float, float]:
        return float(np.linalg.norm(A[:3, 3] - B[:3, 3])), float(se3.geodesic_angle(se3.inverse(A) @ B))

    def _pace(self) -> None:
        now = self.now()
        if self._last_cycle is not None:
            wait = min(self._last_cycle + self._dt - now, self._dt)  # a clock that jumps back waits one cycle
            if wait > 0:
                self._sleep(wait)
                now = self.now()
        self._last_cycle = now

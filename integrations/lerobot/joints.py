"""Joint-space robots: the adapter's steps between LeRobot's forward and inverse kinematics steps.

Most LeRobot robots observe and command joint positions (``<motor>.pos``). An EEF-space policy runs
on them through LeRobot's kinematics steps (``lerobot.robots.so_follower.robot_kinematic_processor``),
and the adapter's steps go between them:

* observation: ``ForwardKinematicsJointsToEEObservation`` (joints -> ``ee.x … ee.wz``,
  ``ee.gripper_pos``), then :class:`~.steps.VirtualEEFObservationStep` (the measured EEF -> the
  virtual EEF ``T · C⁻¹``): what the policy sees;
* action: the policy's absolute EEF target ``ee.x … ee.wz`` (and ``ee.gripper_pos``) ->
  :class:`~.steps.EEFActionCorrectionStep` (``T · C``) -> optionally :class:`~.steps.EEFSafetyStep`
  (the motion-safety guard, the measured EEF from forward kinematics of the observed joints) ->
  ``InverseKinematicsEEToJoints`` (-> ``<motor>.pos``): what the robot gets.

``kinematics`` is anything with LeRobot's ``RobotKinematics`` interface (``forward_kinematics(q_deg)``
-> 4x4, ``inverse_kinematics(q_deg, T, position_weight=, orientation_weight=)`` -> ``q_deg``): LeRobot's
own (placo on the arm's URDF) on a real arm, :class:`skilladapt.sim.lerobot_env.kinematics.SawyerKinematics`
on the simulated Sawyer. ``motor_names`` are the robot's motors in the kinematics' joint order; as in
LeRobot, the one named ``gripper`` is passed through as ``gripper.pos``. The frame of the EEF poses is
the kinematics' base frame, a fixed frame, so absolute targets adapt as ``T · C``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.geometry.commands import CorrectionSource
from skilladapt.integrations.lerobot._lerobot import DataProcessorPipeline
from skilladapt.integrations.lerobot.steps import EEFActionCorrectionStep, EEFSafetyStep, VirtualEEFObservationStep
from skilladapt.safety import DEFAULT_GUARD, resolve_guard
from skilladapt.types import F64

__all__ = ["checked_kinematics", "joint_positions", "joint_space_pipelines", "measured_eef_from_joints"]


def checked_kinematics(kinematics: Any, motor_names: Sequence[str]) -> list[str]:
    """The motor names as a list, once ``kinematics`` has LeRobot's ``RobotKinematics`` interface and
    every name is a non-empty string (a typed error otherwise)."""
    for method in ("forward_kinematics", "inverse_kinematics"):
        if not callable(getattr(kinematics, method, None)):
            raise InvalidInputError(
                f"kinematics must have LeRobot's RobotKinematics interface ({method}); got {type(kinematics).__name__}"
            )
    names = list(motor_names) if isinstance(motor_names, Sequence) and not isinstance(motor_names, str) else []
    if not names or not all(isinstance(n, str) and n for n in names):
        raise InvalidInputError(f"motor_names must be a non-empty list of motor names; got {motor_names!r}")
    return names


def joint_positions(observation: Any, motor_names: Sequence[str]) -> np.ndarray:
    """The observed ``<motor>.pos`` of ``motor_names`` (degrees, LeRobot's convention), in that order;
    a typed error names what is missing or not a finite number."""
    try:
        q = np.array([float(observation[f"{n}.pos"]) for n in motor_names], dtype=float)
    except (KeyError, TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"the observation must hold every motor's position {[f'{n}.pos' for n in motor_names]}; "
            f"missing or not a number: {exc}"
        ) from None
    if not np.all(np.isfinite(q)):
        raise InvalidInputError(f"the observed motor positions must be finite; got {q.tolist()}")
    return q


def measured_eef_from_joints(kinematics: Any, motor_names: Sequence[str]) -> Callable[[Any], F64]:
    """``observation -> T_base_eef``: forward kinematics of the observed ``<motor>.pos`` (degrees)."""
    names = list(motor_names)

    def eef_pose(observation: Any) -> F64:
        q = joint_positions(observation, names)
        return se3.check_rigid(np.asarray(kinematics.forward_kinematics(q), float), "forward_kinematics(q)")

    return eef_pose


def joint_space_pipelines(
    kinematics: Any,
    motor_names: Sequence[str],
    correction: CorrectionSource,
    *,
    guard: Any = DEFAULT_GUARD,
    control_dt: float | None = None,
    orientation_weight: float = 0.01,
) -> tuple[DataProcessorPipeline, DataProcessorPipeline]:
    """``(observation_pipeline, action_pipeline)`` of a joint-space robot for an EEF-space policy under
    the correction ``C`` (see the module docstring).

    ``observation_pipeline(robot_observation)`` -> the observation with the virtual EEF ``ee.*`` in
    place of the joints; ``action_pipeline((policy_action, robot_observation))`` -> the joint action.
    The motion-safety step sits before the inverse kinematics: by default a new guard for the robot's
    cycle ``control_dt`` (required then: a typed error otherwise), or the given ``guard`` (a
    :class:`~skilladapt.safety.CommandGuard`); ``guard=None`` runs without one, with a
    :class:`~skilladapt.safety.GuardDisabledWarning`. The caller resets the action pipeline
    (``reset()``) at every new episode.
    """
    from lerobot.processor import RobotProcessorPipeline
    from lerobot.processor.converters import (
        observation_to_transition,
        robot_action_observation_to_transition,
        transition_to_observation,
        transition_to_robot_action,
    )
    from lerobot.robots.so_follower.robot_kinematic_processor import (
        ForwardKinematicsJointsToEEObservation,
        InverseKinematicsEEToJoints,
    )

    names = checked_kinematics(kinematics, motor_names)
    observation = RobotProcessorPipeline(
        steps=[
            ForwardKinematicsJointsToEEObservation(kinematics=kinematics, motor_names=names),
            VirtualEEFObservationStep(correction=correction),
        ],
        to_transition=observation_to_transition,
        to_output=transition_to_observation,
        name="skilladapt_joint_observation",
    )
    steps: list[Any] = [EEFActionCorrectionStep(correction=correction, mode="absolute")]
    if guard is None:
        resolve_guard(None, route="joint_space_pipelines")  # no guard: warned once per process
    else:
        if guard is DEFAULT_GUARD and control_dt is None:
            raise InvalidInputError(
                "joint_space_pipelines guards the actions by default and needs the robot's cycle for it: pass "
                "control_dt=<seconds>, guard=CommandGuard(...), or guard=None to run without the guard"
            )
        given = None if guard is DEFAULT_GUARD else resolve_guard(guard, route="joint_space_pipelines")
        steps.append(  # with given None, the step builds the default guard for control_dt
            EEFSafetyStep(guard=given, control_dt=control_dt, eef_pose=measured_eef_from_joints(kinematics, names))
        )
    steps.append(
        InverseKinematicsEEToJoints(
            kinematics=kinematics, motor_names=names, orientation_weight=float(orientation_weight)
        )
    )
    action = RobotProcessorPipeline(
        steps=steps,
        to_transition=robot_action_observation_to_transition,
        to_output=transition_to_robot_action,
        name="skilladapt_joint_action",
    )
    return observation, action

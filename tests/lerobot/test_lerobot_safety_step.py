"""The motion-safety guard as a registered LeRobot step, in a real RobotProcessorPipeline."""

from __future__ import annotations

import math

import numpy as np
import pytest
from lerobot.processor import ProcessorStepRegistry, RobotProcessorPipeline
from lerobot.processor.converters import robot_action_observation_to_transition, transition_to_robot_action

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.integrations.lerobot import EE_POSE_KEYS, EEFActionCorrectionStep, EEFSafetyStep
from skilladapt.safety import (
    CommandGuard,
    FirstCommandJumpError,
    GuardHaltedError,
    MissingActionKeyError,
    NonFiniteCommandError,
    SafetyLimits,
    WorkspaceBox,
)


def _pipe(*steps):
    return RobotProcessorPipeline[tuple[dict, dict], dict](
        steps=list(steps),
        name="robot_action_processor",
        to_transition=robot_action_observation_to_transition,
        to_output=transition_to_robot_action,
    )


def _d(T):
    return {k: float(v) for k, v in zip(EE_POSE_KEYS, se3.to_xyz_rotvec(T), strict=True)}


def _T(d):
    return se3.from_xyz_rotvec([float(d[k]) for k in EE_POSE_KEYS])


T0 = se3.from_xyz_rotvec([0.5, 0.0, 0.3, math.pi, 0.0, 0.0])


def test_registered_and_passes_small_steps_unchanged():
    assert ProcessorStepRegistry.get("skilladapt_eef_safety") is EEFSafetyStep
    pipe = _pipe(EEFSafetyStep(guard=CommandGuard(SafetyLimits(control_dt=0.01))))
    T = T0.copy()
    for _ in range(20):
        T = T @ se3.exp(np.r_[0.001, 0.0, 0.0, 0.0, 0.0, 0.002])
        out = pipe(({**_d(T), "ee.gripper_pos": 0.3}, _d(T0)))
        np.testing.assert_allclose(_T(out), T, atol=1e-9)
        assert out["ee.gripper_pos"] == 0.3


def test_nan_is_stopped_where_lerobots_bounds_step_lets_it_through():
    pipe = _pipe(EEFSafetyStep(guard=CommandGuard(SafetyLimits(control_dt=0.01))))
    bad = _d(T0)
    bad["ee.y"] = float("nan")
    with pytest.raises(NonFiniteCommandError):
        pipe((bad, _d(T0)))


def test_first_command_jump_latches_until_reset_and_workspace_clamps():
    step = EEFSafetyStep(
        guard=CommandGuard(SafetyLimits(control_dt=0.01), workspace=WorkspaceBox([0.2, -0.5, 0.1], [0.8, 0.5, 0.3005]))
    )
    pipe = _pipe(step)
    far = T0 @ se3.exp(np.r_[0.01, 0, 0, 0, 0, 0])  # 1 cm from the measured pose
    with pytest.raises(FirstCommandJumpError):
        pipe((_d(far), _d(T0)))
    with pytest.raises(GuardHaltedError):
        pipe((_d(T0), _d(T0)))
    pipe.reset()
    out = pipe((_d(T0), _d(T0)))
    np.testing.assert_allclose(_T(out), T0, atol=1e-9)
    up = T0.copy()
    up[2, 3] += 0.002  # 2 mm up: past the workspace's top at 0.3005
    out = pipe((_d(up), _d(T0)))
    assert _T(out)[2, 3] <= 0.3005 + 1e-12


def test_after_the_correction_step_the_adapted_start_is_refused_as_a_jump():
    """A skill started under a new grasp moves its first target by C: never sent as a jump."""
    C = se3.from_xyz_rotvec([0.03, 0.0, 0.01, 0.0, 0.5, 0.0])
    pipe = _pipe(
        EEFActionCorrectionStep(correction=C), EEFSafetyStep(guard=CommandGuard(SafetyLimits(control_dt=0.01)))
    )
    with pytest.raises(FirstCommandJumpError, match="plan_transition"):
        pipe((_d(T0), _d(T0)))


def test_a_missing_key_latches_and_a_default_step_needs_the_cycle_time():
    guard = CommandGuard(SafetyLimits(control_dt=0.01))
    pipe = _pipe(EEFSafetyStep(guard=guard))
    pipe((_d(T0), _d(T0)))
    bad = _d(T0)
    del bad["ee.z"]
    with pytest.raises(MissingActionKeyError):
        pipe((bad, _d(T0)))
    assert guard.halted
    with pytest.raises(InvalidInputError, match="cycle time"):
        EEFSafetyStep()
    assert EEFSafetyStep(control_dt=0.001).guard.limits.step_m == pytest.approx(0.0004)

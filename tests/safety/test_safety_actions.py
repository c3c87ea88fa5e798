"""The pure part of the LeRobot safety step (ActionGuard): dict actions through a CommandGuard."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skilladapt import safety as sf
from skilladapt.geometry import se3
from skilladapt.safety.actions import EE_POSE_KEYS, ActionGuard

T0 = se3.from_xyz_rotvec([0.5, 0.0, 0.3, math.pi, 0.0, 0.0])


def _d(T: np.ndarray) -> dict[str, float]:
    return {k: float(v) for k, v in zip(EE_POSE_KEYS, se3.to_xyz_rotvec(T), strict=True)}


def test_small_steps_pass_and_other_entries_are_kept() -> None:
    step = ActionGuard(sf.CommandGuard(sf.SafetyLimits(control_dt=0.01)))
    out = step.action({**_d(T0), "ee.gripper_pos": 0.3}, _d(T0))
    assert out["ee.gripper_pos"] == 0.3
    np.testing.assert_allclose(se3.from_xyz_rotvec([out[k] for k in EE_POSE_KEYS]), T0, atol=1e-9)


@pytest.mark.parametrize(
    "mutate,err",
    [
        (lambda a: a.pop("ee.z"), sf.MissingActionKeyError),
        (lambda a: a.update({"ee.y": math.nan}), sf.NonFiniteCommandError),
        (lambda a: a.update({"ee.y": "0.1"}), sf.UnknownCommandLayoutError),
        (lambda a: a.update({"ee.gripper_pos": math.inf}), sf.NonFiniteCommandError),
        (lambda a: a.update({"ee.wx": 7.0, "ee.wy": 0.0, "ee.wz": 0.0}), sf.ImplausibleCommandError),
        (lambda a: a.update({"ee.x": a["ee.x"] + 0.2}), sf.JumpLimitExceededError),
    ],
)
def test_every_refusal_latches_the_guard(mutate, err) -> None:
    guard = sf.CommandGuard(sf.SafetyLimits(control_dt=0.01))
    step = ActionGuard(guard)
    step.action(_d(T0), _d(T0))
    bad = _d(T0)
    mutate(bad)
    with pytest.raises(err):
        step.action(bad, _d(T0))
    assert guard.halted
    with pytest.raises(sf.GuardHaltedError):
        step.action(_d(T0), _d(T0))
    step.reset()
    step.action(_d(T0), _d(T0))  # re-armed from the measured pose in the observation


def test_no_measured_pose_is_a_typed_refusal() -> None:
    step = ActionGuard(sf.CommandGuard())
    with pytest.raises(sf.MissingActionKeyError, match="measured EEF pose"):
        step.action(_d(T0), {"image": None})
    with pytest.raises(sf.InvalidInputError, match="emit"):
        ActionGuard(sf.CommandGuard(emit=print))

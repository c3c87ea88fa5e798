"""Twist-sequence and DOME-style replay on a kinematic robot, adapted and not."""

from __future__ import annotations

import numpy as np
import pytest
from mock_rig import KinematicRobot

from skilladapt.adaptation.skills import DomeSkill, PoseTrajectory, TwistSequence
from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.geometry.correction import corrective_from_grasps
from skilladapt.integrations.replay import replay_dome, replay_pose_trajectory, replay_twists


@pytest.fixture
def rng() -> np.random.Generator:
    """A generator of the test's own (same seed for every test): no draw depends on which tests ran first."""
    return np.random.default_rng(11)


def _path(rng: np.random.Generator, n=30):
    T0 = se3.exp(np.array([0.5, 0.1, 0.3, 0.0, 3.0, 0.0]))
    steps = se3.exp(rng.normal(size=(n, 6)) * 0.01)  # under the 5 cm / 0.25 rad per-cycle jump limit
    out = [T0]
    for s in steps:
        out.append(out[-1] @ s)
    return np.array(out)


@pytest.mark.parametrize("kind", ["pose", "twists", "dome"])
def test_replay_moves_tool_along_skill_path(kind, rng):
    S, D = se3.exp(rng.normal(size=6) * 0.1), se3.exp(rng.normal(size=6) * 0.1)
    C = corrective_from_grasps(S, D)
    T = _path(rng)
    robot = KinematicRobot(se3.exp(np.r_[0.4, 0, 0.5, 0, 0, 0]), control_dt=0.02)  # the skill's dt: no resampling
    if kind == "pose":
        log = replay_pose_trajectory(robot, PoseTrajectory.from_world_poses(T, 0.02), C_eef=C, guard=None)
        skill_tool = T @ S
    elif kind == "twists":
        log = replay_twists(robot, TwistSequence.from_world_poses(T, 0.02), T_world_start=T[0], C_eef=C, guard=None)
        skill_tool = T[1:] @ S
    else:
        log = replay_dome(robot, DomeSkill(T[0], TwistSequence.from_world_poses(T, 0.02)), C_eef=C, guard=None)
        skill_tool = T[1:] @ S
    _, measured, _ = log.as_arrays()
    np.testing.assert_allclose(measured @ D, skill_tool, atol=1e-9)
    # the move to the adapted start is one interpolated move, not a streamed jump
    np.testing.assert_allclose(robot.moves[0], T[0] @ C, atol=1e-12)
    assert len(robot.commands) == len(skill_tool)


def test_replay_rejects_wrong_skill_type():
    with pytest.raises(InvalidInputError, match="DomeSkill"):
        replay_dome(KinematicRobot(), TwistSequence(np.zeros((2, 6)), 0.1))

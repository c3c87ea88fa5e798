"""Recorded-skill containers: construction errors, persistence, relative-motion semantics."""

from __future__ import annotations

import numpy as np
import pytest

from skilladapt.adaptation.skills import DomeSkill, PoseTrajectory, TwistSequence, adapt, load_skill, save_skill
from skilladapt.errors import CorruptStateError, InvalidInputError, InvalidTransformError, ShapeError
from skilladapt.geometry import se3


@pytest.fixture
def rng() -> np.random.Generator:
    """A generator of the test's own (same seed for every test): no draw depends on which tests ran first."""
    return np.random.default_rng(5)


def _poses(rng: np.random.Generator, n=6):
    return se3.exp(rng.normal(size=(n, 6)) * 0.3)


def test_pose_trajectory_from_world_poses_roundtrip(rng):
    T = _poses(rng)
    traj = PoseTrajectory.from_world_poses(T, 0.05)
    np.testing.assert_allclose(traj.world_poses(), T, atol=1e-12)
    np.testing.assert_allclose(traj.T_start_eef[0], np.eye(4), atol=1e-12)
    assert len(traj) == 6 and traj.duration_s == pytest.approx(0.3)
    moved = traj.with_start(np.eye(4))
    np.testing.assert_allclose(moved.world_poses(), traj.T_start_eef, atol=1e-12)


def test_twists_integrate_back_to_the_poses(rng):
    T = _poses(rng, 10)
    tw = TwistSequence.from_world_poses(T, 0.01)
    np.testing.assert_allclose(tw.integrate(T[0]), T, atol=1e-9)


@pytest.mark.parametrize(
    "make, err, msg",
    [
        (lambda: PoseTrajectory(np.eye(4), np.zeros((0, 4, 4)), 0.1), ShapeError, "N >= 1"),
        (lambda: PoseTrajectory(np.eye(4), np.stack([np.eye(4)]), 0.0), InvalidInputError, "dt"),
        (lambda: PoseTrajectory(np.eye(4), np.stack([np.eye(4)]), float("nan")), InvalidInputError, "dt"),
        (lambda: PoseTrajectory(np.eye(3), np.stack([np.eye(4)]), 0.1), ShapeError, "T_world_start"),
        (lambda: TwistSequence(np.zeros((3, 5)), 0.1), ShapeError, r"\(\.\.\., 6\)"),
        (lambda: TwistSequence(np.full((3, 6), np.inf), 0.1), InvalidTransformError, "NaN or inf"),
        (lambda: DomeSkill(np.eye(4), "twists"), InvalidInputError, "TwistSequence"),  # type: ignore[arg-type]
        (lambda: adapt("skill", np.eye(4)), InvalidInputError, "wrap_policy"),  # type: ignore[arg-type]
    ],
)
def test_bad_skills_are_refused(make, err, msg):
    with pytest.raises(err, match=msg):
        make()


@pytest.mark.parametrize("kind", ["pose", "twists", "dome"])
def test_save_load_roundtrip(tmp_path, kind, rng):
    T = _poses(rng)
    skill = {
        "pose": PoseTrajectory.from_world_poses(T, 0.05),
        "twists": TwistSequence.from_world_poses(T, 0.05),
        "dome": DomeSkill(T[0], TwistSequence.from_world_poses(T, 0.05)),
    }[kind]
    path = save_skill(skill, tmp_path / f"{kind}.npz")
    back = load_skill(path)
    assert type(back) is type(skill)
    C = se3.exp(rng.normal(size=6) * 0.1)
    a, b = adapt(skill, C), adapt(back, C)
    pa = a.world_poses() if not isinstance(a, TwistSequence) else a.integrate(np.eye(4))
    pb = b.world_poses() if not isinstance(b, TwistSequence) else b.integrate(np.eye(4))
    np.testing.assert_allclose(pa, pb, atol=1e-12)


def test_corrupt_skill_file(tmp_path):
    p = tmp_path / "bad.npz"
    p.write_bytes(b"garbage")
    with pytest.raises(CorruptStateError, match=r"bad\.npz"):
        load_skill(p)

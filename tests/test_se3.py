"""Property tests of the SE(3) algebra (float64; near-identity inputs exact, as jaxlie tests them)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import near_identity, rigid

from skilladapt.errors import InvalidTransformError, ShapeError
from skilladapt.geometry import se3

#: this file's hypothesis settings, applied per test (a loaded profile would be global to the run)
SETTINGS = settings(max_examples=150, deadline=None)


@SETTINGS
@given(rigid())
def test_exp_log_roundtrip(T):
    assert np.allclose(se3.exp(se3.log(T)), T, atol=1e-9)


@SETTINGS
@given(near_identity())
def test_log_exp_near_identity_is_exact(xi):
    T = se3.exp(xi)
    assert se3.is_rigid(T, 1e-12)
    np.testing.assert_allclose(se3.log(T), xi, rtol=1e-9, atol=1e-18)


@SETTINGS
@given(rigid(max_angle=1e-6 * 3))
def test_exp_log_tiny_rotation(T):
    np.testing.assert_allclose(se3.exp(se3.log(T)), T, atol=1e-12)


def test_log_near_pi_is_stable():
    for eps in [0.0, 1e-12, 1e-9, 1e-6]:
        for axis in np.eye(3):
            rv = axis * (np.pi - eps)
            R = se3.so3_exp(rv)
            back = se3.so3_log(R)
            # at pi, axis and -axis describe the same rotation
            assert np.allclose(se3.so3_exp(back), R, atol=1e-12)
            assert abs(np.linalg.norm(back) - (np.pi - eps)) < 1e-8


@SETTINGS
@given(rigid(), rigid())
def test_inverse_and_compose(A, B):
    assert np.allclose(se3.compose(A, se3.inverse(A)), np.eye(4), atol=1e-12)
    assert np.allclose(se3.inverse(A @ B), se3.inverse(B) @ se3.inverse(A), atol=1e-12)


@SETTINGS
@given(rigid(), st.lists(st.floats(-2, 2, allow_nan=False), min_size=6, max_size=6))
def test_adjoint_conjugates_twists(T, xi):
    xi = np.array(xi)
    lhs = T @ se3.exp(xi) @ se3.inverse(T)
    rhs = se3.exp(se3.adjoint(T) @ xi)
    assert np.allclose(lhs, rhs, atol=1e-9)


@SETTINGS
@given(rigid())
def test_quaternion_and_rotvec_roundtrips(T):
    q, t = se3.to_quat_xyz(T)
    assert q[0] >= 0 and abs(np.linalg.norm(q) - 1) < 1e-12
    assert np.allclose(se3.from_quat_xyz(q, t), T, atol=1e-12)
    assert np.allclose(se3.from_xyz_rotvec(se3.to_xyz_rotvec(T)), T, atol=1e-9)


@SETTINGS
@given(rigid(max_angle=1.4))
def test_euler_roundtrip(T):
    R = T[:3, :3]
    assert np.allclose(se3.euler_xyz_to_matrix(se3.matrix_to_euler_xyz(R)), R, atol=1e-9)


def test_batched_equals_looped():
    rng = np.random.default_rng(0)
    xi = rng.normal(size=(5, 7, 6))
    T = se3.exp(xi)
    assert T.shape == (5, 7, 4, 4)
    looped = np.array([[se3.exp(x) for x in row] for row in xi])
    np.testing.assert_allclose(T, looped, atol=1e-14)
    np.testing.assert_allclose(se3.log(T), np.array([[se3.log(t) for t in row] for row in T]), atol=1e-14)
    np.testing.assert_allclose(se3.inverse(T), np.array([[se3.inverse(t) for t in row] for row in T]), atol=1e-14)
    np.testing.assert_allclose(se3.adjoint(T), np.array([[se3.adjoint(t) for t in row] for row in T]), atol=1e-14)
    q = se3.matrix_to_quat(T[..., :3, :3])
    np.testing.assert_allclose(q, np.array([[se3.matrix_to_quat(t[:3, :3]) for t in row] for row in T]), atol=1e-14)


def test_geodesic_angle_and_interpolation():
    R = se3.so3_exp([0, 0, 0.7])
    assert abs(se3.geodesic_angle(R) - 0.7) < 1e-12
    T0 = np.eye(4)
    T1 = se3.make(R, [1.0, 0, 0])
    mid = se3.interpolate(T0, T1, 0.5)
    assert np.allclose(mid[:3, 3], [0.5, 0, 0]) and abs(se3.geodesic_angle(mid) - 0.35) < 1e-12
    assert np.allclose(se3.interpolate(T0, T1, np.array([0.0, 1.0])), np.stack([T0, T1]), atol=1e-12)


def test_project_to_se3_repairs_small_drift():
    T = se3.exp(np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]))
    noisy = T + 1e-4 * np.random.default_rng(1).normal(size=(4, 4)) * np.r_[np.ones(3), 0][:, None]
    P = se3.project_to_se3(noisy)
    assert se3.is_rigid(P, 1e-12) and np.abs(P - T).max() < 1e-3


@pytest.mark.parametrize(
    "bad, err",
    [
        (np.full((4, 4), np.nan), InvalidTransformError),
        (np.where(np.eye(4) == 1, np.inf, 0.0), InvalidTransformError),
        (np.diag([1.0, 1.0, 2.0, 1.0]), InvalidTransformError),  # not orthonormal
        (np.diag([1.0, 1.0, -1.0, 1.0]), InvalidTransformError),  # reflection
        (np.vstack([np.eye(4)[:3], [0, 0, 1, 1]]), InvalidTransformError),  # bad last row
        (np.eye(3), ShapeError),
        (np.eye(4)[None], ShapeError),
        ("not a matrix", ShapeError),
    ],
)
def test_check_rigid_rejects(bad, err):
    with pytest.raises(err) as exc:
        se3.check_rigid(bad, "T_test")
    assert "T_test" in str(exc.value)


def test_check_rigid_tolerance_is_two_sided():
    R = se3.so3_exp([0.3, 0.2, 0.1])
    T = se3.make(R, [0, 0, 0])
    under = T.copy()
    under[:3, 0] *= 1 + 0.4e-5  # column off unit length by less than 1e-5
    se3.check_rigid(under)
    over = T.copy()
    over[:3, 0] *= 1 + 2e-5
    with pytest.raises(InvalidTransformError):
        se3.check_rigid(over)


def test_so3_lives_in_its_own_module_and_se3_keeps_every_name() -> None:
    from skilladapt.geometry import so3

    for name in ("skew", "so3_exp", "so3_exp_one", "so3_log", "so3_log_one", "matrix_to_quat", "quat_to_matrix",
                 "geodesic_angle", "matrix_to_euler_xyz", "euler_xyz_to_matrix", "random_rotation"):
        assert getattr(se3, name) is getattr(so3, name), name
    assert set(se3.__all__) >= {"so3_exp", "pose_distance", "rigidity_residual_one", "RIGID_ATOL"}


def test_pose_distance_is_the_fast_single_pose_path() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        A, B = se3.random_uniform_box(rng, 0.5, 3.0, size=2)
        dp, dth = se3.pose_distance(A, B)
        assert abs(dp - np.linalg.norm(B[:3, 3] - A[:3, 3])) < 1e-12
        assert abs(dth - float(se3.geodesic_angle(A[:3, :3].T @ B[:3, :3]))) < 1e-9


def test_one_min_jerk_profile() -> None:
    from skilladapt.geometry.timing import MIN_JERK_PEAK_ACCEL, MIN_JERK_PEAK_VELOCITY, min_jerk

    tau = np.linspace(0.0, 1.0, 20001)
    s = min_jerk(tau)
    assert s[0] == 0.0 and s[-1] == 1.0 and np.all(np.diff(s) >= 0)
    assert np.array_equal(min_jerk(np.array([-1.0, 2.0])), [0.0, 1.0])  # clipped
    v = np.gradient(s, tau)
    a = np.gradient(v, tau)
    assert abs(v.max() - MIN_JERK_PEAK_VELOCITY) < 1e-6 and abs(np.abs(a).max() - MIN_JERK_PEAK_ACCEL) < 1e-3

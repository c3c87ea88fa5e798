"""Pose-error metrics, including the symmetry-aware error."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import rigid

from skilladapt.geometry import se3
from skilladapt.geometry.correction import corrective_from_grasps
from skilladapt.geometry.metrics import format_summary_table, pose_errors, symmetric_pose_errors

#: this file's hypothesis settings, applied per test (a loaded profile would be global to the run)
SETTINGS = settings(max_examples=80, deadline=None)


def test_per_dof_errors_in_mm_and_degrees():
    true = np.eye(4)
    est = se3.make(se3.so3_exp([0.0, 0.0, np.radians(2.0)]), [0.001, -0.002, 0.0])
    e = pose_errors(est, true)
    np.testing.assert_allclose(e.per_dof[0], [1.0, 2.0, 0.0, 0.0, 0.0, 2.0], atol=1e-9)
    np.testing.assert_allclose(e.translation_mm, [np.sqrt(5.0)])
    np.testing.assert_allclose(e.angle_deg, [2.0])
    s = e.summary()
    assert abs(s["position_mm_mean"] - 1.0) < 1e-9 and abs(s["orientation_deg_mean"] - 2.0 / 3) < 1e-9
    assert "x_mm" in format_summary_table({"rgb": e})


@SETTINGS
@given(rigid(0.1), rigid(0.1), rigid(0.01, 0.1), st.floats(-np.pi, np.pi))
def test_symmetric_error_is_invariant_about_the_declared_axis(S, D, noise, phi):
    axis = np.array([0.0, 0.0, 1.0])
    point = np.array([0.0, 0.0, 0.03])
    C_true = corrective_from_grasps(S, D)
    C_est = C_true @ noise
    # the same deployment grasp turned about the symmetry axis: indistinguishable in images
    R = se3.so3_exp(axis * phi)
    spin = se3.make(R, point - R @ point)
    C_true_spun = corrective_from_grasps(S, D @ spin)
    a = symmetric_pose_errors(C_est, C_true, D, axis, point)
    b = symmetric_pose_errors(C_est, C_true_spun, D @ spin, axis, point)
    np.testing.assert_allclose(a.angle_deg, b.angle_deg, atol=1e-6)
    np.testing.assert_allclose(a.translation_mm, b.translation_mm, atol=1e-6)
    # factoring out never makes the error larger than the raw error
    assert a.angle_deg[0] <= pose_errors(C_est, C_true).angle_deg[0] + 1e-9


@SETTINGS
@given(rigid(0.1), rigid(0.1), rigid(0.01, 0.1))
def test_symmetric_error_equals_plain_error_without_symmetry(S, D, noise):
    C_true = corrective_from_grasps(S, D)
    C_est = C_true @ noise
    a = symmetric_pose_errors(C_est, C_true, D, None)
    b = pose_errors(C_est, C_true)
    np.testing.assert_array_equal(a.per_dof, b.per_dof)


def test_pure_spin_about_the_axis_has_zero_symmetric_error():
    S = se3.make(np.eye(3), [0.0, 0.0, 0.02])
    D = se3.make(se3.so3_exp([0.3, 0.0, 0.0]), [0.01, 0.0, 0.02])
    axis = np.array([1.0, 0.0, 0.0])
    R = se3.so3_exp(axis * 1.1)
    C_est = corrective_from_grasps(S, D @ se3.make(R, [0, 0, 0]))
    C_true = corrective_from_grasps(S, D)
    assert pose_errors(C_est, C_true).angle_deg[0] > 60
    e = symmetric_pose_errors(C_est, C_true, D, axis)
    assert e.angle_deg[0] < 1e-6 and e.translation_mm[0] < 1e-6

"""Registration primitives of the baselines on synthetic point clouds with known motion."""

from __future__ import annotations

import numpy as np
import pytest

from skilladapt import se3
from skilladapt.baselines.registration import (
    Cloud,
    colored_icp,
    depth_to_cloud,
    icp,
    kabsch,
    lift,
    ransac_rigid,
)
from skilladapt.errors import AlignmentError, ShapeError

pytest.importorskip("open3d")

RNG = np.random.default_rng(0)
K = np.array([[300.0, 0, 64], [0, 300.0, 64], [0, 0, 1]])


def _box_surface(n=4000, size=(0.12, 0.04, 0.03)) -> Cloud:
    """Points on the surface of a box (asymmetric sizes so the pose is observable), coloured by face."""
    pts, cols = [], []
    half = np.array(size) / 2
    for axis in range(3):
        for sign in (-1, 1):
            p = RNG.uniform(-half, half, (n // 6, 3))
            p[:, axis] = sign * half[axis]
            pts.append(p)
            c = np.zeros((len(p), 3))
            c[:, axis] = 0.5 + 0.5 * sign
            c += 0.3 * (np.sin(40 * p[:, [(axis + 1) % 3]]) > 0)
            cols.append(np.clip(c, 0, 1))
    P = np.concatenate(pts) + np.array([0.0, 0.0, 0.6])
    return Cloud(P, np.concatenate(cols), np.zeros((len(P), 2), dtype=np.int64))


def _moved(c: Cloud, T: np.ndarray) -> Cloud:
    return Cloud(se3.transform_points(T, c.points), c.colors, c.pixels)


@pytest.mark.parametrize("fn", [icp, colored_icp])
def test_icp_recovers_a_small_motion(fn):
    src = _box_surface()
    centre = src.points.mean(axis=0)
    motion = se3.make(se3.so3_exp([0.03, -0.05, 0.08]), [0.004, -0.003, 0.002])
    # rotate about the object centre, as a grasp change would
    T_true = se3.make(np.eye(3), centre) @ motion @ se3.make(np.eye(3), -centre)
    T, fitness = fn(src, _moved(src, T_true))
    assert fitness > 0.9
    err = se3.inverse(T_true) @ T
    assert np.linalg.norm(err[:3, 3]) < 2e-3 and se3.geodesic_angle(err) < np.radians(1.0)


def test_kabsch_and_ransac_with_outliers():
    P = RNG.normal(size=(60, 3)) * 0.05
    T_true = se3.exp(np.array([0.02, 0.01, -0.03, 0.2, -0.4, 0.3]))
    Q = se3.transform_points(T_true, P)
    np.testing.assert_allclose(kabsch(P, Q), T_true, atol=1e-9)
    Q_bad = Q.copy()
    Q_bad[:15] += RNG.normal(size=(15, 3)) * 0.05
    T, inl = ransac_rigid(P, Q_bad, rng=np.random.default_rng(1))
    assert inl[15:].all() and not inl[:15].any()
    np.testing.assert_allclose(T, T_true, atol=1e-6)
    with pytest.raises(AlignmentError, match="correspondences"):
        ransac_rigid(P[:2], Q[:2], rng=np.random.default_rng(1))
    with pytest.raises(ShapeError):
        kabsch(P, Q[:10])


def test_depth_to_cloud_and_lift_agree_and_skip_missing_depth():
    depth = np.full((128, 128), 0.5, np.float32)
    depth[:10] = 0.0  # no return
    mask = np.zeros((128, 128), bool)
    mask[5:20, 30:40] = True
    cloud = depth_to_cloud(depth, K, mask)
    assert len(cloud) == 10 * 10  # rows 10..19 only
    P, ok = lift(cloud.pixels.astype(float), depth, K)
    assert ok.all()
    np.testing.assert_allclose(P, cloud.points, atol=1e-12)
    with pytest.raises(AlignmentError, match="specular or transparent"):
        icp(depth_to_cloud(np.zeros((8, 8), np.float32), K), cloud)


def test_point_to_plane_icp_is_never_less_fit_than_its_point_to_point_start():
    rng = np.random.default_rng(3)
    n = 3000
    th, z = rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 0.1, n)
    P = np.stack([0.02 * np.cos(th), 0.02 * np.sin(th) + 0.3, z + 0.8], axis=1)  # a cylinder: slides easily
    C = np.full((n, 3), 0.5)
    for k in range(4):
        T = se3.make(se3.so3_exp(rng.normal(0, 0.3, 3)), rng.normal(0, 0.02, 3))
        uv = np.zeros((n, 2), np.int64)
        src, tgt = Cloud(P, C, uv), Cloud(se3.transform_points(T, P), C, uv)
        _, fit_point = icp(src, tgt, point_to_plane=False)
        _, fit_plane = icp(src, tgt, point_to_plane=True)
        assert fit_plane >= fit_point - 1e-12, k


def test_open3d_errors_are_reported_without_colour_codes():
    from skilladapt.baselines.registration import _open3d_message

    raw = "\x1b[1;31m[Open3D Error] (f) ColoredICP.cpp:102: No correspondences found.\n\x1b[0;m"
    assert _open3d_message(RuntimeError(raw)) == "No correspondences found."
    assert _open3d_message(RuntimeError("")) == "RuntimeError"

"""The correspondence baseline recovers a known rigid motion from two synthetic textured RGB-D views.

The data are made here: a randomly textured plate (blobs, bars, lines and printed text on a noisy
ground, like a labelled tool) is ray-cast into a pinhole camera before and after a known rigid motion,
giving exact depth and RGB with a little sensor noise. SIFT matches lifted by depth, RANSAC and SVD must
give the motion back.
"""

from __future__ import annotations

import numpy as np
import pytest

from skilladapt.baselines.registration import WorkingVolume, correspondence_registration
from skilladapt.errors import AlignmentError
from skilladapt.geometry import se3

cv2 = pytest.importorskip("cv2")

H = W = 256
K = np.array([[450.0, 0.0, 128.0], [0.0, 450.0, 128.0], [0.0, 0.0, 1.0]])
PLATE_M = 0.24  # side of the square plate
#: the tolerance the test holds the recovered motion to (measured over the 4 cases: 0.07-0.36 mm, 0.02-0.04 deg)
TOL_MM, TOL_DEG = 1.0, 0.25


def _texture(rng: np.random.Generator, n: int = 512) -> np.ndarray:
    img = (rng.normal(150, 12, (n, n, 3))).clip(0, 255).astype(np.uint8)
    for _ in range(60):
        c = tuple(int(x) for x in rng.integers(0, 256, 3))
        kind = rng.integers(3)
        p = tuple(int(x) for x in rng.integers(0, n, 2))
        if kind == 0:
            cv2.circle(img, p, int(rng.integers(4, 25)), c, -1, cv2.LINE_AA)
        elif kind == 1:
            q = tuple(int(x) for x in np.clip(np.array(p) + rng.integers(-60, 60, 2), 0, n - 1))
            cv2.rectangle(img, p, q, c, -1)
        else:
            q = tuple(int(x) for x in rng.integers(0, n, 2))
            cv2.line(img, p, q, c, int(rng.integers(2, 6)), cv2.LINE_AA)
    for k in range(6):
        cv2.putText(img, f"LOT {k}{k * 7 % 10}", (20, 40 + 80 * k), cv2.FONT_HERSHEY_DUPLEX, 1.4, (20, 20, 20), 3)
    return cv2.GaussianBlur(img, (0, 0), 1.2)  # the camera sees ~2 texels per pixel: no aliasing


def _render(tex: np.ndarray, T_cam_plate: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Ray-cast the plate (z = 0 in its frame, centred, PLATE_M wide) at ``T_cam_plate``: RGB and depth (m)."""
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    d = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)
    n, p0 = T_cam_plate[:3, 2], T_cam_plate[:3, 3]
    t = (n @ p0) / (d @ n)
    X = d * t[..., None]
    local = (X - p0) @ T_cam_plate[:3, :3]  # R^T (X - p0)
    N = tex.shape[0]
    mx = ((local[..., 0] / PLATE_M + 0.5) * N).astype(np.float32)
    my = ((local[..., 1] / PLATE_M + 0.5) * N).astype(np.float32)
    inside = (mx >= 0) & (mx < N - 1) & (my >= 0) & (my < N - 1) & (t > 0)
    rgb = cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0))
    rgb = (rgb + rng.normal(0.0, 2.0, rgb.shape)).clip(0, 255).astype(np.uint8)  # read noise, sigma 2 DN
    depth = np.where(inside, X[..., 2], 0.0).astype(np.float32)
    rgb[~inside] = 0
    return rgb, depth


def _about(centre: np.ndarray, motion: np.ndarray) -> np.ndarray:
    return se3.make(np.eye(3), centre) @ motion @ se3.make(np.eye(3), -centre)


@pytest.mark.parametrize("case", range(4))
def test_correspondence_recovers_a_known_motion(case):
    rng = np.random.default_rng(100 + case)
    tex = _texture(rng)
    # a plate 0.6 m in front of the camera, tilted 20-35 degrees
    tilt = se3.so3_exp(np.array([rng.uniform(0.35, 0.6), rng.uniform(-0.3, 0.3), 0.0]))
    T0 = se3.make(tilt @ se3.so3_exp([0.0, 0.0, rng.uniform(-np.pi, np.pi)]), [0.0, 0.0, 0.6])
    # a grasp-change-sized motion about the plate centre: 5-15 mm, 3-8 degrees
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    shift = rng.normal(size=3)
    shift *= rng.uniform(0.005, 0.015) / np.linalg.norm(shift)
    motion = _about(T0[:3, 3], se3.make(se3.so3_exp(axis * np.radians(rng.uniform(3, 8))), shift))
    rgb0, z0 = _render(tex, T0, rng)
    rgb1, z1 = _render(tex, motion @ T0, rng)
    m0, m1 = z0 > 0, z1 > 0
    T, inliers = correspondence_registration(rgb0, z0, m0, rgb1, z1, m1, K, rng=np.random.default_rng(case))
    err = se3.inverse(motion) @ T
    err_mm, err_deg = 1e3 * np.linalg.norm(err[:3, 3]), np.degrees(se3.geodesic_angle(err))
    assert inliers >= 30, inliers
    assert err_mm < TOL_MM and err_deg < TOL_DEG, (err_mm, err_deg, inliers)
    # the working volume: a box around the plate keeps the answer; a box elsewhere leaves nothing
    volume = WorkingVolume(T0, (0.2, 0.2, 0.2))
    T_v, _ = correspondence_registration(rgb0, z0, m0, rgb1, z1, m1, K, rng=np.random.default_rng(case), volume=volume)
    np.testing.assert_allclose(T_v, T, atol=2e-3)
    away = WorkingVolume(se3.make(np.eye(3), [1.0, 0.0, 0.6]), (0.1, 0.1, 0.1))
    with pytest.raises(AlignmentError):
        correspondence_registration(rgb0, z0, m0, rgb1, z1, m1, K, rng=np.random.default_rng(case), volume=away)


def test_correspondence_fails_typed_on_a_textureless_view():
    rng = np.random.default_rng(7)
    flat = np.full((512, 512, 3), 150, np.uint8)
    T0 = se3.make(se3.so3_exp([0.4, 0.0, 0.0]), [0.0, 0.0, 0.6])
    rgb0, z0 = _render(flat, T0, rng)
    rgb1, z1 = _render(flat, _about(T0[:3, 3], se3.make(np.eye(3), [0.01, 0.0, 0.0])) @ T0, rng)
    with pytest.raises(AlignmentError):
        correspondence_registration(rgb0, z0, z0 > 0, rgb1, z1, z1 > 0, K, rng=np.random.default_rng(0))

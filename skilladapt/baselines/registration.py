"""Registration primitives of the paper's baselines: point clouds from depth, ICP, coloured ICP
(Open3D, as the paper used), and a correspondence method (features matched between two RGB
images, lifted with depth, rigid fit by SVD inside RANSAC — the offline stand-in for the paper's
DINO and AspanFormer rows, whose pretrained weights we cannot download).

Every function returns ``T_cam`` with ``P_target ≈ T_cam · P_source`` for points in the camera
frame. They need the camera intrinsics ``K``; the aligners in :mod:`skilladapt.baselines.aligners`
also need the extrinsics — the calibration the paper gave its baselines and our method does without.

Clean-up as a user of these tools does it before registering: :func:`crop` keeps the points inside a
:class:`WorkingVolume` (a box around where the object is held) and
:func:`remove_statistical_outliers` drops flying pixels and stray depth (Open3D's
``remove_statistical_outlier``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import AlignmentError, InvalidInputError, ShapeError
from skilladapt.geometry import se3
from skilladapt.types import F64


@dataclass(frozen=True)
class Cloud:
    """Points ``(N, 3)`` in the camera frame with colours ``(N, 3)`` in [0, 1] and pixel coords ``(N, 2)`` (u, v)."""

    points: F64
    colors: F64
    pixels: NDArray[np.int64]

    def __len__(self) -> int:
        return len(self.points)


def check_intrinsics(K: NDArray[np.float64]) -> F64:
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3) or not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise InvalidInputError(f"K must be a finite 3x3 intrinsics matrix with positive focal lengths; got {K!r}")
    return K


def depth_to_cloud(
    depth: NDArray[np.float32],
    K: NDArray[np.float64],
    mask: NDArray[np.bool_] | None = None,
    rgb: NDArray[np.uint8] | None = None,
    max_depth_m: float = 5.0,
) -> Cloud:
    """Back-project the valid depth pixels (``0 < d < max_depth_m``, inside ``mask``) to 3D."""
    K = check_intrinsics(K)
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ShapeError(f"depth must be (H, W); got {depth.shape}")
    valid = np.isfinite(depth) & (depth > 0) & (depth < max_depth_m)
    if mask is not None:
        if mask.shape != depth.shape:
            raise ShapeError(f"mask {mask.shape} must match depth {depth.shape}")
        valid &= mask.astype(bool)
    v, u = np.nonzero(valid)
    z = depth[v, u].astype(np.float64)
    x = (u - K[0, 2]) * z / K[0, 0]
    y = (v - K[1, 2]) * z / K[1, 1]
    colors = np.zeros((len(z), 3)) if rgb is None else rgb[v, u].astype(np.float64) / 255.0
    return Cloud(np.stack([x, y, z], axis=1), colors, np.stack([u, v], axis=1).astype(np.int64))


@dataclass(frozen=True)
class WorkingVolume:
    """A box the object is held in: ``T_cam_box`` the pose of its centre and axes in the camera frame,
    ``half_extent_m`` its half-sizes along those axes (metres)."""

    T_cam_box: F64
    half_extent_m: tuple[float, float, float]

    def __post_init__(self) -> None:
        T = se3.check_rigid(np.asarray(self.T_cam_box, dtype=np.float64), "WorkingVolume.T_cam_box")
        h = np.asarray(self.half_extent_m, dtype=np.float64)
        if h.shape != (3,) or not np.isfinite(h).all() or (h <= 0).any():
            raise InvalidInputError(
                f"WorkingVolume.half_extent_m must be three positive metres; got {self.half_extent_m!r}"
            )
        object.__setattr__(self, "T_cam_box", T)
        object.__setattr__(self, "half_extent_m", (float(h[0]), float(h[1]), float(h[2])))

    @classmethod
    def around(cls, T_world_centre: F64, T_world_cam: F64, half_extent_m: tuple[float, float, float]) -> WorkingVolume:
        """The box centred on the world pose ``T_world_centre`` (e.g. the reference EEF pose), seen by a
        camera at ``T_world_cam``."""
        T_wc = se3.check_rigid(np.asarray(T_world_centre, dtype=np.float64), "T_world_centre")
        T_cam = se3.check_rigid(np.asarray(T_world_cam, dtype=np.float64), "T_world_cam")
        return cls(se3.inverse(T_cam) @ T_wc, half_extent_m)

    def contains(self, points_cam: F64) -> NDArray[np.bool_]:
        """Which of the camera-frame points ``(N, 3)`` lie inside the box."""
        P = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
        local = se3.transform_points(se3.inverse(self.T_cam_box), P)
        return np.all(np.abs(local) <= np.asarray(self.half_extent_m), axis=1)


def _subset(cloud: Cloud, keep: NDArray[np.bool_] | NDArray[np.int64]) -> Cloud:
    return Cloud(cloud.points[keep], cloud.colors[keep], cloud.pixels[keep])


def crop(cloud: Cloud, volume: WorkingVolume) -> Cloud:
    """The points of ``cloud`` inside ``volume``."""
    return _subset(cloud, volume.contains(cloud.points))


def remove_statistical_outliers(cloud: Cloud, neighbors: int = 20, std_ratio: float = 2.0) -> Cloud:
    """Open3D's statistical outlier removal: drop points whose mean distance to their ``neighbors``
    nearest neighbours exceeds the cloud's mean of that distance by ``std_ratio`` standard deviations
    (flying pixels at depth edges, stray returns). Clouds with at most ``neighbors`` points are returned as is."""
    if int(neighbors) < 1 or not (np.isfinite(std_ratio) and std_ratio > 0):
        raise InvalidInputError(f"neighbors must be >= 1 and std_ratio > 0; got {neighbors!r}, {std_ratio!r}")
    if len(cloud) <= int(neighbors):
        return cloud
    import open3d as o3d

    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(cloud.points)
    _, idx = pc.remove_statistical_outlier(nb_neighbors=int(neighbors), std_ratio=float(std_ratio))
    return _subset(cloud, np.asarray(idx, dtype=np.int64))


def _to_o3d(cloud: Cloud, voxel_m: float) -> Any:
    import open3d as o3d

    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(cloud.points)
    pc.colors = o3d.utility.Vector3dVector(cloud.colors)
    if voxel_m > 0:
        pc = pc.voxel_down_sample(voxel_m)
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=max(3 * voxel_m, 0.005), max_nn=30))
    return pc


def _need_points(cloud: Cloud, n: int, what: str) -> None:
    if len(cloud) < n:
        raise AlignmentError(
            f"{what} has {len(cloud)} valid 3D points, fewer than the {n} registration needs "
            "(missing depth on a specular or transparent object?)"
        )


def _icp_o3d(src: Any, tgt: Any, init: F64 | None, max_corr_m: float, iterations: int, point_to_plane: bool) -> Any:
    import open3d as o3d

    reg = o3d.pipelines.registration
    est = reg.TransformationEstimationPointToPlane() if point_to_plane else reg.TransformationEstimationPointToPoint()
    return reg.registration_icp(
        src,
        tgt,
        max_corr_m,
        np.eye(4) if init is None else init,
        est,
        reg.ICPConvergenceCriteria(max_iteration=iterations),
    )


def icp(
    source: Cloud,
    target: Cloud,
    *,
    init: F64 | None = None,
    voxel_m: float = 0.003,
    max_corr_m: float = 0.02,
    iterations: int = 60,
    point_to_plane: bool = True,
) -> tuple[F64, float]:
    """Open3D ICP; returns ``(T_cam, fitness)`` with ``target ≈ T_cam · source``.

    With ``point_to_plane``, point-to-plane ICP refines a point-to-point ICP, and the fitter of the
    two is returned: started from the centroid shift alone, point-to-plane ICP slid off the (square)
    peg to a fitness of 0 on 1 of 5 grasps, where point-to-point held on (fitness 0.90)."""
    _need_points(source, 10, "source cloud")
    _need_points(target, 10, "target cloud")
    return _robust_icp(_to_o3d(source, voxel_m), _to_o3d(target, voxel_m), init, max_corr_m, iterations, point_to_plane)


def _robust_icp(
    src: Any, tgt: Any, init: F64 | None, max_corr_m: float, iterations: int, point_to_plane: bool
) -> tuple[F64, float]:
    res = _icp_o3d(src, tgt, init, max_corr_m, iterations, False)
    T, fitness = np.asarray(res.transformation, dtype=np.float64), float(res.fitness)
    if point_to_plane:
        fine = _icp_o3d(src, tgt, T, max_corr_m, iterations, True)
        if float(fine.fitness) >= fitness:
            T, fitness = np.asarray(fine.transformation, dtype=np.float64), float(fine.fitness)
    return T, fitness


def _open3d_message(exc: BaseException) -> str:
    """The text of an Open3D error without its ANSI colour codes and source location."""
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(exc)).strip()
    return text.rsplit(": ", 1)[-1][:200] if text else type(exc).__name__


def colored_icp(
    source: Cloud,
    target: Cloud,
    *,
    init: F64 | None = None,
    voxel_m: float = 0.003,
    max_corr_m: float = 0.02,
    iterations: int = 60,
) -> tuple[F64, float]:
    """Open3D coloured ICP (Park et al. 2017), started from :func:`icp`'s answer (as Open3D's own
    pipeline starts it from a geometric registration: coloured ICP's basin is narrow); returns
    ``(T_cam, fitness)``."""
    import open3d as o3d

    _need_points(source, 10, "source cloud")
    _need_points(target, 10, "target cloud")
    src, tgt = _to_o3d(source, voxel_m), _to_o3d(target, voxel_m)  # downsampled and normals estimated once
    T0, _ = _robust_icp(src, tgt, init, max_corr_m, iterations, True)
    reg = o3d.pipelines.registration
    try:
        res = reg.registration_colored_icp(
            src,
            tgt,
            max_corr_m,
            T0,
            reg.TransformationEstimationForColoredICP(),
            reg.ICPConvergenceCriteria(relative_fitness=1e-7, relative_rmse=1e-7, max_iteration=iterations),
        )
    except RuntimeError as exc:  # Open3D raises when no correspondences are left
        raise AlignmentError(f"coloured ICP failed: {_open3d_message(exc)}") from exc
    return np.asarray(res.transformation, dtype=np.float64), float(res.fitness)


def kabsch(P: F64, Q: F64, weights: F64 | None = None) -> F64:
    """Least-squares rigid ``T`` with ``Q ≈ T · P`` (Arun et al. 1987), points ``(N, 3)``."""
    P = np.asarray(P, dtype=np.float64)
    Q = np.asarray(Q, dtype=np.float64)
    if P.shape != Q.shape or P.ndim != 2 or P.shape[1] != 3 or len(P) < 3:
        raise ShapeError(f"kabsch needs two (N, 3) point sets with N >= 3; got {P.shape} and {Q.shape}")
    w = np.ones(len(P)) if weights is None else np.asarray(weights, dtype=np.float64)
    w = w / w.sum()
    cp, cq = w @ P, w @ Q
    H = (P - cp).T @ ((Q - cq) * w[:, None])
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return se3.make(R, cq - R @ cp)


def ransac_rigid(
    P: F64, Q: F64, *, rng: np.random.Generator, iterations: int = 500, inlier_m: float = 0.004, min_inliers: int = 6
) -> tuple[F64, NDArray[np.bool_]]:
    """Robust ``Q ≈ T · P`` from putative matches: RANSAC over 3-point samples, refit on inliers."""
    n = len(P)
    if n < max(3, min_inliers):
        raise AlignmentError(f"only {n} 3D correspondences; at least {max(3, min_inliers)} are needed")
    best = np.zeros(n, dtype=bool)
    for _ in range(iterations):
        idx = rng.choice(n, 3, replace=False)
        try:
            T = kabsch(P[idx], Q[idx])
        except np.linalg.LinAlgError:
            continue
        resid = np.linalg.norm(se3.transform_points(T, P) - Q, axis=1)
        inl = resid < inlier_m
        if inl.sum() > best.sum():
            best = inl
    if best.sum() < min_inliers:
        raise AlignmentError(f"RANSAC found {int(best.sum())} inliers, fewer than {min_inliers}")
    T = kabsch(P[best], Q[best])
    resid = np.linalg.norm(se3.transform_points(T, P) - Q, axis=1)
    inl = resid < inlier_m
    return kabsch(P[inl], Q[inl]) if inl.sum() >= 3 else T, inl


def match_features(
    rgb_a: NDArray[np.uint8],
    rgb_b: NDArray[np.uint8],
    mask_a: NDArray[np.bool_] | None = None,
    mask_b: NDArray[np.bool_] | None = None,
    ratio: float = 0.8,
) -> tuple[F64, F64]:
    """SIFT matches (Lowe's ratio test, mutual) between two images, inside the masks; ``(N, 2)`` pixels each."""
    import cv2

    sift = cv2.SIFT_create(  # type: ignore[attr-defined]
        nfeatures=2000, contrastThreshold=0.01
    )
    ga = cv2.cvtColor(rgb_a, cv2.COLOR_RGB2GRAY)
    gb = cv2.cvtColor(rgb_b, cv2.COLOR_RGB2GRAY)
    ma = None if mask_a is None else mask_a.astype(np.uint8) * 255
    mb = None if mask_b is None else mask_b.astype(np.uint8) * 255
    ka, da = sift.detectAndCompute(ga, ma)
    kb, db = sift.detectAndCompute(gb, mb)
    if da is None or db is None or len(ka) < 2 or len(kb) < 2:
        return np.zeros((0, 2)), np.zeros((0, 2))
    bf = cv2.BFMatcher(cv2.NORM_L2)
    ab = bf.knnMatch(da, db, k=2)
    ba = {m.queryIdx: m.trainIdx for m in bf.match(db, da)}
    pa, pb = [], []
    for pair in ab:
        if len(pair) < 2:
            continue
        m, n2 = pair
        if m.distance < ratio * n2.distance and ba.get(m.trainIdx) == m.queryIdx:
            pa.append(ka[m.queryIdx].pt)
            pb.append(kb[m.trainIdx].pt)
    return np.array(pa, dtype=np.float64).reshape(-1, 2), np.array(pb, dtype=np.float64).reshape(-1, 2)


def lift(pixels: F64, depth: NDArray[np.float32], K: F64) -> tuple[F64, NDArray[np.bool_]]:
    """3D camera-frame points of sub-pixel positions (nearest depth pixel); second value marks valid depth."""
    K = check_intrinsics(K)
    h, w = depth.shape
    u = np.clip(np.round(pixels[:, 0]).astype(int), 0, w - 1)
    v = np.clip(np.round(pixels[:, 1]).astype(int), 0, h - 1)
    z = depth[v, u].astype(np.float64)
    ok = np.isfinite(z) & (z > 0)
    x = (pixels[:, 0] - K[0, 2]) * z / K[0, 0]
    y = (pixels[:, 1] - K[1, 2]) * z / K[1, 1]
    return np.stack([x, y, z], axis=1), ok


def correspondence_registration(
    rgb_src: NDArray[np.uint8],
    depth_src: NDArray[np.float32],
    mask_src: NDArray[np.bool_] | None,
    rgb_tgt: NDArray[np.uint8],
    depth_tgt: NDArray[np.float32],
    mask_tgt: NDArray[np.bool_] | None,
    K: F64,
    *,
    rng: np.random.Generator,
    inlier_m: float = 0.004,
    volume: WorkingVolume | None = None,
) -> tuple[F64, int]:
    """Features matched source→target, lifted with depth, rigid fit (RANSAC + SVD): ``(T_cam, inliers)``.

    With ``volume``, matches whose 3D point (in either view) lies outside it are dropped first.
    Raises :class:`AlignmentError` when too few matches survive or the fit fails."""
    try:
        pa, pb = match_features(rgb_src, rgb_tgt, mask_src, mask_tgt)
    except Exception as exc:  # cv2.error on malformed images: a failed alignment, typed
        raise AlignmentError(f"feature matching failed: {type(exc).__name__}: {exc}") from exc
    Pa, oka = lift(pa, depth_src, K)
    Pb, okb = lift(pb, depth_tgt, K)
    ok = oka & okb
    if volume is not None:
        ok &= volume.contains(Pa) & volume.contains(Pb)
    try:
        T, inl = ransac_rigid(Pa[ok], Pb[ok], rng=rng, inlier_m=inlier_m)
    except np.linalg.LinAlgError as exc:
        raise AlignmentError(f"the rigid fit of {int(ok.sum())} correspondences failed: {exc}") from exc
    return T, int(inl.sum())

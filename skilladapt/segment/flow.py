"""Masks of moving things over a static background: optical flow, frame differences, background model.

The paper segments with a pretrained flow network (GMFlow) between pairs of frames; no pretrained
weights are available offline. Measured on the synthetic rig (96², random displacements of the
collection ranges, 20 frames, IoU against the true EEF+object mask): DIS optical flow magnitude
thresholded pairwise gives IoU 0.45-0.68 (DIS under-estimates and smears the large displacements
between random poses); per-pixel change votes against 6 partner frames 0.78; a background model
estimated from the vote-masked frames, then subtracted, 0.89. The camera and background are static,
so :func:`dataset_masks` does the latter:

1. for each frame, the pixels that differ from at least half of ``n_partners`` random other frames
   (a background pixel is flagged only by the partners whose moving things cover it);
2. the background = per-pixel median over (up to ``max_background_frames``) frames where stage 1
   says the pixel is static; pixels never seen static keep the stage-1 vote;
3. mask = the pixels that differ from the background; closing, opening, hole filling and a minimum
   component area clean it.

:func:`flow` / :func:`flow_mask` (OpenCV DIS) stay available for pairs with small motion.
RGB frames are compared by the largest channel difference (uint8 levels); depth frames in metres,
where a change of validity (0 = no return) also counts as a change.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import ShapeError

Mask = NDArray[np.bool_]

#: change thresholds: uint8 levels for RGB, metres for depth
RGB_THRESHOLD = 18.0
DEPTH_THRESHOLD_M = 0.01


def to_gray(image: NDArray[np.generic]) -> NDArray[np.uint8]:
    """uint8 grey image for flow: RGB -> luminance; depth (float metres, 0 = missing) -> scaled."""
    a = np.asarray(image)
    if a.ndim == 3 and a.shape[2] == 3:
        return np.asarray(cv2.cvtColor(a.astype(np.uint8), cv2.COLOR_RGB2GRAY), np.uint8)
    if a.ndim == 2 and np.issubdtype(a.dtype, np.floating):
        valid = a > 0
        if not valid.any():
            return np.zeros(a.shape, np.uint8)
        lo, hi = np.percentile(a[valid], [1, 99])
        g = np.clip((a - lo) / max(hi - lo, 1e-6), 0, 1) * 255
        return np.where(valid, g, 0).astype(np.uint8)
    if a.ndim == 2 and a.dtype == np.uint8:
        return a
    raise ShapeError(f"to_gray expects (H, W, 3) RGB, (H, W) uint8 or (H, W) float depth; got {a.shape} {a.dtype}")


_DIS: dict[int, cv2.DISOpticalFlow] = {}


def flow(
    a: NDArray[np.generic], b: NDArray[np.generic], preset: int = cv2.DISOPTICAL_FLOW_PRESET_MEDIUM
) -> NDArray[np.float32]:
    """Dense optical flow (H, W, 2) from image ``a`` to image ``b`` (OpenCV DIS)."""
    ga, gb = to_gray(a), to_gray(b)
    if ga.shape != gb.shape:
        raise ShapeError(f"flow needs two images of one size; got {ga.shape} and {gb.shape}")
    if preset not in _DIS:
        _DIS[preset] = cv2.DISOpticalFlow_create(preset)  # type: ignore[attr-defined]
    return np.asarray(_DIS[preset].calc(ga, gb, None), np.float32)


def flow_mask(a: NDArray[np.generic], b: NDArray[np.generic], *, k_mad: float = 6.0, min_px: float = 0.6) -> Mask:
    """Pixels of ``a`` whose flow to ``b`` exceeds ``max(min_px, median + k·1.4826·MAD)`` (raw)."""
    mag = np.linalg.norm(flow(a, b), axis=-1)
    med = float(np.median(mag))
    mad = float(np.median(np.abs(mag - med)))
    return mag > max(min_px, med + k_mad * 1.4826 * mad)


def changed(a: NDArray[np.generic], b: NDArray[np.generic]) -> Mask:
    """Pixels where two frames of a static scene differ (RGB: largest channel; depth: metres)."""
    a = np.asarray(a)
    b = np.asarray(b)
    if a.shape != b.shape:
        raise ShapeError(f"changed() needs two images of one shape; got {a.shape} and {b.shape}")
    if a.ndim == 3:
        return np.abs(a.astype(np.int16) - b.astype(np.int16)).max(axis=-1) > RGB_THRESHOLD
    af, bf = a.astype(np.float32), b.astype(np.float32)
    va, vb = af > 0, bf > 0
    return (va != vb) | (va & vb & (np.abs(af - bf) > DEPTH_THRESHOLD_M))


def clean_mask(mask: Mask, open_px: int = 1, close_px: int = 2, min_area_frac: float = 0.002) -> Mask:
    """Closing, opening, hole filling and removal of components smaller than ``min_area_frac``."""
    m = np.asarray(mask, np.uint8)
    if close_px > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * close_px + 1, 2 * close_px + 1))
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, k)
    if open_px > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * open_px + 1, 2 * open_px + 1))
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, k)
    H, W = m.shape
    flood = np.pad(m, 1)
    ff = np.zeros((H + 4, W + 4), np.uint8)
    cv2.floodFill(flood, ff, (0, 0), 2)  # what the border reaches is background; the rest are holes
    m = (flood[1:-1, 1:-1] != 2).astype(np.uint8)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    keep = np.zeros(n, bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= min_area_frac * H * W
    return keep[lab]


def moving_mask(image: NDArray[np.generic], partners: Sequence[NDArray[np.generic]], vote: float = 0.5) -> Mask:
    """Raw stage-1 mask: pixels of ``image`` that changed against more than ``vote`` of ``partners``."""
    if len(partners) == 0:
        raise ShapeError("moving_mask needs at least one partner frame")
    votes = np.zeros(np.asarray(image).shape[:2], np.float32)
    for p in partners:
        votes += changed(image, p)
    return votes > vote * len(partners)


def estimate_background(
    images: NDArray[np.generic], moving: Mask, min_static: int = 3
) -> tuple[NDArray[np.float32], Mask]:
    """Per-pixel median of the frames where the pixel is static; (background, known-mask)."""
    imgs = np.asarray(images).astype(np.float32)
    mv = moving[..., None] if imgs.ndim == 4 else moving
    x = np.where(mv, np.nan, imgs)
    static = (~moving).sum(axis=0)
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            bg = np.nanmedian(x, axis=0)
    known = static >= min_static
    return np.nan_to_num(bg).astype(np.float32), known


def dataset_masks(
    images: NDArray[np.generic],
    *,
    n_partners: int = 6,
    max_background_frames: int = 300,
    seed: int = 0,
    clean: bool = True,
) -> Mask:
    """Masks (n, H, W) of what moves in each frame of a static-camera sequence (module docstring)."""
    imgs = np.asarray(images)
    n = imgs.shape[0]
    if n < 3:
        raise ShapeError(f"dataset_masks needs at least 3 frames of the static scene; got {n}")
    rng = np.random.default_rng(seed)
    k = min(n_partners, n - 1)
    sub = rng.choice(n, size=min(n, max_background_frames), replace=False)
    stage1 = np.zeros((len(sub), *imgs.shape[1:3]), bool)
    for row, i in enumerate(sub):
        others = rng.choice(n - 1, size=k, replace=False)
        others = others + (others >= i)
        stage1[row] = moving_mask(imgs[i], [imgs[j] for j in others])
    bg, known = estimate_background(imgs[sub], stage1)
    bg_img = bg.astype(imgs.dtype) if imgs.dtype == np.uint8 else bg
    out = np.zeros((n, *imgs.shape[1:3]), bool)
    stage1_of = {int(i): row for row, i in enumerate(sub)}
    for i in range(n):
        d = changed(imgs[i], np.round(bg_img).astype(imgs.dtype) if imgs.dtype == np.uint8 else bg_img)
        if not known.all():
            if i in stage1_of:
                fallback = stage1[stage1_of[i]]
            else:
                others = rng.choice(n - 1, size=k, replace=False)
                others = others + (others >= i)
                fallback = moving_mask(imgs[i], [imgs[j] for j in others])
            d = np.where(known, d, fallback)
        out[i] = clean_mask(d) if clean else d
    return out


def iou(a: NDArray[np.generic], b: NDArray[np.generic]) -> float:
    """Intersection over union of two boolean masks (1.0 when both are empty)."""
    a = np.asarray(a, bool)
    b = np.asarray(b, bool)
    if a.shape != b.shape:
        raise ShapeError(f"iou needs masks of one shape; got {a.shape} and {b.shape}")
    union = np.logical_or(a, b).sum()
    return 1.0 if union == 0 else float(np.logical_and(a, b).sum() / union)

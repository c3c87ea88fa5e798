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

:func:`flow` / :func:`flow_mask` (OpenCV DIS) stay available for pairs with small motion. They
do not survive sensor noise over a textureless background: on the simulated rig's plain backdrop,
ideal renders 5 mm apart give a flow mask of IoU 0.49 against the moving things, but with even
0.5 DN of read noise DIS's dense refinement spreads the foreground's motion over the backdrop
(its median flow there equals the foreground's) and the mask is empty (measured once on the
hammer at the reference pose; ``python -m skilladapt.sim.segmentation --compare`` shows the
consequence for object masks).

**What counts as a change** (:func:`changed`) is decided against the noise of the two frames
themselves, estimated from them (:func:`noise_profile`): two captures of a static scene by a real
camera are never bit-identical (sensor noise, auto-exposure and white-balance flicker, depth noise
growing with range, flying pixels at depth edges). For a pair of frames:

* RGB: each channel of ``a`` is first scaled by the robust (median) ratio ``b / a`` (exposure and
  white balance drift between captures); the residual's spread is measured per signal level over
  the pixels where the two frames agree (iteratively 3σ-clipped standard deviation, so the
  moving things, a minority of large differences, drop out); a pixel changed when its largest
  channel residual exceeds ``k_sigma`` times that spread at its level (and at least
  ``MIN_RGB_CHANGE_DN``);
* depth (metres, 0 = no return): the same spread as a function of depth, over the pixels valid in
  both; a pixel changed when valid in both and apart by more than ``k_sigma`` spreads at its depth
  (and at least ``MIN_DEPTH_CHANGE_M``), or valid in only one frame (isolated dropouts are
  removed afterwards by the masks' morphological cleaning, :func:`clean_mask`).

``noise_aware=False`` gives the fixed thresholds of a noiseless rig (``RGB_THRESHOLD`` uint8 levels,
``DEPTH_THRESHOLD_M``), kept for comparisons.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import ShapeError

Mask = NDArray[np.bool_]

#: fixed change thresholds of a noiseless rig (``changed(..., noise_aware=False)``): uint8 levels, metres
RGB_THRESHOLD = 18.0
DEPTH_THRESHOLD_M = 0.01
#: a pixel changed when it is this many estimated noise spreads (σ of the pair's difference) apart
K_SIGMA = 4.5
#: floors of the noise-aware thresholds (frames without noise, quantisation): DN, metres
MIN_RGB_CHANGE_DN = 6.0
MIN_DEPTH_CHANGE_M = 0.003
#: the smallest depth jump across a 3x3 neighbourhood taken for a silhouette (where flying pixels
#: and dropouts differ from capture to capture), metres
DEPTH_EDGE_JUMP_M = 0.02
#: differences never taken for noise when estimating it (so a level where moving things are the
#: majority does not read as noisy): DN, and a fraction of the depth (a ToF or stereo camera's
#: depth noise is well under 1 % of the range)
GROSS_RGB_CHANGE_DN = 40.0
GROSS_DEPTH_CHANGE = 0.05
Profile = tuple[NDArray[np.float64], NDArray[np.float64]]  # (levels, σ) for np.interp
_NOISE_STRIDE = 4  # noise is estimated on every 4th row and column (a 16th of the pixels)
_CLIP = 3.0
#: the standard deviation of a unit normal truncated to ±_CLIP
_CLIP_STD = math.sqrt(
    1 - 2 * _CLIP * math.exp(-(_CLIP**2) / 2) / math.sqrt(2 * math.pi) / math.erf(_CLIP / math.sqrt(2))
)


def robust_sigma(x: NDArray[np.floating], iterations: int = 3) -> float:
    """Spread of the core of ``x``: 1.4826·MAD, then the standard deviation of the values within
    ±3σ of the median, corrected for that truncation, repeated. Outliers (a minority of large
    values) do not inflate it; 0.0 for an empty or constant input."""
    v = np.asarray(x, np.float64).ravel()
    if v.size == 0:
        return 0.0
    m = float(np.median(v))
    s = 1.4826 * float(np.median(np.abs(v - m)))
    if s == 0.0:
        s = float(np.std(v[np.abs(v - m) <= np.percentile(np.abs(v - m), 75)]))
    for _ in range(iterations):
        if s == 0.0:
            return 0.0
        core = v[np.abs(v - m) < _CLIP * s]
        if core.size < 8:
            break
        m = float(core.mean())
        s = float(core.std()) / _CLIP_STD
    return s


def noise_profile(
    level: NDArray[np.floating], diff: NDArray[np.floating], edges: NDArray[np.floating], min_count: int = 64
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Spread of ``diff`` as a function of ``level`` (1-D arrays of the same pixels): (levels, σ),
    one point (median level, :func:`robust_sigma`) per bin between consecutive ``edges`` that holds at
    least ``min_count`` pixels, for ``np.interp``; one point from all pixels when no bin does."""
    lv = np.asarray(level, np.float64).ravel()
    d = np.asarray(diff, np.float64).ravel()
    if lv.size == 0:
        return np.zeros(1), np.zeros(1)
    which = np.digitize(lv, np.asarray(edges, np.float64))
    centers, sigmas = [], []
    for k in np.unique(which):
        part = which == k
        if part.sum() >= min_count:
            centers.append(float(np.median(lv[part])))
            sigmas.append(robust_sigma(d[part]))
    if not centers:
        return np.array([float(np.median(lv))]), np.array([robust_sigma(d)])
    return np.asarray(centers), np.asarray(sigmas)


#: level bins of the noise profiles: 32 DN wide for RGB; 10 % of the depth wide for depth (0.1-10 m)
RGB_LEVEL_EDGES = np.arange(0.0, 257.0, 32.0)
DEPTH_LEVEL_EDGES = 0.1 * 1.1 ** np.arange(0, 49)


def _channel_gains(a: NDArray[np.float32], b: NDArray[np.float32]) -> NDArray[np.float32]:
    """Per-channel median of ``b / a`` over well-exposed pixels (1 where there are none)."""
    ok = (a > 16) & (a < 240) & (b > 16) & (b < 240)
    g = np.ones(a.shape[-1], np.float32)
    for c in range(a.shape[-1]):
        k = ok[..., c]
        if k.sum() >= 16:
            g[c] = float(np.median(b[..., c][k] / a[..., c][k]))
    return g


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


def changed(
    a: NDArray[np.generic],
    b: NDArray[np.generic],
    *,
    k_sigma: float = K_SIGMA,
    noise_aware: bool = True,
    noise: tuple[Profile, Profile] | None = None,
) -> Mask:
    """Pixels where two frames of a static scene differ by more than their noise (module docstring).

    RGB (H, W, 3) uint8: largest channel difference after matching the channels' gains, against
    ``k_sigma`` noise spreads at the pixel's level; depth (H, W) metres: difference against ``k_sigma``
    spreads at the pixel's depth, or a change of validity. The noise is estimated from ``a`` and
    ``b``; ``noise`` = ``(frame_noise(a), frame_noise(b))`` when they are already known (they are a
    frame's own, the same against every partner). ``noise_aware=False``: the fixed thresholds
    ``RGB_THRESHOLD`` / ``DEPTH_THRESHOLD_M``."""
    a = np.asarray(a)
    b = np.asarray(b)
    if a.shape != b.shape:
        raise ShapeError(f"changed() needs two images of one shape; got {a.shape} and {b.shape}")
    if a.ndim == 3:
        if not noise_aware:
            return np.abs(a.astype(np.int16) - b.astype(np.int16)).max(axis=-1) > RGB_THRESHOLD
        af, bf = a.astype(np.float32), b.astype(np.float32)
        st = _NOISE_STRIDE
        g = _channel_gains(af[::st, ::st], bf[::st, ::st])
        af *= g
        diff = bf - af
        level = 0.5 * (af + bf)
        ds = diff[::st, ::st]
        agree = np.abs(ds) < GROSS_RGB_CHANGE_DN
        temporal = noise_profile(level[::st, ::st][agree], ds[agree], RGB_LEVEL_EDGES)
        own_a, own_b = noise if noise is not None else (frame_noise(a), frame_noise(b))
        sigma = _pair_sigma(level, temporal, own_a, own_b, 1.0)
        thr = np.maximum(k_sigma * sigma, MIN_RGB_CHANGE_DN)
        return np.asarray((np.abs(diff) > thr).any(axis=-1))
    if a.ndim != 2:
        raise ShapeError(f"changed() expects (H, W, 3) RGB or (H, W) depth images; got {a.shape}")
    af, bf = a.astype(np.float32), b.astype(np.float32)
    va, vb = af > 0, bf > 0
    both = va & vb
    diff = np.abs(af - bf)
    if not noise_aware:
        return np.asarray((va != vb) | (both & (diff > DEPTH_THRESHOLD_M)))
    st = _NOISE_STRIDE
    z = 0.5 * (af + bf)
    sub = both[::st, ::st] & (diff[::st, ::st] < GROSS_DEPTH_CHANGE * z[::st, ::st])
    temporal = noise_profile(z[::st, ::st][sub], (af - bf)[::st, ::st][sub], DEPTH_LEVEL_EDGES)
    own_a, own_b = noise if noise is not None else (frame_noise(a), frame_noise(b))
    sigma = _pair_sigma(z, temporal, own_a, own_b, 0.002)
    thr = np.maximum(k_sigma * sigma, MIN_DEPTH_CHANGE_M)
    # a depth edge in both frames (the same silhouette: the robot's, a static object's) returns
    # flying pixels and dropouts that differ from capture to capture: not a change
    # (a jump of at least DEPTH_EDGE_JUMP_M: a surface slanted to the camera spans more than the
    # noise threshold across 3 pixels, and is no silhouette)
    edge = np.maximum(thr, np.float32(DEPTH_EDGE_JUMP_M))
    unreliable = depth_edges(af, edge) & depth_edges(bf, edge)
    return np.asarray(((va != vb) | (both & (diff > thr))) & ~unreliable)


def frame_noise(image: NDArray[np.generic]) -> Profile:
    """One frame's own noise σ per level (RGB: DN per DN; depth: metres per metre), from the
    differences of horizontally adjacent pixels (σ² of such a difference is twice a pixel's on
    smooth surfaces; edges and texture are clipped off or only inflate it). Subsampled."""
    x = np.asarray(image).astype(np.float32)
    rgb = x.ndim == 3
    st = _NOISE_STRIDE
    lft, rgt = x[::st, 0:-1:st], x[::st, 1::st]
    h = rgt - lft
    lev = 0.5 * (lft + rgt)
    if rgb:
        ok = np.abs(h) < GROSS_RGB_CHANGE_DN
        c, sg = noise_profile(lev[ok], h[ok], RGB_LEVEL_EDGES)
    else:
        ok = (lft > 0) & (rgt > 0) & (np.abs(h) < GROSS_DEPTH_CHANGE * lev)
        c, sg = noise_profile(lev[ok], h[ok], DEPTH_LEVEL_EDGES)
    return c, sg / math.sqrt(2)


def _pair_sigma(
    level: NDArray[np.floating], temporal: Profile, own_a: Profile, own_b: Profile, step: float
) -> NDArray[np.float32]:
    """σ of the difference of two frames at each pixel's level: the smaller of the temporal
    estimate (the pair's difference where it agrees: inflated where moving things dominate a
    level) and the frames' own noise combined (:func:`_neighbour_profile`: inflated by texture).
    Looked up in a table of ``step`` resolution in level."""
    top = float(level.max()) if level.size else 0.0
    grid = np.arange(0.0, top + 2 * step, step)
    t = np.interp(grid, *temporal)
    own = np.hypot(np.interp(grid, *own_a), np.interp(grid, *own_b))
    lut = np.minimum(t, own).astype(np.float32)
    idx = np.clip(level * np.float32(1.0 / step) + np.float32(0.5), 0, len(lut) - 1).astype(np.intp)
    return lut[idx]


def depth_edges(depth: NDArray[np.floating], threshold_m: NDArray[np.floating] | float) -> Mask:
    """Pixels whose 3x3 neighbourhood (valid pixels only, 0 = no return) spans more than
    ``threshold_m`` of depth, or that border a pixel with no return: where a depth camera returns
    flying pixels and dropouts."""
    z = np.asarray(depth, np.float32)
    valid = z > 0
    k = np.ones((3, 3), np.uint8)
    zmax = cv2.dilate(z, k)
    zmin = cv2.erode(np.where(valid, z, np.float32(np.inf)), k)
    span = np.where(np.isfinite(zmin), zmax - zmin, 0.0)
    near_hole = cv2.erode(valid.astype(np.uint8), k) == 0
    return np.asarray((span > threshold_m) | (near_hole & (zmax > 0)))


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
    own = frame_noise(image) if np.asarray(image).ndim in (2, 3) else None
    for p in partners:
        votes += changed(image, p, noise=None if own is None else (own, frame_noise(p)))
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
    own: dict[int, Profile] = {}  # each frame's own noise, estimated once

    def own_of(j: int) -> Profile:
        if j not in own:
            own[j] = frame_noise(imgs[j])
        return own[j]

    def votes(i: int) -> Mask:
        others = rng.choice(n - 1, size=k, replace=False)
        others = others + (others >= i)
        v = sum(changed(imgs[i], imgs[j], noise=(own_of(i), own_of(int(j)))).astype(np.int32) for j in others)
        return np.asarray(v > 0.5 * k)

    stage1 = np.zeros((len(sub), *imgs.shape[1:3]), bool)
    for row, i in enumerate(sub):
        stage1[row] = votes(int(i))
    bg, known = estimate_background(imgs[sub], stage1)
    bg_img = np.round(bg).astype(imgs.dtype) if imgs.dtype == np.uint8 else bg
    bg_noise = frame_noise(bg_img)
    out = np.zeros((n, *imgs.shape[1:3]), bool)
    stage1_of = {int(i): row for row, i in enumerate(sub)}
    for i in range(n):
        d = changed(imgs[i], bg_img, noise=(own_of(i), bg_noise))
        if not known.all():
            fallback = stage1[stage1_of[i]] if i in stage1_of else votes(i)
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

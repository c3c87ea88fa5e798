"""Training-time augmentation of the alignment network's inputs (paper §I-B), batched in torch.

For a batch of crops ``x`` (n, C, s, s) with object masks ``m`` (n, s, s) from the object
segmenter and the EEF's mask at the reference pose ``e`` (s, s):

1. **EEF occlusion at the reference pose**: the object is kept only where ``m & ~e``: what the
   fingers will hide at test time (the EEF sits at the reference pose there) is hidden now. Some
   masks are shifted (the EEF is elsewhere while servoing) and, opt-in, rotated (at a grasp turned
   about the closing axis the fingers cross the object at another angle).
2. **Background replacement**: everything else becomes a random background, so the network ignores
   whatever shows up where the object was occluded during collection. Backgrounds are procedural
   (value noise, gradients, random shapes, colour textures) or crops of the user's photos
   (:func:`load_photo_backgrounds`); with probability ``p_black`` the background is zero, which is
   what the segmented test-time input looks like.
3. **Photometric randomisation** (RGB): brightness, contrast, saturation, hue rotation, Gaussian
   noise, blur.
4. **Depth**: background filled with zeros (no return), far planes or noise; object depth noise and
   dropouts (pixels and blobs set to 0, as specular or transparent surfaces give).

Channel layout follows :class:`skilladapt.learning.modelio.InputSpec`: RGB in [0, 1] first, then depth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from numpy.typing import NDArray
from torch.nn import functional as F  # noqa: N812

from skilladapt.errors import InvalidInputError


@dataclass
class AugmentConfig:
    p_black: float = 0.35
    brightness: float = 0.25
    contrast: float = 0.3
    saturation: float = 0.4
    hue_deg: float = 12.0
    noise_std: float = 0.02
    p_blur: float = 0.25
    depth_noise: float = 0.02  # in normalised depth units
    p_depth_dropout: float = 0.05
    p_occlusion_jitter: float = 0.6  # shift the reference EEF mask ...
    occlusion_shift_frac: float = 0.15  # ... by up to this fraction of the crop
    #: rotate the reference EEF mask about its centroid (before the shift) by up to
    #: ``occlusion_rotate_deg``: at a grasp turned about the closing axis the fingers cross the object
    #: at another angle than in any training image. Opt-in (0: off; see :func:`hash_view`): on the
    #: peg's RGB models (p 0.5, ±90°) it did not pay, alone or in the range cascade (research/README.md)
    p_occlusion_rotate: float = 0.0
    occlusion_rotate_deg: float = 90.0


#: options added after models were trained without them, each with the values that mean "off": an
#: option that is off is left out of the hashes, so those models keep their caches and checkpoints
_OPT_IN_OFF: tuple[dict[str, float], ...] = ({"p_occlusion_rotate": 0.0, "occlusion_rotate_deg": 90.0},)


def hash_view(augment: dict[str, Any]) -> dict[str, Any]:
    """``augment`` (an :class:`AugmentConfig` as a dict) as the caches hash it: an opt-in option that
    is off, with its parameters at their defaults, is dropped (it hashes as before it existed)."""
    out = dict(augment)
    for off in _OPT_IN_OFF:
        if all(out.get(k) == v for k, v in off.items()):
            for k in off:
                out.pop(k, None)
    return out


def procedural_backgrounds(n: int, size: int, seed: int = 0) -> NDArray[np.float32]:
    """``n`` RGB backgrounds (n, 3, size, size) in [0, 1]: value noise, gradients, shapes, textures."""
    rng = np.random.default_rng(seed)
    out = np.zeros((n, 3, size, size), np.float32)
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32) / size
    for i in range(n):
        kind = i % 4
        if kind == 0:  # multi-scale value noise
            img = np.zeros((size, size, 3), np.float32)
            for octave, w in ((4, 0.5), (8, 0.3), (16, 0.2)):
                g = rng.uniform(0, 1, (octave, octave, 3)).astype(np.float32)
                img += w * cv2.resize(g, (size, size), interpolation=cv2.INTER_CUBIC)
        elif kind == 1:  # gradient between two colours
            a, b = rng.uniform(0, 1, 3), rng.uniform(0, 1, 3)
            ang = rng.uniform(0, 2 * np.pi)
            t = np.cos(ang) * xx + np.sin(ang) * yy
            t = (t - t.min()) / max(float(np.ptp(t)), 1e-6)
            img = (a[None, None] * (1 - t[..., None]) + b[None, None] * t[..., None]).astype(np.float32)
        elif kind == 2:  # random shapes on a flat colour
            img = np.ones((size, size, 3), np.float32) * rng.uniform(0, 1, 3).astype(np.float32)
            for _ in range(rng.integers(3, 9)):
                col = tuple(float(c) for c in rng.uniform(0, 1, 3))
                c = tuple(int(v) for v in rng.integers(0, size, 2))
                if rng.random() < 0.5:
                    cv2.circle(img, c, int(rng.integers(2, max(3, size // 3))), col, -1)
                else:
                    d = tuple(int(v) for v in rng.integers(0, size, 2))
                    cv2.rectangle(img, c, d, col, -1)
        else:  # stripes / checker colour texture
            f = rng.uniform(2, 10)
            ang = rng.uniform(0, np.pi)
            s = np.sin(2 * np.pi * f * (np.cos(ang) * xx + np.sin(ang) * yy))
            if rng.random() < 0.5:
                s = s * np.sin(2 * np.pi * f * (-np.sin(ang) * xx + np.cos(ang) * yy))
            a, b = rng.uniform(0, 1, 3), rng.uniform(0, 1, 3)
            t = (s > 0).astype(np.float32)[..., None]
            img = (a * t + b * (1 - t)).astype(np.float32)
        img = img + rng.normal(0, 0.03, img.shape).astype(np.float32)
        out[i] = np.clip(img, 0, 1).transpose(2, 0, 1)
    return out


def load_photo_backgrounds(folder: Path, size: int, per_image: int = 4, seed: int = 0) -> NDArray[np.float32]:
    """Random square crops of the photos in ``folder`` (jpg/png), (n, 3, size, size) in [0, 1]."""
    folder = Path(folder)
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png", ".bmp"))
    if not files:
        raise InvalidInputError(f"no images (jpg/png/bmp) in background folder {folder}")
    rng = np.random.default_rng(seed)
    out = []
    for p in files:
        img = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if img is None:
            continue
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB).astype(np.float32) / 255.0
        H, W = img.shape[:2]
        for _ in range(per_image):
            side = int(rng.integers(max(8, min(H, W) // 4), min(H, W) + 1))
            y0, x0 = int(rng.integers(0, H - side + 1)), int(rng.integers(0, W - side + 1))
            crop = cv2.resize(img[y0 : y0 + side, x0 : x0 + side], (size, size), interpolation=cv2.INTER_AREA)
            out.append(crop.transpose(2, 0, 1))
    if not out:
        raise InvalidInputError(f"none of the images in {folder} could be read")
    return np.stack(out).astype(np.float32)


def _gray(rgb: torch.Tensor) -> torch.Tensor:
    return 0.299 * rgb[:, 0:1] + 0.587 * rgb[:, 1:2] + 0.114 * rgb[:, 2:3]


def photometric(rgb: torch.Tensor, cfg: AugmentConfig, g: torch.Generator) -> torch.Tensor:
    """Brightness, contrast, saturation, hue, noise and blur on (n, 3, s, s) in [0, 1]."""
    n = rgb.shape[0]

    def u(scale: float) -> torch.Tensor:
        return (torch.rand(n, 1, 1, 1, generator=g) * 2 - 1) * scale

    x = rgb * (1 + u(cfg.brightness))
    mean = _gray(x).mean(dim=(2, 3), keepdim=True)
    x = (x - mean) * (1 + u(cfg.contrast)) + mean
    gr = _gray(x)
    x = (x - gr) * (1 + u(cfg.saturation)) + gr
    # hue: rotate the chroma about the grey axis (Rodrigues about (1,1,1)/√3)
    th = u(math.radians(cfg.hue_deg)).view(n, 1, 1)
    k = torch.full((3,), 1 / math.sqrt(3.0))
    K = torch.tensor([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    R = torch.eye(3) + torch.sin(th) * K + (1 - torch.cos(th)) * (K @ K)
    x = torch.einsum("nij,njhw->nihw", R, x)
    x = x + torch.randn(x.shape, generator=g) * cfg.noise_std * torch.rand(n, 1, 1, 1, generator=g)
    blur = (torch.rand(n, generator=g) < cfg.p_blur).view(n, 1, 1, 1)
    if blur.any():
        xb = F.avg_pool2d(F.pad(x, (1, 1, 1, 1), mode="replicate"), 3, stride=1)
        x = torch.where(blur, xb, x)
    return x.clamp(0, 1)


def _shift(mask: torch.Tensor, g: torch.Generator, p: float, max_frac: float) -> torch.Tensor:
    """Shift some masks (n, 1, s, s) by up to ``max_frac`` of the side (at least 2 px).

    While servoing, the fingers occlude the object where the EEF is *now*, not at the reference
    pose; moving the occluder in training keeps the network from relying on where it is."""
    n, s = mask.shape[0], mask.shape[-1]
    k = max(2, round(max_frac * s))
    out = mask.clone()
    for i in torch.nonzero(torch.rand(n, generator=g) < p).flatten().tolist():
        dy, dx = (int(v) for v in torch.randint(-k, k + 1, (2,), generator=g))
        out[i] = torch.roll(mask[i], shifts=(dy, dx), dims=(-2, -1))
    return out


def _rotate(mask: torch.Tensor, g: torch.Generator, p: float, max_deg: float) -> torch.Tensor:
    """Rotate some masks (n, 1, s, s) about their centroids by up to ±``max_deg`` (nearest pixel)."""
    if p <= 0.0:
        return mask  # no draws: the stream (and so the models) stay as without the option
    n, s = mask.shape[0], mask.shape[-1]
    pick = torch.rand(n, generator=g) < p
    ang = (torch.rand(n, generator=g) * 2 - 1) * math.radians(max_deg) * pick.float()
    # affine_grid's normalised coordinates, pixel centres at (2i + 1) / s - 1 (align_corners=False)
    coords = (torch.arange(s, dtype=torch.float32) * 2 + 1) / s - 1
    w = mask[:, 0].float()
    total = w.sum((1, 2)).clamp_min(1e-6)
    cy = (w.sum(2) * coords).sum(1) / total
    cx = (w.sum(1) * coords).sum(1) / total
    c, sn = torch.cos(ang), torch.sin(ang)
    # output pixel q samples the input at A q + b, with A a rotation and b = centre - A centre
    theta = torch.stack(
        [
            torch.stack([c, -sn, cx - (c * cx - sn * cy)], dim=1),
            torch.stack([sn, c, cy - (sn * cx + c * cy)], dim=1),
        ],
        dim=1,
    )
    grid = F.affine_grid(theta, [n, 1, s, s], align_corners=False)
    return F.grid_sample(mask.float(), grid, mode="nearest", padding_mode="zeros", align_corners=False)


def augment_batch(
    x: torch.Tensor,
    obj_mask: torch.Tensor,
    eef_ref_mask: torch.Tensor,
    backgrounds: torch.Tensor | None,
    n_rgb: int,
    cfg: AugmentConfig,
    g: torch.Generator,
) -> torch.Tensor:
    """Augmented batch (n, C, s, s). ``x`` is the unmasked crop (RGB first, then depth),
    ``obj_mask`` (n, s, s) bool/float, ``eef_ref_mask`` (s, s), ``backgrounds`` (m, 3, s, s)."""
    n, C, s, _ = x.shape
    e = eef_ref_mask.float().view(1, 1, s, s).expand(n, 1, s, s)
    e = _rotate(e, g, cfg.p_occlusion_rotate, cfg.occlusion_rotate_deg)
    e = _shift(e, g, cfg.p_occlusion_jitter, cfg.occlusion_shift_frac)
    vis = obj_mask.float().view(n, 1, s, s) * (1 - e)
    parts = []
    if n_rgb:
        rgb = x[:, :n_rgb]
        if backgrounds is not None and len(backgrounds):
            idx = torch.randint(0, backgrounds.shape[0], (n,), generator=g)
            bg = backgrounds[idx]
            if torch.rand(1, generator=g).item() < 0.5:
                bg = bg.flip(-1)
        else:
            bg = torch.zeros_like(rgb)
        black = (torch.rand(n, 1, 1, 1, generator=g) < cfg.p_black).float()
        bg = bg * (1 - black)
        fg = photometric(rgb, cfg, g)
        parts.append(vis * fg + (1 - vis) * bg)
    if n_rgb < C:
        d = x[:, n_rgb:]
        valid = (d != 0).float()
        d = d + torch.randn(d.shape, generator=g) * cfg.depth_noise
        drop = (torch.rand(d.shape, generator=g) < cfg.p_depth_dropout).float()
        blobs = F.max_pool2d((torch.rand(d.shape, generator=g) < cfg.p_depth_dropout / 20).float(), 5, 1, 2)
        keep = valid * (1 - drop) * (1 - blobs)
        mode = torch.randint(0, 3, (n, 1, 1, 1), generator=g)
        plane = (torch.rand(n, 1, 1, 1, generator=g) * 0.5) * (mode == 1).float()
        noise = (torch.rand(d.shape, generator=g) * 0.5) * (mode == 2).float()
        bgd = plane + noise
        parts.append(vis * keep * d + (1 - vis) * bgd)
    return torch.cat(parts, dim=1)


def test_time_input(x: torch.Tensor, obj_mask: torch.Tensor, eef_ref_mask: torch.Tensor | None = None) -> torch.Tensor:
    """Validation input like the servo's: object pixels (minus the reference EEF mask), zero elsewhere."""
    n, _, s, _ = x.shape
    vis = obj_mask.float().view(n, 1, s, s)
    if eef_ref_mask is not None:
        vis = vis * (1 - eef_ref_mask.float().view(1, 1, s, s))
    return x * vis

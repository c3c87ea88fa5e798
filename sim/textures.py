"""Procedural surface textures for the objects and the backdrop: generated in code, deterministic.

Real tools are not flat-coloured: a wooden handle shows grain and a printed brand, a steel shaft
scratches and scuffs, bread is mottled, a glass carries a faint printed mark. Feature matching
(SIFT/ORB, the correspondence baseline) needs that texture, and so does any honest test of a method
that claims to work on real objects. Every image here is a function of its :class:`Finish`, the
part's colour and a seed, made with numpy and OpenCV's drawing functions (no files, no downloads).

Colour cues stay as a real object's would: :func:`object_texture` rescales the pattern so that its
mean colour equals the part's plain colour (per channel, to within the clipping of very bright or
very dark colours), so a red handle stays red on average, only now with something on it.

How MuJoCo maps a 2D texture onto primitives (``texuniform=False``, ``texrepeat=(1, 1)``; checked by
rendering): a box shows the whole image on each face, with image columns (u) along the box's local
x on its ±y and ±z faces and image rows (v) along its z / y; a cylinder wraps the image with u along
its axis and v around its circumference; an ellipsoid or sphere uses a latitude-longitude map. The
image sizes below follow the part's face so that the print is not distorted (:func:`image_size`).

Public names: :class:`Finish` (what a part's surface is), :func:`object_texture` (the image of a
part), :func:`cluttered_backdrop` (a shelves-and-boxes wall), :func:`add_rgb_texture` (an image
into an :class:`mujoco.MjSpec`).
"""

from __future__ import annotations

import functools
import itertools
import zlib
from dataclasses import dataclass
from typing import Literal

import cv2
import mujoco
import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import InvalidInputError, ShapeError

F32 = NDArray[np.float32]
U8 = NDArray[np.uint8]
Kind = Literal["wood", "plastic", "rubber", "metal", "bread", "crust", "glass"]
KINDS: tuple[str, ...] = ("wood", "plastic", "rubber", "metal", "bread", "crust", "glass")

#: texture resolution on the object, pixels per millimetre of surface (the 256² camera sees
#: ~0.6 px/mm, so the print is far finer than the camera resolves; MuJoCo mip-maps it)
PX_PER_MM = 3.0
_MIN_SIDE_PX = 32
_MAX_SIDE_PX = 1024


@dataclass(frozen=True)
class Finish:
    """The surface of one part: a material ``kind``, optional printed ``label`` text, ``seed``.

    ``kind``: ``wood`` (grain, a knot or two), ``plastic`` (moulding speckle, scuffs), ``rubber``
    (stipple), ``metal`` (brushing, scratches, scuffs), ``bread`` (crumb pores), ``crust``
    (mottled bake), ``glass`` (near-uniform: only the label is printed on it, faintly).
    ``label``: text printed along the part (u = the part's long axis); ``None`` prints nothing.
    ``label_rgb``: the ink colour in [0, 1] (default: black on light parts, white on dark ones).
    ``label_mm``: letter height in millimetres (None: 45 % of the part's width).
    ``seed``: varies the pattern between parts of the same kind (the part name is mixed in too).
    """

    kind: Kind
    label: str | None = None
    label_rgb: tuple[float, float, float] | None = None
    label_mm: float | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise InvalidInputError(f"Finish.kind must be one of {KINDS}; got {self.kind!r}")


# --------------------------------------------------------------------------------------------
# building blocks
# --------------------------------------------------------------------------------------------


def _rng(*words: object) -> np.random.Generator:
    return np.random.default_rng([zlib.crc32(str(w).encode()) for w in words])


def _smooth_noise(rng: np.random.Generator, shape: tuple[int, int], cells: tuple[int, int]) -> F32:
    """Zero-mean, unit-std value noise: a random ``cells`` grid upsampled bicubically to ``shape``."""
    h, w = shape
    ch, cw = max(2, cells[0]), max(2, cells[1])
    g = rng.standard_normal((ch, cw)).astype(np.float32)
    n = cv2.resize(g, (w, h), interpolation=cv2.INTER_CUBIC)
    return (n - n.mean()) / (n.std() + 1e-6)


def _fbm(rng: np.random.Generator, shape: tuple[int, int], base: tuple[int, int], octaves: int = 4) -> F32:
    out = np.zeros(shape, np.float32)
    amp = 1.0
    for k in range(octaves):
        out += amp * _smooth_noise(rng, shape, (base[0] * 2**k, base[1] * 2**k))
        amp *= 0.5
    return (out - out.mean()) / (out.std() + 1e-6)


def _scratches(rng: np.random.Generator, shape: tuple[int, int], n: int, max_len_frac: float) -> F32:
    """Thin random line segments (scratches), values in [-1, 1] (light or dark)."""
    h, w = shape
    img = np.zeros(shape, np.float32)
    for _ in range(n):
        x0, y0 = rng.uniform(0, w), rng.uniform(0, h)
        ang = rng.uniform(-0.6, 0.6) + (np.pi / 2 if rng.random() < 0.25 else 0.0)
        length = rng.uniform(0.1, max_len_frac) * w
        x1, y1 = x0 + length * np.cos(ang), y0 + length * np.sin(ang)
        val = float(rng.choice([-1.0, 1.0]))
        cv2.line(img, (int(x0), int(y0)), (int(x1), int(y1)), val, int(rng.integers(1, 3)), cv2.LINE_AA)
    return img


def _blobs(rng: np.random.Generator, shape: tuple[int, int], n: int, r_px: tuple[float, float]) -> F32:
    """Soft elliptical blotches (scuffs, pores), values in [-1, 1]."""
    h, w = shape
    img = np.zeros(shape, np.float32)
    r_px = (min(r_px), max(r_px))
    for _ in range(n):
        c = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
        ax = (max(1, int(rng.uniform(*r_px))), max(1, int(rng.uniform(*r_px) * rng.uniform(0.4, 1.0))))
        cv2.ellipse(img, c, ax, float(rng.uniform(0, 180)), 0, 360, float(rng.choice([-1.0, 1.0])), -1, cv2.LINE_AA)
    return cv2.GaussianBlur(img, (0, 0), 1.0)


def _put_text(canvas: F32, text: str, org: tuple[int, int], scale: float, thick: int) -> None:
    """``cv2.putText`` of value 1.0 onto a float32 (H, W) canvas (OpenCV draws text on uint8 only)."""
    u8 = np.zeros(canvas.shape[:2], np.uint8)
    cv2.putText(u8, text, org, cv2.FONT_HERSHEY_DUPLEX, scale, 255, thick, cv2.LINE_AA)
    np.maximum(canvas, u8.astype(np.float32) / 255.0, out=canvas)


def _barcode(ink: F32, rng: np.random.Generator, x0: int, x1: int, y0: int, y1: int) -> None:
    """Random-width bars (a batch code): distinctive, not periodic."""
    x = x0
    while x < x1:
        bw = int(rng.integers(1, 4))
        if rng.random() < 0.55:
            ink[y0:y1, x : min(x + bw, x1)] = 1.0
        x += bw


def _print_label(
    img: F32,
    text: str,
    rgb: NDArray[np.float64],
    rng: np.random.Generator,
    letter_px: float | None = None,
    centre_u: float | None = None,
) -> None:
    """Print ``text`` with a small logo mark along the middle of the image (in place; float RGB).

    ``letter_px``: letter height in pixels (default 45 % of the image height); ``centre_u``: where the
    text's centre goes along the width, as a fraction (default: a random place in the left half)."""
    h, w = img.shape[:2]
    ink = np.zeros((h, w), np.float32)
    font = cv2.FONT_HERSHEY_DUPLEX
    # letters about 45 % of the short side tall, the line at most 60 % of the long side long
    scale = 1.0
    (tw, th), _ = cv2.getTextSize(text, font, scale, 2)
    want = 0.45 * h if letter_px is None else min(float(letter_px), 0.8 * h)
    scale = min(want / max(th, 1), 0.6 * w / max(tw, 1))
    thick = max(1, round(scale * 2.2))
    (tw, th), base = cv2.getTextSize(text, font, scale, thick)
    x0 = int(rng.uniform(0.2, 0.35) * w) if centre_u is None else int(centre_u * w - tw / 2)
    y0 = int((h + th) / 2)
    _put_text(ink, text, (x0, y0), scale, thick)
    # a logo: a ring with a bar, left of the text (asymmetric, so orientation is visible)
    r = max(2, int(0.6 * th))
    cx = max(r + 2, x0 - int(1.6 * r))
    cy = y0 - th // 2
    cv2.circle(ink, (cx, cy), r, 1.0, max(1, thick), cv2.LINE_AA)
    cv2.line(ink, (cx - r // 2, cy + r // 3), (cx + r, cy - r // 2), 1.0, max(1, thick), cv2.LINE_AA)
    # a thin rule under the text, and a batch code after it where there is room
    cv2.line(ink, (x0, min(h - 2, y0 + base + 1)), (x0 + tw, min(h - 2, y0 + base + 1)), 0.8, 1, cv2.LINE_AA)
    bx0, bx1 = x0 + tw + max(4, th // 2), x0 + tw + max(4, th // 2) + 3 * th
    if bx1 < w - 2:
        _barcode(ink, rng, bx0, bx1, (h - th) // 2, (h + th) // 2)
    a = ink[..., None]
    img[:] = img * (1 - a) + a * rgb.astype(np.float32)


def _match_mean(img: F32, target: NDArray[np.float64], iterations: int = 6) -> F32:
    """Scale each channel so that its mean is ``target`` after clipping to [0, 1]."""
    out = np.clip(img, 0.0, 1.0)
    for _ in range(iterations):
        m = out.reshape(-1, 3).mean(axis=0)
        gain = np.where(m > 1e-4, target / np.maximum(m, 1e-4), 1.0)
        out = np.clip(out * gain.astype(np.float32), 0.0, 1.0)
    # a remaining bias (very bright colours saturate under the gain): shift it out
    m = out.reshape(-1, 3).mean(axis=0)
    return np.clip(out + (target - m).astype(np.float32), 0.0, 1.0)


# --------------------------------------------------------------------------------------------
# the finishes
# --------------------------------------------------------------------------------------------


def image_size(part_type: str, size: tuple[float, ...]) -> tuple[int, int]:
    """(H, W) pixels of a part's texture *as designed* from its MuJoCo half-sizes (metres), at :data:`PX_PER_MM`.

    W runs along the part's long direction: boxes: W spans the local x extent, H the larger of the
    y / z extents; cylinders and capsules: W spans the length, H the circumference; ellipsoids and
    spheres: W the equator, H half of it. :func:`part_texture` turns it into MuJoCo's layout."""
    mm = 1000.0
    if part_type == "box":
        w_mm, h_mm = 2 * size[0] * mm, 2 * max(size[1], size[2]) * mm
    elif part_type in ("cylinder", "capsule"):
        w_mm, h_mm = 2 * size[1] * mm, 2 * np.pi * size[0] * mm
    elif part_type in ("ellipsoid", "sphere"):
        r = max(size) * mm
        w_mm, h_mm = 2 * np.pi * r, np.pi * r
    else:
        raise InvalidInputError(f"no texture layout for geom type {part_type!r}")

    def px(v: float) -> int:
        return int(np.clip(round(v * PX_PER_MM / 8) * 8, _MIN_SIDE_PX, _MAX_SIDE_PX))

    return px(h_mm), px(w_mm)


def part_texture(finish: Finish, part_type: str, size: tuple[float, ...], rgb: tuple[float, ...], key: str = "") -> U8:
    """The texture of a MuJoCo primitive with half-sizes ``size`` (metres), in the layout MuJoCo maps it.

    Designed along the part (:func:`object_texture` at :func:`image_size`), then oriented: a box's
    image is flipped so that the print reads upright on its +y and +z faces when the part's +z points
    down (the side the camera sees at the canonical grasp; the -y face shows it mirrored, as a decal
    seen through would be); a cylinder's is turned a quarter so that the print runs along its axis
    (printed twice, on opposite sides); an ellipsoid's is used as it is (a latitude-longitude map)."""
    shape = image_size(part_type, size)
    letter_px = None if finish.label_mm is None else finish.label_mm * PX_PER_MM
    round_part = part_type in ("cylinder", "capsule")
    # on an ellipsoid the print goes at the longitude the camera faces at the canonical grasp
    label_u = 0.36 if part_type in ("ellipsoid", "sphere") else None
    bands = 2 if round_part else 1
    img = object_texture(finish, rgb, shape, key=key, letter_px=letter_px, label_bands=bands, label_u=label_u)
    if part_type == "box":
        img = img[::-1]
    elif round_part:
        img = np.rot90(img)
    return np.ascontiguousarray(img)


def object_texture(
    finish: Finish,
    rgb: tuple[float, ...],
    shape: tuple[int, int],
    key: str = "",
    letter_px: float | None = None,
    label_bands: int = 1,
    label_u: float | None = None,
) -> U8:
    """The texture image ``(H, W, 3)`` uint8 of a part coloured ``rgb`` (in [0, 1]) with ``finish``.

    ``key`` (e.g. ``"hammer_handle"``) is mixed into the seed so that parts differ; ``letter_px`` the
    label's letter height (pixels; default 45 % of H); ``label_bands`` prints the label once in each of
    that many horizontal bands (2 on a cylinder: on opposite sides), centred at ``label_u`` of the width
    (a fraction; default a random place in the left half). The image's mean colour equals ``rgb`` to
    within ~1/255 except where clipping at 0 or 1 prevents it."""
    target = np.asarray(rgb[:3], dtype=np.float64)
    if target.shape != (3,) or not np.isfinite(target).all() or (target < 0).any() or (target > 1).any():
        raise InvalidInputError(f"rgb must be three values in [0, 1]; got {rgb!r}")
    h, w = int(shape[0]), int(shape[1])
    if h < 8 or w < 8:
        raise ShapeError(f"texture shape must be at least 8x8; got {shape!r}")
    rng = _rng(finish.kind, finish.seed, key)
    lum = _LUMINANCE[finish.kind](rng, (h, w))
    img = (target[None, None, :] * lum[..., None]).astype(np.float32)
    if finish.kind == "wood":  # grain darkens towards a redder brown: a slight hue shift
        img[..., 2] *= 1.0 - 0.15 * np.clip(1.0 - lum, 0, 1)
    if finish.label:
        lum_t = float(target @ [0.299, 0.587, 0.114])
        default_ink = (0.05,) * 3 if lum_t > 0.45 else (0.95,) * 3
        ink = np.asarray(finish.label_rgb if finish.label_rgb is not None else default_ink, dtype=np.float64)
        if finish.kind == "glass":  # a faint print: half-way to the ink
            ink = 0.5 * (ink + target)
        edges = np.linspace(0, h, max(1, int(label_bands)) + 1).astype(int)
        for lo, hi in itertools.pairwise(edges):
            _print_label(img[lo:hi], finish.label, ink, rng, letter_px, label_u)
    out = _match_mean(img, target)
    return (out * 255.0 + 0.5).astype(np.uint8)


def _wood(rng: np.random.Generator, shape: tuple[int, int]) -> F32:
    h, w = shape
    v = np.linspace(0, 1, h, dtype=np.float32)[:, None]
    warp = 0.35 * _fbm(rng, shape, (2, 3), 3)
    rings = np.sin(2 * np.pi * (rng.uniform(3.0, 5.0) * v + 0.25 * warp) * 1.0 + 6.0 * warp)
    fine = _fbm(rng, shape, (max(2, h // 6), 2), 2)  # fine streaks along the grain (along u)
    lum = 1.0 + 0.22 * rings + 0.06 * fine
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    for _ in range(int(rng.integers(1, 3))):  # knots: dark lenses with rings around
        cx, cy = rng.uniform(0.15, 0.85) * w, rng.uniform(0.3, 0.7) * h
        rx, ry = rng.uniform(0.03, 0.06) * w, rng.uniform(0.15, 0.3) * h
        d = np.sqrt(((xx - cx) / rx) ** 2 + ((yy - cy) / ry) ** 2)
        lum -= 0.45 * np.exp(-(d**2)) + 0.1 * np.exp(-((d - 1.6) ** 2) * 3)
    return lum


def _plastic(rng: np.random.Generator, shape: tuple[int, int]) -> F32:
    h, w = shape
    lum = 1.0 + 0.05 * _fbm(rng, shape, (2, 4), 3)
    lum += 0.3 * _blobs(rng, shape, int(8 + w // 40), (4.0 * PX_PER_MM, 0.3 * h))  # scuffs, >= 4 mm
    lum += 0.3 * _scratches(rng, shape, int(4 + w // 48), 0.25)
    return lum


def _rubber(rng: np.random.Generator, shape: tuple[int, int]) -> F32:
    h, w = shape
    stipple = cv2.GaussianBlur(rng.standard_normal(shape).astype(np.float32), (0, 0), 1.5)
    stipple /= stipple.std() + 1e-6
    return 1.0 + 0.12 * stipple + 0.25 * _blobs(rng, shape, int(5 + w // 64), (0.03 * w, 0.35 * h))


def _metal(rng: np.random.Generator, shape: tuple[int, int]) -> F32:
    h, w = shape
    brushed = _fbm(rng, shape, (max(2, h // 3), 2), 2)  # streaks along u
    lum = 1.0 + 0.08 * brushed
    lum += 0.3 * _scratches(rng, shape, int(8 + w // 32), 0.35)
    lum += 0.3 * _blobs(rng, shape, int(6 + w // 48), (4.0 * PX_PER_MM, 0.3 * h))
    return lum


def _bread(rng: np.random.Generator, shape: tuple[int, int]) -> F32:
    h, w = shape
    lum = 1.0 + 0.07 * _fbm(rng, shape, (3, 3), 3)
    pores = _blobs(rng, shape, int(0.006 * h * w) + 20, (1.5, 0.022 * w))
    return lum - 0.22 * np.abs(pores) + 0.05 * pores


def _crust(rng: np.random.Generator, shape: tuple[int, int]) -> F32:
    return 1.0 + 0.2 * _fbm(rng, shape, (2, 6), 4) + 0.15 * _blobs(rng, shape, 12, (2.0, 0.2 * shape[0]))


def _glass(rng: np.random.Generator, shape: tuple[int, int]) -> F32:
    return 1.0 + 0.02 * _fbm(rng, shape, (2, 4), 2)


_LUMINANCE = {
    "wood": _wood,
    "plastic": _plastic,
    "rubber": _rubber,
    "metal": _metal,
    "bread": _bread,
    "crust": _crust,
    "glass": _glass,
}


# --------------------------------------------------------------------------------------------
# the cluttered backdrop
# --------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=8)
def cluttered_backdrop(seed: int, rgb: tuple[float, ...], size_px: int = 2048, span_m: float = 6.0) -> U8:
    """A lab wall seen behind the workspace: shelves with boxes and bins, hanging cables, posters.

    The image covers ``span_m`` metres (the scene's backdrop is 6 m wide); boxes are 6-25 cm wide,
    shelves ~30 cm apart, as in a real lab. Deterministic per ``seed``; ``(size_px, size_px, 3)``
    uint8 (read-only, cached) whose mean colour is ``rgb`` (the plain backdrop's colour, so the
    overall exposure of the scene stays comparable)."""
    if size_px < 64 or span_m <= 0:
        raise ShapeError(f"size_px must be at least 64 and span_m positive; got {size_px}, {span_m}")
    rng = _rng("backdrop", int(seed))
    n = int(size_px)
    ppm = n / float(span_m)  # texture pixels per metre of wall

    def m(x: float) -> int:
        return max(1, int(x * ppm))

    base = np.asarray(rgb[:3], dtype=np.float64)
    img = np.ones((n, n, 3), np.float32) * base.astype(np.float32)
    img *= (1.0 + 0.06 * _fbm(rng, (n, n), (3, 3), 3))[..., None]
    palette = np.array(
        [
            [0.75, 0.6, 0.4],  # cardboard
            [0.2, 0.35, 0.7],  # blue bin
            [0.8, 0.2, 0.15],  # red box
            [0.9, 0.9, 0.85],  # white box
            [0.25, 0.25, 0.28],  # black case
            [0.3, 0.6, 0.3],  # green crate
            [0.95, 0.75, 0.2],  # yellow
        ],
        np.float32,
    )
    y = m(rng.uniform(0.1, 0.3))
    while y < n:
        shelf_gap = m(rng.uniform(0.25, 0.4))
        x = m(rng.uniform(0.0, 0.2))
        while x < n:  # boxes standing on the shelf board at y
            bw, bh = m(rng.uniform(0.06, 0.25)), int(rng.uniform(0.3, 0.85) * shelf_gap)
            col = palette[rng.integers(len(palette))] * rng.uniform(0.8, 1.1)
            cv2.rectangle(img, (x, y - bh), (x + bw, y), col.tolist(), -1)
            cv2.rectangle(img, (x, y - bh), (x + bw, y), (col * 0.6).tolist(), max(1, m(0.004)))
            if rng.random() < 0.6:  # a label on the box
                lw, lh = int(bw * rng.uniform(0.3, 0.7)), int(bh * rng.uniform(0.15, 0.3))
                lx, ly = x + int((bw - lw) * rng.random()), y - bh + int((bh - lh) * rng.uniform(0.2, 0.8))
                cv2.rectangle(img, (lx, ly), (lx + lw, ly + lh), (0.95, 0.95, 0.92), -1)
                for k in range(1, 3):
                    yy = ly + k * lh // 3
                    xe = lx + int(lw * rng.uniform(0.4, 0.9))
                    cv2.line(img, (lx + 2, yy), (xe, yy), (0.1, 0.1, 0.1), 1, cv2.LINE_AA)
            x += bw + m(rng.uniform(0.0, 0.12))
        cv2.rectangle(img, (0, y), (n, y + m(0.02)), (0.5, 0.38, 0.25), -1)  # the shelf board
        y += shelf_gap + m(0.02)
    for _ in range(int(rng.integers(12, 24))):  # cables hanging in curves
        pts = np.cumsum(rng.normal(0, 0.12 * ppm, (7, 2)), axis=0) + rng.uniform(0, n, 2)
        pts[:, 1] = np.sort(pts[:, 1])
        col = (palette[rng.integers(len(palette))] * 0.7).tolist()
        cv2.polylines(
            img, [pts.astype(np.int32).reshape(-1, 1, 2)], False, col, m(rng.uniform(0.006, 0.015)), cv2.LINE_AA
        )
    words = np.zeros((n, n), np.float32)
    for _ in range(int(rng.integers(4, 9))):  # posters and signs
        pw, ph = m(rng.uniform(0.2, 0.35)), m(rng.uniform(0.25, 0.45))
        px, py = int(rng.uniform(0, n - pw)), int(rng.uniform(0, n - ph))
        cv2.rectangle(img, (px, py), (px + pw, py + ph), (0.92, 0.92, 0.9), -1)
        _put_text(
            words, str(rng.choice(["SAFETY", "LAB 3", "NO FOOD", "ESD", "EXIT"])), (px + 4, py + ph // 4), pw / 260, 2
        )
        cv2.circle(img, (px + pw // 2, py + 2 * ph // 3), pw // 4, palette[rng.integers(len(palette))].tolist(), 3)
    a = words[..., None]
    img[:] = img * (1 - a) + a * np.array([0.7, 0.1, 0.1], dtype=np.float32)
    out = (_match_mean(img, base) * 255.0 + 0.5).astype(np.uint8)
    out.setflags(write=False)
    return out


# --------------------------------------------------------------------------------------------
# into a spec
# --------------------------------------------------------------------------------------------


def add_rgb_texture(spec: mujoco.MjSpec, name: str, image: U8) -> str:
    """Add ``image`` ``(H, W, 3)`` uint8 to ``spec`` as a 2D texture called ``name`` (linear colour space,
    so the rendered colour is the image's value times the lighting, like a plain rgba); returns ``name``."""
    img = np.ascontiguousarray(image, dtype=np.uint8)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ShapeError(f"texture image must be (H, W, 3) uint8; got {image.shape}")
    tex = spec.add_texture(
        name=name, type=mujoco.mjtTexture.mjTEXTURE_2D, width=img.shape[1], height=img.shape[0], nchannel=3
    )
    tex.colorspace = mujoco.mjtColorSpace.mjCOLORSPACE_LINEAR
    tex.data = img.tobytes()
    return name


__all__ = [
    "KINDS",
    "PX_PER_MM",
    "Finish",
    "add_rgb_texture",
    "cluttered_backdrop",
    "image_size",
    "object_texture",
    "part_texture",
]

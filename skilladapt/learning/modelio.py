"""Model files: safetensors weights + a JSON manifest, and the input spec every model checks.

A model ``<dir>/<name>`` is two files: ``<name>.safetensors`` (float32 tensors) and ``<name>.json``::

    {"format": "skilladapt-model", "version": 1, "kind": "segmenter" | "align",
     "object": ..., "modality": ..., "input": InputSpec, "arch": {...}, "ranges": ...,
     "training": {...stats...}, "weights": {"file": ..., "sha256": ...}, "extra": {...}}

:func:`load_model` verifies the sha256 and the format (a damaged file raises
:class:`~skilladapt.errors.CorruptStateError`); the weights file the manifest names must lie in the
manifest's directory and both files must be regular files within their size caps
(:mod:`skilladapt.io`: ``../``, an absolute path, a FIFO or a directory raise
:class:`~skilladapt.errors.UnsafeFileError`, never a hang). It then compares what the caller expects (object,
modality, kind, input spec) with the manifest (a mismatch raises
:class:`~skilladapt.errors.InvalidInputError` saying both values).

:class:`InputSpec` says what a network eats: camera resolution, modality, the fixed crop window
(in camera pixels) resized to ``size``², and the depth normalisation. :meth:`InputSpec.prepare`
refuses frames of the wrong size or modality.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from numpy.typing import NDArray
from safetensors import SafetensorError
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from skilladapt.errors import CorruptStateError, InvalidInputError, ShapeError
from skilladapt.io import (
    MAX_JSON_BYTES,
    MAX_MODEL_BYTES,
    atomic_write_bytes,
    atomic_write_json,
    read_bytes,
    read_json,
    resolve_inside,
    sha256_bytes,
)
from skilladapt.protocols import Frame, check_frame, modality_streams

FORMAT_VERSION = 1
F32 = NDArray[np.float32]


@dataclass(frozen=True)
class InputSpec:
    """What a network's input is made of.

    ``resolution``: camera (H, W). ``crop``: square window ``(y0, x0, side)`` in camera pixels (may
    extend past the image: zero padding), or None for the whole frame. ``size``: the side the
    window is resized to. Depth channels are ``(depth_far_m - d) / depth_scale_m`` where valid (near
    things positive) and 0 where the sensor returned nothing or the pixel is masked out.
    """

    modality: str
    resolution: tuple[int, int]
    size: int
    crop: tuple[int, int, int] | None = None
    depth_far_m: float = 1.0
    depth_scale_m: float = 0.25

    @property
    def channels(self) -> int:
        rgb, depth = modality_streams(self.modality)
        return 3 * rgb + 1 * depth

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["resolution"] = list(self.resolution)
        d["crop"] = None if self.crop is None else list(self.crop)
        d["channels"] = self.channels
        return d

    @staticmethod
    def from_json(d: dict[str, Any]) -> InputSpec:
        return InputSpec(
            modality=str(d["modality"]),
            resolution=(int(d["resolution"][0]), int(d["resolution"][1])),
            size=int(d["size"]),
            crop=None if d.get("crop") is None else (int(d["crop"][0]), int(d["crop"][1]), int(d["crop"][2])),
            depth_far_m=float(d.get("depth_far_m", 1.0)),
            depth_scale_m=float(d.get("depth_scale_m", 0.25)),
        )

    # -- geometry ------------------------------------------------------------------------------
    def _affine(self) -> NDArray[np.float64]:
        """2x3 map from camera pixels to network pixels."""
        H, W = self.resolution
        if self.crop is None:
            sy, sx = self.size / H, self.size / W
            return np.array([[sx, 0, 0], [0, sy, 0]], float)
        y0, x0, side = self.crop
        s = self.size / side
        return np.array([[s, 0, -x0 * s], [0, s, -y0 * s]], float)

    def warp(self, image: NDArray[Any], nearest: bool = False) -> NDArray[Any]:
        """Crop + resize one camera-sized image (H, W[, C]) to (size, size[, C])."""
        interp = cv2.INTER_NEAREST if nearest else cv2.INTER_AREA
        A = self._affine()
        if self.crop is None:
            return cv2.resize(image, (self.size, self.size), interpolation=interp)
        if not nearest:  # INTER_AREA is not supported by warpAffine: pre-shrink, then warp linearly
            side = self.crop[2]
            if side > 2 * self.size:
                f = self.size * 2 / side
                small = cv2.resize(image, None, fx=f, fy=f, interpolation=cv2.INTER_AREA)
                A = A.copy()
                A[:, :2] /= f
                return cv2.warpAffine(small, A, (self.size, self.size), flags=cv2.INTER_LINEAR, borderValue=0)
            interp = cv2.INTER_LINEAR
        return cv2.warpAffine(image, A, (self.size, self.size), flags=interp, borderValue=0)

    def unwarp_mask(self, mask_small: NDArray[Any]) -> NDArray[np.bool_]:
        """Network-sized mask back to camera size (outside the window: False)."""
        H, W = self.resolution
        A = cv2.invertAffineTransform(self._affine())
        out = cv2.warpAffine(mask_small.astype(np.float32), A, (W, H), flags=cv2.INTER_LINEAR, borderValue=0)
        return out > 0.5

    # -- frames --------------------------------------------------------------------------------
    def check(self, frame: Frame) -> None:
        check_frame(frame, self.modality, self.resolution, "input frame")

    def channels_of(self, frame: Frame) -> F32:
        """Camera-sized float32 (H, W, C) of the frame (RGB in [0, 1], depth normalised)."""
        self.check(frame)
        rgb, depth = modality_streams(self.modality)
        parts: list[F32] = []
        if rgb:
            parts.append(np.asarray(frame.rgb, np.float32) / 255.0)
        if depth:
            d = np.asarray(frame.depth, np.float32)
            parts.append(
                np.where(d > 0, (self.depth_far_m - d) / self.depth_scale_m, 0.0).astype(np.float32)[..., None]
            )
        return np.concatenate(parts, axis=-1)

    def prepare(self, frame: Frame, mask: NDArray[np.bool_] | None = None) -> F32:
        """(C, size, size) network input; pixels outside ``mask`` (camera-sized) are zeroed."""
        x = self.channels_of(frame)
        if mask is not None:
            m = np.asarray(mask, bool)
            if m.shape != tuple(self.resolution):
                raise ShapeError(f"mask is {m.shape}; expected the camera's {tuple(self.resolution)}")
            x = x * m[..., None]
        return np.ascontiguousarray(self.warp(x).reshape(self.size, self.size, -1).transpose(2, 0, 1))


def _paths(path: Path) -> tuple[Path, Path]:
    path = Path(path)
    stem = path.with_suffix("") if path.suffix in (".json", ".safetensors") else path
    return stem.with_suffix(".safetensors"), stem.with_suffix(".json")


def save_model(path: Path, state: dict[str, torch.Tensor], manifest: dict[str, Any]) -> Path:
    """Write ``<path>.safetensors`` then ``<path>.json`` (atomically); returns the JSON path."""
    wpath, mpath = _paths(path)
    tensors = {k: v.detach().to("cpu", torch.float32).contiguous() for k, v in state.items()}
    data = st_save(tensors)
    atomic_write_bytes(wpath, data)
    m = dict(manifest)
    m.update(
        format="skilladapt-model", version=FORMAT_VERSION, weights={"file": wpath.name, "sha256": sha256_bytes(data)}
    )
    if "input" in m and isinstance(m["input"], InputSpec):
        m["input"] = m["input"].to_json()
    atomic_write_json(mpath, m)
    return mpath


def load_model(
    path: Path,
    *,
    kind: str | None = None,
    object_name: str | None = None,
    modality: str | None = None,
    input_spec: InputSpec | None = None,
) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Load and verify a model; the keyword arguments are what the caller expects it to be."""
    _wpath, mpath = _paths(path)
    m = read_json(mpath, MAX_JSON_BYTES, "model manifest")
    if not isinstance(m, dict) or m.get("format") != "skilladapt-model":
        raise CorruptStateError(f"{mpath} is not a skilladapt model manifest")
    if m.get("version") != FORMAT_VERSION:
        raise CorruptStateError(f"{mpath}: model format version {m.get('version')}, this code reads {FORMAT_VERSION}")
    w = m.get("weights")
    if not isinstance(w, dict) or not isinstance(w.get("sha256"), str):
        raise CorruptStateError(f"{mpath}: manifest lacks the weights entry {{file, sha256}}")
    wfile = resolve_inside(mpath.parent, w.get("file"), MAX_MODEL_BYTES, f"model weights of {mpath.name}")
    data = read_bytes(wfile, MAX_MODEL_BYTES, "model weights")
    if sha256_bytes(data) != w["sha256"]:
        raise CorruptStateError(f"model weights {wfile} are corrupt: sha256 does not match {mpath.name}")
    try:
        state = st_load(data)
    except (SafetensorError, ValueError, RuntimeError) as e:
        raise CorruptStateError(f"model weights {wfile} cannot be read: {e}") from e
    bad = [k for k, v in state.items() if v.dtype != torch.float32]
    if bad:
        raise CorruptStateError(f"model weights {wfile}: tensors {bad[:3]} are not float32")
    try:
        got = InputSpec.from_json(m["input"]) if "input" in m else None
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise CorruptStateError(f"{mpath}: malformed input spec ({type(e).__name__}: {e})") from e
    for key, want in (("kind", kind), ("object", object_name), ("modality", modality)):
        if want is not None and m.get(key) != want:
            raise InvalidInputError(f"model {mpath} is for {key} {m.get(key)!r}, but {want!r} was expected")
    if input_spec is not None and got != input_spec:
        raise InvalidInputError(f"model {mpath} expects input {got}, but {input_spec} was given")
    return state, m

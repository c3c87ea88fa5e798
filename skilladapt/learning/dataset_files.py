"""Checks of the files a dataset directory holds (:mod:`skilladapt.learning.dataset`): size caps, manifest
entries, and the fields, shapes, dtypes and indices of the samples in a chunk or journal file.
Every failure is a :class:`~skilladapt.errors.CorruptStateError` naming the file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from skilladapt.errors import CorruptStateError
from skilladapt.io import parse_npz, read_bytes, sha256_bytes
from skilladapt.protocols import modality_streams as _streams

#: bytes a sample takes besides its images (label, N, T_world_eef, index, timestamp), and the
#: fixed overhead of an .npz file (zip and .npy headers), for the size caps
_SAMPLE_BYTES = 3 * 16 * 8 + 2 * 8
_NPZ_OVERHEAD = 1 << 16


def npz_cap(modality: str, resolution: tuple[int, int], n: int) -> int:
    """The most bytes an .npz of ``n`` samples can take (images + labels + zip and .npy headers)."""
    H, W = resolution
    rgb, depth = _streams(modality)
    return n * (H * W * (3 * rgb + 4 * depth) + _SAMPLE_BYTES) + _NPZ_OVERHEAD


def load_npz(path: Path, expected_sha256: str | None = None, max_bytes: int = 1 << 30) -> dict[str, np.ndarray]:
    """The arrays of a dataset .npz of at most ``max_bytes`` bytes, its sha256 checked when given."""
    data = read_bytes(path, max_bytes, "dataset file")
    if expected_sha256 is not None:
        got = sha256_bytes(data)
        if got != expected_sha256:
            raise CorruptStateError(
                f"dataset file {path} is corrupt: sha256 {got[:12]}… != manifest {str(expected_sha256)[:12]}…"
            )
    return parse_npz(data, f"dataset file {path}")


def check_entry(c: Any, path: Path, what: str) -> dict[str, Any]:
    """A manifest's file entry ``{file, sha256[, count]}`` with the right types (paths are checked on use)."""
    ok = isinstance(c, dict) and isinstance(c.get("file"), str) and isinstance(c.get("sha256"), str)
    if ok and what == "chunk":
        ok = isinstance(c.get("count"), int) and not isinstance(c["count"], bool) and c["count"] >= 1
    if not ok:
        want = "{file: str, count: int >= 1, sha256: str}" if what == "chunk" else "{file: str, sha256: str}"
        raise CorruptStateError(f"{path}: malformed {what} entry {c!r:.200}; expected {want}")
    return dict(c)


def check_samples(
    z: dict[str, np.ndarray], modality: str, resolution: tuple[int, int], n: int, first: int | None, what: str
) -> None:
    """Fields, shapes and dtypes of ``n`` samples (indices ``first ..`` when given) read from ``what``."""
    H, W = resolution
    want: dict[str, tuple[tuple[int, ...], str]] = {
        "label": ((n, 4, 4), "f"),
        "N": ((n, 4, 4), "f"),
        "T_world_eef": ((n, 4, 4), "f"),
        "index": ((n,), "i"),
        "timestamp": ((n,), "f"),
    }
    rgb, depth = _streams(modality)
    if rgb:
        want["rgb"] = ((n, H, W, 3), "u")
    if depth:
        want["depth"] = ((n, H, W), "f")
    for key, (shape, kind) in want.items():
        a = z.get(key)
        if a is None or a.shape != shape or a.dtype.kind != kind:
            got = "missing" if a is None else f"{a.shape} {a.dtype}"
            raise CorruptStateError(f"{what}: field {key!r} is {got}; expected shape {shape} of kind {kind!r}")
    if first is not None and not np.array_equal(z["index"], np.arange(first, first + n)):
        raise CorruptStateError(
            f"{what}: holds samples {z['index'][:3].tolist()}…, expected {first}…{first + n - 1} (a chunk of "
            "another dataset or out of order)"
        )

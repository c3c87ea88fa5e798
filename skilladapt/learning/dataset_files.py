"""Checks of the files a dataset directory holds (:mod:`skilladapt.learning.dataset`): size caps, manifest
entries, and the fields, shapes, dtypes and indices of the samples in a chunk or journal file.
Every failure is a :class:`~skilladapt.errors.CorruptStateError` naming the file.

Chunks and the reference frame are written compressed (:func:`npz_compressed_bytes`: a standard
deflated ``.npz``, as :func:`numpy.savez_compressed` writes, with fixed timestamps so the same
samples make the same bytes); lossless, and :func:`load_npz` reads compressed and uncompressed
files alike, so datasets written before are still read. Measured on a real chunk of the honest rig
(hammer, RGB-D 256², 256 samples, 117.5 MB stored): 54.6 MB at zlib level 1 (2.15x, 4.1 s on the
shared 2-core machine), 50.9 MB at level 6 (2.31x, 14.7 s), hence level 1. The sensor noise bounds
what any lossless coder can do: the RGB's pixel-difference entropy is 4.4 bits per byte, and the
depth (1 mm steps) compresses 4.2x, so ~2.8x is the most to expect from this rig's frames. The unpacked
size of a file is capped by what its samples imply (:func:`npz_cap`), whatever its ratio; a real
chunk's ratio is far under :data:`skilladapt.io.MAX_NPZ_EXPANSION` (64x) either way.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from skilladapt.errors import CorruptStateError
from skilladapt.io import npz_bytes, parse_npz, read_bytes, sha256_bytes
from skilladapt.protocols import modality_streams as _streams

#: bytes a sample takes besides its images (label, N, T_world_eef, index, timestamp), and the
#: fixed overhead of an .npz file (zip and .npy headers), for the size caps
_SAMPLE_BYTES = 3 * 16 * 8 + 2 * 8
_NPZ_OVERHEAD = 1 << 16
#: zlib level of the dataset files (see the module docstring: level 6 gains 7 % for 3.6x the time)
COMPRESS_LEVEL = 1


def npz_compressed_bytes(arrays: dict[str, Any], level: int = COMPRESS_LEVEL) -> bytes:
    """A dataset file's bytes: :func:`skilladapt.io.npz_bytes` deflated at the datasets' zlib level."""
    return npz_bytes(arrays, level)


def npz_cap(modality: str, resolution: tuple[int, int], n: int) -> int:
    """The most bytes an .npz of ``n`` samples can take (images + labels + zip and .npy headers)."""
    H, W = resolution
    rgb, depth = _streams(modality)
    raw = n * (H * W * (3 * rgb + 4 * depth) + _SAMPLE_BYTES)
    return raw + (raw >> 10) + _NPZ_OVERHEAD  # deflate can grow incompressible data by ~0.03 %


def load_npz(path: Path, expected_sha256: str | None = None, max_bytes: int = 1 << 30) -> dict[str, np.ndarray]:
    """The arrays of a dataset .npz (compressed or not) of at most ``max_bytes`` bytes, unpacking to at
    most ``max_bytes`` (:func:`npz_cap` of its samples), its sha256 checked when given."""
    data = read_bytes(path, max_bytes, "dataset file")
    if expected_sha256 is not None:
        got = sha256_bytes(data)
        if got != expected_sha256:
            raise CorruptStateError(
                f"dataset file {path} is corrupt: sha256 {got[:12]}… != manifest {str(expected_sha256)[:12]}…"
            )
    return parse_npz(data, f"dataset file {path}", max_bytes=max_bytes)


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

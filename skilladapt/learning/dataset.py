"""On-disk dataset of self-supervised samples ``(frame, label)`` (paper Algorithm 1, docs/design.md §6).

Layout of a dataset directory::

    manifest.json          version, kind, object, modality, reference pose, ranges, resolution,
                           sample count, chunks [{file, count, sha256}], reference frame {file, sha256}
    reference.npz          the frame at the reference pose (N = identity), captured before sampling
    chunk_00000.npz ...    samples in chunks: rgb (n,H,W,3) uint8 and/or depth (n,H,W) float32,
                           label (n,4,4) = N⁻¹, N (n,4,4), T_world_eef (n,4,4) measured, index (n,), timestamp (n,)
    journal/s_00000123.npz samples completed but not yet in a chunk (one file each)

Chunks and the reference frame are deflated .npz files (lossless; measured ratio and the choice of
level: :mod:`skilladapt.learning.dataset_files`); journal files are stored uncompressed (one sample,
soon folded). Files written uncompressed by earlier versions are read as they are.

Every file is written atomically (temporary file + rename), so an interruption loses at most the
sample in flight: each captured sample goes to the journal at once; every ``chunk_size`` samples the
journal is folded into a chunk, the manifest (with the chunk's sha256) is replaced, and only then
are the journal files removed. :meth:`DatasetWriter.open` picks up a partial dataset where it
stopped (chunks + journal), whatever step of :meth:`DatasetWriter.flush` was interrupted: journal
files the manifest already counts are removed, a chunk file the manifest does not name yet is
removed (its samples are still in the journal) and so are the ``.*.tmp`` files of interrupted writes;
a full journal is folded at once, so the chunks come out as an uninterrupted run makes them.

Readers trust nothing in the manifest: its ``count`` must equal the sum of its chunks' counts;
every file it names must be a plain relative path inside the dataset directory (no ``..``, no
absolute path, no symlink out), a regular file (a FIFO or a directory is refused, never waited on)
and no larger than the samples it holds imply (:func:`chunk_cap`); each chunk's sha256, fields,
shapes, dtypes and sample indices are checked when it is loaded. Every failure is a
:class:`~skilladapt.errors.CorruptStateError` (:class:`~skilladapt.errors.UnsafeFileError` for the
path rules) naming the file. Chunks are written deterministically (fixed zip timestamps): the same
samples make the same bytes.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import CorruptStateError, InvalidInputError, SkillAdaptError, UnsafeFileError
from skilladapt.geometry import se3
from skilladapt.io import (
    MAX_JSON_BYTES,
    atomic_write_bytes,
    atomic_write_json,
    clean_temporary_files,
    npz_bytes,
    read_json,
    resolve_inside,
    sha256_bytes,
    sha256_file,
)
from skilladapt.learning.dataset_files import check_entry as _check_entry
from skilladapt.learning.dataset_files import check_samples, npz_cap, npz_compressed_bytes
from skilladapt.learning.dataset_files import load_npz as _load_npz
from skilladapt.learning.ranges import Ranges as Ranges  # re-exported: callers import it from here
from skilladapt.protocols import MODALITIES as MODALITIES  # re-exported
from skilladapt.protocols import Frame, check_frame, modality_streams
from skilladapt.types import F64

FORMAT_VERSION = 1
MANIFEST = "manifest.json"
JOURNAL = "journal"
_JOURNAL_NAME = re.compile(r"s_(\d{8,})\.npz")
_CHUNK_NAME = re.compile(r"chunk_\d{5,}\.npz")
KINDS = ("object", "eef")


@dataclass
class Samples:
    """Arrays of a whole dataset (or a chunk) in memory."""

    rgb: NDArray[np.uint8] | None
    depth: NDArray[np.float32] | None
    label: F64  # (n, 4, 4) = N⁻¹
    N: F64  # (n, 4, 4)
    T_world_eef: F64  # (n, 4, 4) measured
    index: NDArray[np.int64]
    timestamp: F64

    def __len__(self) -> int:
        return int(self.label.shape[0])

    def frame(self, i: int) -> Frame:
        return Frame(
            rgb=None if self.rgb is None else self.rgb[i],
            depth=None if self.depth is None else self.depth[i],
            timestamp=float(self.timestamp[i]),
        )


_FIELDS = ("label", "N", "T_world_eef", "index", "timestamp")


@dataclass
class Manifest:
    kind: str
    object: str
    modality: str
    resolution: tuple[int, int]
    R_world_eef: F64
    ranges: Ranges
    fine_ranges: Ranges | None
    seed: int
    chunk_size: int
    target_count: int
    count: int = 0
    chunks: list[dict[str, Any]] = field(default_factory=list)
    reference: dict[str, Any] | None = None
    complete: bool = False
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "format": "skilladapt-dataset",
            "version": FORMAT_VERSION,
            "kind": self.kind,
            "object": self.object,
            "modality": self.modality,
            "resolution": list(self.resolution),
            "R_world_eef": np.asarray(self.R_world_eef).tolist(),
            "ranges": self.ranges.to_json(),
            "fine_ranges": None if self.fine_ranges is None else self.fine_ranges.to_json(),
            "seed": self.seed,
            "chunk_size": self.chunk_size,
            "target_count": self.target_count,
            "count": self.count,
            "chunks": self.chunks,
            "reference": self.reference,
            "complete": self.complete,
            "extra": self.extra,
        }

    @staticmethod
    def from_json(d: dict[str, Any], path: Path) -> Manifest:
        try:
            if d.get("format") != "skilladapt-dataset":
                raise CorruptStateError(f"{path} is not a skilladapt dataset manifest")
            if int(d["version"]) != FORMAT_VERSION:
                raise CorruptStateError(
                    f"{path}: dataset format version {d['version']}, this code reads {FORMAT_VERSION}"
                )
            R = se3.check_rigid(np.array(d["R_world_eef"], float), "R_world_eef")
            m = Manifest(
                kind=str(d["kind"]),
                object=str(d["object"]),
                modality=str(d["modality"]),
                resolution=(int(d["resolution"][0]), int(d["resolution"][1])),
                R_world_eef=R,
                ranges=Ranges.from_json(d["ranges"]),
                fine_ranges=None if d.get("fine_ranges") is None else Ranges.from_json(d["fine_ranges"]),
                seed=int(d["seed"]),
                chunk_size=int(d["chunk_size"]),
                target_count=int(d["target_count"]),
                count=int(d["count"]),
                chunks=list(d["chunks"]),
                reference=d.get("reference"),
                complete=bool(d["complete"]),
                extra=dict(d.get("extra", {})),
            )
            modality_streams(m.modality)
            if m.kind not in KINDS or min(m.resolution) < 1 or m.chunk_size < 1 or m.count < 0:
                raise ValueError("kind, resolution, chunk_size or count out of range")
            m.chunks = [_check_entry(c, path, "chunk") for c in m.chunks]
            if m.reference is not None:
                m.reference = _check_entry(m.reference, path, "reference")
            total = sum(int(c["count"]) for c in m.chunks)
            if total != m.count:
                raise CorruptStateError(f"{path}: count is {m.count} but the chunks hold {total} samples")
            return m
        except CorruptStateError:
            raise
        except (KeyError, TypeError, ValueError, IndexError, AttributeError, SkillAdaptError) as e:
            raise CorruptStateError(f"{path}: malformed dataset manifest ({type(e).__name__}: {e})") from e


def chunk_cap(manifest: Manifest, n: int) -> int:
    """The most bytes an .npz of ``n`` samples of this dataset can take (images + labels + headers)."""
    return npz_cap(manifest.modality, manifest.resolution, n)


def _check_samples(z: dict[str, np.ndarray], m: Manifest, n: int, first: int | None, what: str) -> None:
    check_samples(z, m.modality, m.resolution, n, first, what)


def _read_manifest(root: Path) -> Manifest:
    path = root / MANIFEST
    if not path.exists() and not path.is_symlink():
        raise CorruptStateError(f"{root} has no {MANIFEST}; not a dataset (or never started)")
    d = read_json(path, MAX_JSON_BYTES, "dataset manifest")
    if not isinstance(d, dict):
        raise CorruptStateError(f"{path} is not a skilladapt dataset manifest (not a JSON object)")
    return Manifest.from_json(d, path)


def _chunk_path(root: Path, m: Manifest, c: dict[str, Any]) -> Path:
    return resolve_inside(root, c["file"], chunk_cap(m, int(c.get("count", 1))), "dataset chunk")


class DatasetWriter:
    """Appends samples with a journal; see the module docstring. Use :meth:`create` or :meth:`open`."""

    def __init__(self, root: Path, manifest: Manifest) -> None:
        self.root = Path(root)
        self.manifest = manifest
        self.journal_dir = self.root / JOURNAL
        if self.journal_dir.is_symlink() or (self.journal_dir.exists() and not self.journal_dir.is_dir()):
            raise UnsafeFileError(
                f"{self.journal_dir} is a symlink or not a directory; expected a directory inside {root}"
            )
        self.journal_dir.mkdir(parents=True, exist_ok=True)
        self._recover()
        self._journal: list[Path] = []
        self._journal_indices: list[int] = []
        # verify journal files; an unreadable one cannot be a completed sample (renames are atomic),
        # so it is reported rather than silently dropped
        cap = chunk_cap(manifest, 1)
        for p in sorted(self.journal_dir.glob("s_*.npz")):
            match = _JOURNAL_NAME.fullmatch(p.name)
            if match is None:
                raise CorruptStateError(f"{p}: not a journal file name (s_<8 digits>.npz)")
            z = _load_npz(resolve_inside(self.root, f"{JOURNAL}/{p.name}", cap, "journal file"), max_bytes=cap)
            _check_samples(z, manifest, 1, int(match.group(1)), f"journal file {p}")
            self._journal.append(p)
            self._journal_indices.append(int(match.group(1)))
        expected = list(range(manifest.count, manifest.count + len(self._journal)))
        if self._journal_indices != expected:
            raise CorruptStateError(
                f"{self.journal_dir}: journal holds samples {self._journal_indices[:5]}…, expected {expected[:5]}…"
            )

    def _recover(self) -> None:
        """Undo what an interrupted write left: ``.*.tmp`` files, a chunk the manifest does not name
        yet (its samples are still in the journal), journal files the manifest already counts."""
        clean_temporary_files(self.root)
        clean_temporary_files(self.journal_dir)
        named = {c["file"] for c in self.manifest.chunks}
        for p in self.root.glob("chunk_*.npz"):
            if _CHUNK_NAME.fullmatch(p.name) and p.name not in named and p.is_file() and not p.is_symlink():
                p.unlink()
        for p in self.journal_dir.glob("s_*.npz"):
            match = _JOURNAL_NAME.fullmatch(p.name)
            if match is not None and int(match.group(1)) < self.manifest.count:
                p.unlink()  # folded into a chunk the manifest names; its removal was interrupted

    # -- construction ------------------------------------------------------------------------
    @staticmethod
    def create(
        root: Path,
        *,
        kind: str,
        object_name: str,
        modality: str,
        resolution: tuple[int, int],
        R_world_eef: F64,
        ranges: Ranges,
        fine_ranges: Ranges | None,
        seed: int,
        target_count: int,
        chunk_size: int = 256,
        extra: dict[str, Any] | None = None,
    ) -> DatasetWriter:
        root = Path(root)
        if (root / MANIFEST).exists():
            raise InvalidInputError(f"{root} already holds a dataset; open it to resume or choose another directory")
        if kind not in KINDS:
            raise InvalidInputError(f"kind must be one of {KINDS}; got {kind!r}")
        modality_streams(modality)
        if target_count < 1 or chunk_size < 1:
            raise InvalidInputError(f"target_count and chunk_size must be >= 1; got {target_count}, {chunk_size}")
        m = Manifest(
            kind=kind,
            object=object_name,
            modality=modality,
            resolution=(int(resolution[0]), int(resolution[1])),
            R_world_eef=se3.check_rigid(R_world_eef, "R_world_eef"),
            ranges=ranges,
            fine_ranges=fine_ranges,
            seed=int(seed),
            chunk_size=int(chunk_size),
            target_count=int(target_count),
            extra=dict(extra or {}),
        )
        root.mkdir(parents=True, exist_ok=True)
        atomic_write_json(root / MANIFEST, m.to_json())
        return DatasetWriter(root, m)

    @staticmethod
    def open(root: Path) -> DatasetWriter:
        """Reopen a partial dataset to resume; verifies the chunks already written."""
        root = Path(root)
        m = _read_manifest(root)
        for c in m.chunks:
            p = _chunk_path(root, m, c)
            if sha256_file(p) != c["sha256"]:
                raise CorruptStateError(f"dataset chunk {p} is corrupt (sha256 mismatch)")
        w = DatasetWriter(root, m)
        if len(w._journal) >= m.chunk_size:
            w.flush()  # the fold an interruption stopped: the chunks come out as they would have
        return w

    # -- state -------------------------------------------------------------------------------
    @property
    def count(self) -> int:
        """Samples stored durably (chunks + journal)."""
        return self.manifest.count + len(self._journal)

    @property
    def has_reference(self) -> bool:
        return self.manifest.reference is not None

    # -- writing -----------------------------------------------------------------------------
    def _frame_arrays(self, frame: Frame, prefix: str = "") -> dict[str, np.ndarray]:
        check_frame(frame, self.manifest.modality, self.manifest.resolution, "captured frame")
        want_rgb, want_depth = modality_streams(self.manifest.modality)
        out: dict[str, np.ndarray] = {}
        if want_rgb:
            out[prefix + "rgb"] = np.asarray(frame.rgb, np.uint8)[None]
        if want_depth:
            out[prefix + "depth"] = np.asarray(frame.depth, np.float32)[None]
        return out

    def set_reference(self, frame: Frame, T_world_eef: F64) -> None:
        arrays = self._frame_arrays(frame)
        arrays["T_world_eef"] = np.asarray(T_world_eef, float)[None]
        data = npz_compressed_bytes(arrays)
        atomic_write_bytes(self.root / "reference.npz", data)
        doc = self.manifest.to_json()
        doc["reference"] = {"file": "reference.npz", "sha256": sha256_bytes(data)}
        atomic_write_json(self.root / MANIFEST, doc)
        self.manifest.reference = doc["reference"]

    def append(self, frame: Frame, N: F64, T_world_eef: F64) -> None:
        """Store one sample durably (journal), folding the journal into a chunk when it is full."""
        N = se3.check_rigid(N, "N")
        arrays = self._frame_arrays(frame)
        i = self.count
        arrays.update(
            label=se3.inverse(N)[None],
            N=N[None],
            T_world_eef=np.asarray(T_world_eef, float)[None],
            index=np.array([i], np.int64),
            timestamp=np.array([frame.timestamp], float),
        )
        p = self.journal_dir / f"s_{i:08d}.npz"
        atomic_write_bytes(p, npz_bytes(arrays))
        self._journal.append(p)
        self._journal_indices.append(i)
        if len(self._journal) >= self.manifest.chunk_size:
            self.flush()

    def flush(self) -> None:
        """Fold the journal into a new chunk (no-op when the journal is empty)."""
        if not self._journal:
            return
        cap = chunk_cap(self.manifest, 1)
        parts = [_load_npz(p, max_bytes=cap) for p in self._journal]
        arrays = {k: np.concatenate([p[k] for p in parts], axis=0) for k in parts[0]}
        name = f"chunk_{len(self.manifest.chunks):05d}.npz"
        data = npz_compressed_bytes(arrays)
        atomic_write_bytes(self.root / name, data)  # not named by the manifest yet: removed on reopen
        entry = {"file": name, "count": len(parts), "sha256": sha256_bytes(data)}
        doc = self.manifest.to_json()
        doc["chunks"], doc["count"] = [*self.manifest.chunks, entry], self.manifest.count + len(parts)
        atomic_write_json(self.root / MANIFEST, doc)  # the commit point
        self.manifest.chunks.append(entry)
        self.manifest.count += len(parts)
        folded, self._journal, self._journal_indices = self._journal, [], []
        for p in folded:  # only now: an interruption here leaves files the next open removes
            p.unlink(missing_ok=True)

    def finalize(self) -> Dataset:
        self.flush()
        doc = self.manifest.to_json()
        doc["complete"] = self.manifest.count >= self.manifest.target_count
        atomic_write_json(self.root / MANIFEST, doc)
        self.manifest.complete = doc["complete"]
        return Dataset.open(self.root)


class Dataset:
    """Read access to a dataset directory; every chunk's checksum is verified when it is loaded."""

    def __init__(self, root: Path, manifest: Manifest) -> None:
        self.root = Path(root)
        self.manifest = manifest

    @staticmethod
    def open(root: Path, *, require_complete: bool = False, verify: bool = True) -> Dataset:
        root = Path(root)
        m = _read_manifest(root)
        if require_complete and not m.complete:
            raise CorruptStateError(
                f"dataset {root} is incomplete ({m.count}/{m.target_count} samples); resume the collection first"
            )
        ds = Dataset(root, m)
        if verify:
            for c in m.chunks:
                ds._verify(c)
        return ds

    def _verify(self, c: dict[str, Any]) -> None:
        p = _chunk_path(self.root, self.manifest, c)
        got = sha256_file(p)
        if got != c["sha256"]:
            raise CorruptStateError(f"dataset chunk {p} is corrupt: sha256 {got[:12]}… != manifest {c['sha256'][:12]}…")

    def __len__(self) -> int:
        return self.manifest.count

    @property
    def modality(self) -> str:
        return self.manifest.modality

    @property
    def R_world_eef(self) -> F64:
        return self.manifest.R_world_eef.copy()

    def reference_frame(self) -> Frame:
        ref = self.manifest.reference
        if ref is None:
            raise CorruptStateError(f"dataset {self.root} has no reference frame")
        cap = chunk_cap(self.manifest, 1)
        p = resolve_inside(self.root, ref["file"], cap, "dataset reference frame")
        z = _load_npz(p, ref["sha256"], cap)
        rgb, depth = modality_streams(self.manifest.modality)
        H, W = self.manifest.resolution
        for key, shape, on in (("rgb", (1, H, W, 3), rgb), ("depth", (1, H, W), depth)):
            if on and (key not in z or z[key].shape != shape):
                got = z[key].shape if key in z else "missing"
                raise CorruptStateError(f"reference frame {p}: {key} is {got}; expected {shape}")
        return Frame(rgb=z["rgb"][0] if rgb else None, depth=z["depth"][0] if depth else None)

    def iter_chunks(self) -> Iterator[Samples]:
        first = 0
        for c in self.manifest.chunks:
            n = int(c["count"])
            p = _chunk_path(self.root, self.manifest, c)
            z = _load_npz(p, c["sha256"], chunk_cap(self.manifest, n))
            _check_samples(z, self.manifest, n, first, f"dataset chunk {p}")
            first += n
            yield Samples(
                rgb=z.get("rgb"),
                depth=z.get("depth"),
                **{k: z[k] for k in _FIELDS},
            )

    def load(self) -> Samples:
        """All samples in memory (checksums verified)."""
        chunks = list(self.iter_chunks())
        if not chunks:
            raise CorruptStateError(f"dataset {self.root} holds no samples")

        def cat(name: str) -> Any:
            vals = [getattr(c, name) for c in chunks]
            return None if vals[0] is None else np.concatenate(vals, axis=0)

        return Samples(**{k: cat(k) for k in ("rgb", "depth", *_FIELDS)})

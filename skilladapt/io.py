"""Small file helpers shared by every artifact writer and reader: atomic writes, checksums, and
safe reads of files named by a manifest.

Reading is never allowed to leave the directory a manifest describes, nor to block or exhaust
memory: :func:`resolve_inside` refuses absolute paths, ``..`` components and symlinks leading out
of the root; :func:`read_bytes` opens without blocking (``O_NONBLOCK``: a FIFO cannot hang it),
accepts regular files only and refuses files above a size cap. Every refusal is an
:class:`~skilladapt.errors.UnsafeFileError` (a :class:`~skilladapt.errors.CorruptStateError`).

Size caps (bytes) of the files the SDK reads; a reader may pass a tighter one:

* :data:`MAX_JSON_BYTES` (64 MiB): manifests, bundles, checkpoint metadata, confidence files;
* :data:`MAX_MODEL_BYTES` (2 GiB): model weights and training checkpoints (the presets' are < 10 MB);
* :data:`MAX_ARRAY_BYTES` (4 GiB): a dataset chunk, a recorded skill, a mask (a dataset reader
  also checks a chunk against the size its manifest implies).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import stat
import struct
import tempfile
import zipfile
import zlib
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

from skilladapt.errors import CorruptStateError, UnsafeFileError

MAX_JSON_BYTES = 64 << 20
MAX_MODEL_BYTES = 2 << 30
MAX_ARRAY_BYTES = 4 << 30
#: how much larger than its archive a compressed .npz may unpack (images and poses compress < 10x)
MAX_NPZ_EXPANSION = 64
TMP_SUFFIX = ".tmp"
_ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)
#: what numpy and zipfile raise on a truncated or garbled .npz
NPZ_ERRORS = (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile, zlib.error, struct.error)


def atomic_write_bytes(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` so that a crash leaves either the old file or the new one.

    The temporary file is ``.<name>.<random>.tmp`` beside ``path`` (:func:`clean_temporary_files`
    removes the ones a crash leaves)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TMP_SUFFIX, dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_json(path: Path, obj: Any) -> Path:
    """Write JSON atomically (sorted keys, indented, trailing newline)."""
    return atomic_write_bytes(Path(path), (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode())


def to_jsonable(x: Any, *, nonfinite_as_null: bool = False) -> Any:
    """``x`` as plain JSON values: mappings (keys as strings), lists and tuples (as lists), numpy arrays
    and scalars (as lists and Python numbers), strings, numbers, booleans and None; anything else as
    its ``repr``. ``nonfinite_as_null``: non-finite Python floats (in lists, arrays, mappings) become
    None, else they are kept."""
    if isinstance(x, dict):
        return {str(k): to_jsonable(v, nonfinite_as_null=nonfinite_as_null) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [to_jsonable(v, nonfinite_as_null=nonfinite_as_null) for v in x]
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist(), nonfinite_as_null=nonfinite_as_null)
    if isinstance(x, np.generic):
        return x.item()  # a numpy scalar as the Python number it holds (non-finite ones kept)
    if isinstance(x, float):
        return None if nonfinite_as_null and not np.isfinite(x) else x
    if isinstance(x, str | int | bool | type(None)):
        return x
    return repr(x)


def clean_temporary_files(directory: Path) -> list[Path]:
    """Remove the ``.*.tmp`` regular files :func:`atomic_write_bytes` leaves when interrupted; returns them."""
    removed: list[Path] = []
    directory = Path(directory)
    if not directory.is_dir():
        return removed
    for p in directory.glob(f".*{TMP_SUFFIX}"):
        try:
            if stat.S_ISREG(os.lstat(p).st_mode):
                p.unlink()
                removed.append(p)
        except FileNotFoundError:
            pass
    return removed


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: Path, chunk: int = 1 << 20, max_bytes: int = MAX_ARRAY_BYTES) -> str:
    """sha256 of a regular file (refused like :func:`read_bytes`: no FIFO, no device, size-capped)."""
    h = hashlib.sha256()
    with _open_regular(Path(path), max_bytes) as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def resolve_inside(root: Path, relpath: Any, max_bytes: int, what: str = "file") -> Path:
    """The regular file ``root/relpath``, checked before anything opens it.

    ``relpath`` comes from a manifest: it must be a non-empty relative POSIX path without ``..``
    (or ``.``-only) components, it and every symlink on the way must stay inside ``root``, and the
    file must be a regular file of at most ``max_bytes`` bytes. Raises :class:`UnsafeFileError`
    saying which rule it broke, or :class:`CorruptStateError` when the file is missing."""
    if not isinstance(relpath, str) or not relpath:
        raise UnsafeFileError(f"{what}: a manifest path must be a non-empty string; got {relpath!r}")
    if "\\" in relpath or "\x00" in relpath:
        raise UnsafeFileError(f"{what}: path {relpath!r} contains a backslash or NUL; expected a plain relative path")
    pp = PurePosixPath(relpath)
    if pp.is_absolute():
        raise UnsafeFileError(f"{what}: path {relpath!r} is absolute; manifests may name files inside {root} only")
    if any(part in ("..", ".") for part in relpath.split("/")) or "" in relpath.split("/"):
        raise UnsafeFileError(
            f"{what}: path {relpath!r} has an empty, '.' or '..' component; expected a plain path inside {root}"
        )
    root_real = Path(os.path.realpath(root))
    target = Path(os.path.realpath(Path(root) / relpath))
    if target != root_real and root_real not in target.parents:
        raise UnsafeFileError(f"{what}: {relpath!r} leads outside {root} (to {target}); refused")
    check_regular(target, max_bytes, what)
    return target


def check_regular(path: Path, max_bytes: int, what: str = "file") -> os.stat_result:
    """``os.stat`` of ``path`` if it is a regular file of at most ``max_bytes`` bytes; else a typed error."""
    try:
        st = os.stat(path)
    except FileNotFoundError as e:
        raise CorruptStateError(f"{what} {path} is missing") from e
    except OSError as e:
        raise CorruptStateError(f"{what} {path} cannot be examined: {e}") from e
    _check_stat(st, Path(path), max_bytes, what)
    return st


def _check_stat(st: os.stat_result, path: Path, max_bytes: int, what: str) -> None:
    if not stat.S_ISREG(st.st_mode):
        kind = "a directory" if stat.S_ISDIR(st.st_mode) else "a FIFO" if stat.S_ISFIFO(st.st_mode) else "not a file"
        raise UnsafeFileError(f"{what} {path} is {kind}; expected a regular file")
    if st.st_size > max_bytes:
        raise UnsafeFileError(f"{what} {path} is {st.st_size} bytes; at most {max_bytes} expected")


class _open_regular:  # noqa: N801  (a context manager used like open())
    """Open a file for reading without blocking, then check (on the descriptor) that it is a
    regular file within the cap: a file swapped for a FIFO after a ``stat`` still cannot hang."""

    def __init__(self, path: Path, max_bytes: int, what: str = "file") -> None:
        self.path, self.max_bytes, self.what = Path(path), max_bytes, what

    def __enter__(self) -> Any:
        try:
            fd = os.open(self.path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
        except FileNotFoundError as e:
            raise CorruptStateError(f"{self.what} {self.path} is missing") from e
        except IsADirectoryError as e:
            raise UnsafeFileError(f"{self.what} {self.path} is a directory; expected a regular file") from e
        except OSError as e:
            raise CorruptStateError(f"{self.what} {self.path} cannot be opened: {e}") from e
        try:
            _check_stat(os.fstat(fd), self.path, self.max_bytes, self.what)
            self.f = os.fdopen(fd, "rb")
        except BaseException:
            os.close(fd)
            raise
        return self.f

    def __exit__(self, *exc: Any) -> None:
        self.f.close()


def read_bytes(path: Path, max_bytes: int, what: str = "file") -> bytes:
    """The bytes of a regular file of at most ``max_bytes`` (FIFOs, directories, devices refused)."""
    with _open_regular(Path(path), max_bytes, what) as f:
        data: bytes = f.read(max_bytes + 1)
    if len(data) > max_bytes:  # grew after the check
        raise UnsafeFileError(f"{what} {path} is over {max_bytes} bytes")
    return data


def read_json(path: Path, max_bytes: int = MAX_JSON_BYTES, what: str = "JSON file") -> Any:
    """Parse a JSON file read with :func:`read_bytes`; unparsable -> :class:`CorruptStateError`."""
    data = read_bytes(path, max_bytes, what)
    try:
        return json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as e:
        raise CorruptStateError(f"{what} {path} cannot be parsed as JSON: {e}") from e


def npz_bytes(arrays: dict[str, Any], level: int | None = None) -> bytes:
    """An .npz of ``arrays``, uncompressed (``level`` None: what :func:`numpy.savez` writes) or deflated
    at zlib ``level`` (what :func:`numpy.savez_compressed` writes), with fixed timestamps so that the
    same arrays always give the same bytes; no object arrays (no pickle)."""
    method = zipfile.ZIP_STORED if level is None else zipfile.ZIP_DEFLATED
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", method, allowZip64=True, compresslevel=level) as zf:
        for name, value in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_EPOCH)
            info.compress_type = method
            info._compresslevel = level  # type: ignore[attr-defined]  # ZipFile.open(info, "w") reads it
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)
    return buf.getvalue()


def parse_npz(data: bytes, what: str, max_bytes: int | None = None) -> dict[str, np.ndarray]:
    """Every array of the .npz held in ``data``, read without pickle; a truncated or garbled one
    is a :class:`~skilladapt.errors.CorruptStateError` naming ``what``. The arrays may unpack to at
    most ``max_bytes`` (default: what the archive itself holds, as :func:`npz_bytes` writes it, or
    :data:`MAX_NPZ_EXPANSION` times that for a compressed one, within :data:`MAX_ARRAY_BYTES`), so a
    small archive cannot expand without bound (a zip bomb)."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            members = zf.infolist()
            unpacked = sum(m.file_size for m in members)
            stored = all(m.compress_type == zipfile.ZIP_STORED for m in members)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, OSError, EOFError) as e:
        raise CorruptStateError(f"{what} cannot be read: {type(e).__name__}: {e}") from e
    cap = max_bytes if max_bytes is not None else (len(data) if stored else MAX_NPZ_EXPANSION * len(data))
    cap = min(cap, MAX_ARRAY_BYTES)
    if unpacked > cap:
        raise UnsafeFileError(f"{what} would unpack to {unpacked} bytes; at most {cap} are accepted")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            if not isinstance(z, np.lib.npyio.NpzFile):
                raise ValueError("not an .npz archive")
            return {k: np.asarray(z[k]) for k in z.files}
    except NPZ_ERRORS as e:
        raise CorruptStateError(f"{what} cannot be read: {type(e).__name__}: {e}") from e

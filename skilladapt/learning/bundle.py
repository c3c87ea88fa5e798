"""The files of a trained model directory and how they are read without trusting them.

::

    bundle.json                  object, modality, reference pose, the model names below, servo
                                 settings, symmetry, use_fine, complete
    eef_segmenter.{json,safetensors}, object_segmenter.{json,safetensors}
    f.{json,safetensors}, g.{json,safetensors}     the coarse and fine alignment models
    eef_reference_mask.npy, object_reference_mask.npy   (H, W) bool masks of the reference frame
    confidence.json              the calibrated confidence model
    f.ckpt.{json,safetensors}    a training checkpoint (only while a training is unfinished)

Nothing in ``bundle.json`` is trusted: the models it names must be plain names inside the
directory whose files are regular files within their size caps (:mod:`skilladapt.io`); the masks
must be 2-D boolean arrays of the camera's size. Every failure is a
:class:`~skilladapt.errors.CorruptStateError` (:class:`~skilladapt.errors.UnsafeFileError` for
the path rules). A bundle with ``"complete": false`` holds a model an opt-in training budget cut
short: :func:`bundle_complete` says so, and caches must not treat it as finished.
"""

from __future__ import annotations

import dataclasses
import io
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import CorruptStateError
from skilladapt.io import MAX_ARRAY_BYTES, MAX_JSON_BYTES, atomic_write_bytes, read_bytes, read_json, resolve_inside

BUNDLE = "bundle.json"
EEF_SEGMENTER = "eef_segmenter"
OBJECT_SEGMENTER = "object_segmenter"
COARSE = "f"
FINE = "g"
EEF_REFERENCE_MASK = "eef_reference_mask.npy"  # the EEF segmenter's mask on the reference frame
OBJECT_REFERENCE_MASK = "object_reference_mask.npy"  # the object segmenter's mask on the reference frame
CONFIDENCE = "confidence.json"  # the calibrated confidence model (calibrate_confidence)
CAMERA_REFERENCE = "camera_reference"  # .png + .json: the camera's view at collection (camera_check)


def bundle_complete(bundle: dict[str, Any]) -> bool:
    """Whether a bundle's models all trained to their planned steps and epochs (bundles written
    before the flag existed are complete: they had no opt-in budget)."""
    return bundle.get("complete", True) is not False


def read_bundle(model_dir: Path) -> dict[str, Any]:
    """``bundle.json`` of a model directory, checked to be a JSON object of the bundle format."""
    bpath = Path(model_dir) / BUNDLE
    if not bpath.exists() and not bpath.is_symlink():
        raise CorruptStateError(f"{model_dir} has no {BUNDLE}; train the alignment models first")
    b = read_json(bpath, MAX_JSON_BYTES, "model bundle")
    if not isinstance(b, dict) or b.get("format", "skilladapt-bundle") != "skilladapt-bundle":
        raise CorruptStateError(f"{bpath} is not a skilladapt model bundle")
    return b


def bundle_member(model_dir: Path, name: Any, what: str) -> Path:
    """The model ``model_dir/<name>`` a bundle names: a plain name inside ``model_dir`` whose
    manifest ``<name>.json`` is a regular file (:func:`skilladapt.io.resolve_inside`)."""
    if not isinstance(name, str):
        raise CorruptStateError(f"{model_dir}/{BUNDLE}: {what} must be a model name; got {name!r}")
    resolve_inside(Path(model_dir), name + ".json", MAX_JSON_BYTES, f"{what} named by {BUNDLE}")
    return Path(model_dir) / name


def save_mask(path: Path, mask: NDArray[np.bool_]) -> Path:
    """A boolean mask as ``.npy``, atomically."""
    buf = io.BytesIO()
    np.save(buf, np.asarray(mask, bool), allow_pickle=False)
    return atomic_write_bytes(Path(path), buf.getvalue())


def load_mask(path: Path, resolution: tuple[int, int]) -> NDArray[np.bool_] | None:
    """A reference mask (``.npy``, camera-sized, boolean); None when the file is absent."""
    if not path.exists() and not path.is_symlink():
        return None
    data = read_bytes(path, min(MAX_ARRAY_BYTES, resolution[0] * resolution[1] + 4096), "reference mask")
    try:
        m = np.load(io.BytesIO(data), allow_pickle=False)
    except (OSError, ValueError, EOFError, TypeError) as e:
        raise CorruptStateError(f"{path} cannot be read: {e}") from e
    if not isinstance(m, np.ndarray) or m.dtype != np.bool_ or m.shape != tuple(resolution):
        got = f"{m.shape} {m.dtype}" if isinstance(m, np.ndarray) else type(m).__name__
        raise CorruptStateError(f"{path}: mask is {got}; expected a {tuple(resolution)} bool array")
    return m


def checked_settings(d: Any, config_cls: type, where: str) -> dict[str, Any]:
    """The fields of the dataclass ``config_cls`` found in the JSON object ``d``, each of its
    default's type (an int where a float is expected is accepted; floats must be finite); keys the
    class does not have are ignored (older or newer bundles). Anything else: CorruptStateError."""
    if not isinstance(d, dict):
        raise CorruptStateError(f"{where} must be a JSON object; got {d!r:.100}")
    defaults = config_cls()
    out: dict[str, Any] = {}
    for f in dataclasses.fields(config_cls):
        if f.name not in d:
            continue
        v, default = d[f.name], getattr(defaults, f.name)
        if isinstance(default, bool):
            ok = isinstance(v, bool)
        elif isinstance(default, float):
            ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
        elif isinstance(default, int):
            ok = isinstance(v, int) and not isinstance(v, bool)
        elif isinstance(default, str):
            ok = isinstance(v, str)
        else:
            ok = v is None or isinstance(v, type(default))
        if not ok:
            raise CorruptStateError(f"{where}: {f.name} is {v!r:.60}; expected a {type(default).__name__}")
        out[f.name] = float(v) if isinstance(default, float) else v
    return out


def optional_number(d: dict[str, Any], key: str, where: Path) -> float | None:
    """``d[key]`` as a finite float, or None when absent or null; anything else: CorruptStateError."""
    v = d.get(key)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise CorruptStateError(f"{where}: {key} is {v!r:.60}; expected a finite number or null")
    return float(v)

"""The files of a trained model directory and how they are read without trusting them.

::

    bundle.json                  format, version, object, modality, reference pose, the model
                                 names below, servo settings, symmetry, use_fine, complete
    eef_segmenter.{json,safetensors}, object_segmenter.{json,safetensors}
    f.{json,safetensors}, g.{json,safetensors}     the coarse and fine alignment models
    eef_reference_mask.npy, object_reference_mask.npy   (H, W) bool masks of the reference frame
    confidence.json              the calibrated confidence model
    grasp_family.json            the grasp family declared for the object (optional; any model
                                 directory, a cascade's too: :func:`read_grasp_family`); the
                                 confidence records the one it was calibrated with
    f.ckpt.{json,safetensors}    a training checkpoint (only while a training is unfinished)

Nothing in ``bundle.json`` is trusted: the models it names must be plain names inside the
directory whose files are regular files within their size caps (:mod:`skilladapt.io`); the masks
must be 2-D boolean arrays of the camera's size. Every failure is a
:class:`~skilladapt.errors.CorruptStateError` (:class:`~skilladapt.errors.UnsafeFileError` for
the path rules). A bundle with ``"complete": false`` holds a model an opt-in training budget cut
short: :func:`bundle_complete` says so, and caches must not treat it as finished.

``bundle.json`` is the typed, versioned :class:`Bundle`, with one reader (:func:`read_bundle`) and
one writer (:func:`write_bundle`, atomic): the training writes it, the confidence calibration
records ``use_fine`` in it, the simulator's cache refreshes its ``servo`` settings, and every reader
goes through :func:`read_bundle`. A bundle without a ``version`` (written before it was recorded) is
version 1; a newer version than :data:`BUNDLE_VERSION` is refused with :class:`BundleVersionError`
rather than misread. Keys this version does not know are kept (``Bundle.extra``) and written back.
"""

from __future__ import annotations

import dataclasses
import io
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import CorruptStateError, InvalidInputError
from skilladapt.geometry.grasp_family import PlanarGrasps, check_grasp_family
from skilladapt.io import (
    MAX_ARRAY_BYTES,
    MAX_JSON_BYTES,
    atomic_write_bytes,
    atomic_write_json,
    read_bytes,
    read_json,
    resolve_inside,
)
from skilladapt.learning.align.variants import ServoModels
from skilladapt.types import F64

BUNDLE = "bundle.json"
EEF_SEGMENTER = "eef_segmenter"
OBJECT_SEGMENTER = "object_segmenter"
COARSE = "f"
FINE = "g"
EEF_REFERENCE_MASK = "eef_reference_mask.npy"  # the EEF segmenter's mask on the reference frame
OBJECT_REFERENCE_MASK = "object_reference_mask.npy"  # the object segmenter's mask on the reference frame
CONFIDENCE = "confidence.json"  # the calibrated confidence model (calibrate_confidence)
CAMERA_REFERENCE = "camera_reference"  # .png + .json: the camera's view at collection (camera_check)
GRASP_FAMILY = "grasp_family.json"  # the grasp family declared for the object (write_grasp_family)


BUNDLE_FORMAT = "skilladapt-bundle"
#: the bundle version this code writes and the newest it reads
BUNDLE_VERSION = 1
_KNOWN = (
    "format",
    "version",
    "object",
    "modality",
    "R_world_eef",
    "reference_area_px",
    "reference_depth_m",
    "segmenter",
    "coarse",
    "fine",
    "servo",
    "symmetry",
    "complete",
    "use_fine",
)


class BundleVersionError(CorruptStateError):
    """A ``bundle.json`` of a newer version than this code reads (written by a newer skilladapt)."""


@dataclass(eq=False)
class Bundle:
    """What ``bundle.json`` says of a model directory (see the module docstring).

    ``segmenter``, ``coarse``, ``fine``: the model names (plain names inside the directory,
    checked on use by :func:`bundle_member`); ``fine`` None when g was not trained. ``servo``: the
    servo settings as JSON (checked against :class:`~skilladapt.learning.align.servo.ServoConfig`
    when the aligner is loaded); ``symmetry``: the declared symmetry as JSON, or None.
    ``use_fine``: the calibration's choice of f then g (True) or f alone (False); None before
    calibration (g is used). ``complete``: False when an opt-in training budget cut a model short.
    """

    object: str
    modality: str
    R_world_eef: F64 | None = None
    reference_area_px: float | None = None
    reference_depth_m: float | None = None
    segmenter: str | None = None
    coarse: str | None = None
    fine: str | None = None
    servo: Any = field(default_factory=dict)
    symmetry: Any = None
    complete: bool = True
    use_fine: bool | None = None
    version: int = BUNDLE_VERSION
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def servo_models(self) -> ServoModels:
        """The models the loaded aligner servos with: f then g unless no g was trained or the
        calibration chose f alone."""
        return ServoModels.F_G if self.fine and self.use_fine is not False else ServoModels.F

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "format": BUNDLE_FORMAT,
            "version": self.version,
            "object": self.object,
            "modality": self.modality,
            "R_world_eef": None if self.R_world_eef is None else np.asarray(self.R_world_eef).tolist(),
            "reference_area_px": self.reference_area_px,
            "reference_depth_m": self.reference_depth_m,
            "segmenter": self.segmenter,
            "coarse": self.coarse,
            "fine": self.fine,
            "servo": self.servo,
            "symmetry": self.symmetry,
            "complete": self.complete,
        }
        if self.use_fine is not None:
            d["use_fine"] = self.use_fine
        return d | {k: v for k, v in self.extra.items() if k not in d}

    @staticmethod
    def from_json(b: Any, where: Path | str) -> Bundle:
        """A bundle from its JSON; anything malformed is a CorruptStateError naming ``where``."""
        if not isinstance(b, dict) or b.get("format", BUNDLE_FORMAT) != BUNDLE_FORMAT:
            raise CorruptStateError(f"{where} is not a skilladapt model bundle")
        version = b.get("version", 1)  # bundles written before the version was recorded: 1
        if isinstance(version, bool) or not isinstance(version, int) or version < 1:
            raise CorruptStateError(f"{where}: bundle version is {version!r:.60}; expected an integer >= 1")
        if version > BUNDLE_VERSION:
            raise BundleVersionError(
                f"{where}: bundle version {version} is newer than this skilladapt reads ({BUNDLE_VERSION}); "
                "upgrade skilladapt or retrain the models"
            )
        try:
            name, mod = str(b["object"]), str(b["modality"])
        except KeyError as e:
            raise CorruptStateError(f"{where} cannot be read: it lacks {e}") from e
        R = None
        if b.get("R_world_eef") is not None:
            try:
                R = np.array(b["R_world_eef"], float)
            except (TypeError, ValueError) as e:
                raise CorruptStateError(f"{where}: malformed R_world_eef ({e})") from e
            if R.shape != (4, 4):
                raise CorruptStateError(f"{where}: malformed R_world_eef (shape {R.shape}, expected (4, 4))")
        names: dict[str, str | None] = {}
        for key in ("segmenter", "coarse", "fine"):
            v = b.get(key)
            if v is not None and not isinstance(v, str):
                raise CorruptStateError(f"{where}: {key} must be a model name; got {v!r:.60}")
            names[key] = v
        use_fine = b.get("use_fine")
        if use_fine is not None and not isinstance(use_fine, bool):
            raise CorruptStateError(f"{where}: use_fine is {use_fine!r:.60}; expected true, false or null")
        return Bundle(
            object=name,
            modality=mod,
            R_world_eef=R,
            reference_area_px=optional_number(b, "reference_area_px", where),
            reference_depth_m=optional_number(b, "reference_depth_m", where),
            segmenter=names["segmenter"],
            coarse=names["coarse"],
            fine=names["fine"],
            servo=b.get("servo", {}),
            symmetry=b.get("symmetry"),
            complete=b.get("complete", True) is not False,
            use_fine=use_fine,
            version=version,
            extra={k: v for k, v in b.items() if k not in _KNOWN},
        )


def bundle_complete(bundle: Bundle | dict[str, Any]) -> bool:
    """Whether a bundle's models all trained to their planned steps and epochs (bundles written
    before the flag existed are complete: they had no opt-in budget)."""
    if isinstance(bundle, Bundle):
        return bundle.complete
    return bundle.get("complete", True) is not False


def read_bundle(model_dir: Path) -> Bundle:
    """The :class:`Bundle` of a model directory: the one reader of ``bundle.json``."""
    bpath = Path(model_dir) / BUNDLE
    if not bpath.exists() and not bpath.is_symlink():
        raise CorruptStateError(f"{model_dir} has no {BUNDLE}; train the alignment models first")
    return Bundle.from_json(read_json(bpath, MAX_JSON_BYTES, "model bundle"), bpath)


def write_bundle(model_dir: Path, bundle: Bundle) -> Path:
    """Write ``model_dir/bundle.json`` atomically: the one writer of ``bundle.json``."""
    if bundle.version > BUNDLE_VERSION:
        raise BundleVersionError(f"cannot write a version {bundle.version} bundle; this code writes {BUNDLE_VERSION}")
    return atomic_write_json(Path(model_dir) / BUNDLE, bundle.to_json())


def read_grasp_family(model_dir: Path) -> PlanarGrasps | None:
    """The grasp family declared with a model directory (plain or cascade), None when none is.

    A declaration about the gripper and the tool, not something trained: it lives beside the models
    (not in ``bundle.json``, whose bytes key the caches and a cascade's member fingerprints), so
    declaring or withdrawing it never retrains anything; the confidence records the family it was
    calibrated with (:func:`calibrated_for_grasp_family`). Malformed: CorruptStateError."""
    path = Path(model_dir) / GRASP_FAMILY
    if not path.exists() and not path.is_symlink():
        return None
    d = read_json(path, MAX_JSON_BYTES, "grasp family")
    try:
        return PlanarGrasps.from_json(d)
    except InvalidInputError as e:
        raise CorruptStateError(f"{path} is not a grasp family: {e}") from e


def calibrated_for_grasp_family(model_dir: Path) -> bool:
    """Whether ``model_dir``'s confidence (``confidence.json``) was calibrated with the grasp family
    declared with it now (none: without one); False when it is not calibrated."""
    from skilladapt.learning.confidence import ConfidenceModel, calibrated_for

    cpath = Path(model_dir) / CONFIDENCE
    if not (cpath.exists() or cpath.is_symlink()):
        return False
    return calibrated_for(ConfidenceModel.load(cpath), read_grasp_family(model_dir))


def write_grasp_family(model_dir: Path, family: PlanarGrasps | None) -> Path:
    """Declare ``family`` with the models in ``model_dir`` (atomically); None withdraws the declaration."""
    checked = check_grasp_family(family, f"grasp family of {model_dir}")
    path = Path(model_dir) / GRASP_FAMILY
    if not Path(model_dir).is_dir():
        raise InvalidInputError(f"{model_dir} is not a model directory; train the models first")
    if checked is None:
        path.unlink(missing_ok=True)
        return path
    return atomic_write_json(path, checked.to_json())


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


def optional_number(d: dict[str, Any], key: str, where: Path | str) -> float | None:
    """``d[key]`` as a finite float, or None when absent or null; anything else: CorruptStateError."""
    v = d.get(key)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise CorruptStateError(f"{where}: {key} is {v!r:.60}; expected a finite number or null")
    return float(v)

"""A cascade model set: one directory holding a wide-range and a narrow-range model set.

::

    cascade.json        format, version, the servo budgets, a fingerprint of each member
    confidence.json     the cascade's own confidence calibration (calibrate_cascade; optional)
    outer/              a complete model directory (bundle.json, ...) of the ``wide`` preset
    inner/              a complete model directory of the ``default`` preset

:func:`skilladapt.learning.loader.load_aligner` reads such a directory as a
:class:`~skilladapt.learning.align.cascade.CascadeAligner` (the outer set's f brings the grasp into
the inner set's range, the inner set finishes), so the user loads one directory and chooses
nothing. The members are copies, not links: the directory is self-contained (it can be moved or
shipped), and ``cascade.json`` names no path at all, so nothing in it can point outside. The
manifest is written last, atomically: a directory without it is not a cascade, and a copy cut
short by a crash is redone. :func:`write_cascade` skips the copy when the members' fingerprints
(their ``bundle.json`` and ``confidence.json`` bytes) match, and redoes it when a member was
retrained or recalibrated (and then drops the cascade's own calibration, which was of the old
members).
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from skilladapt.errors import CorruptStateError, InvalidInputError, SkillAdaptError
from skilladapt.io import MAX_JSON_BYTES, atomic_write_json, read_bytes, read_json

CASCADE = "cascade.json"
#: the cascade's own confidence calibration (skilladapt.learning.calibration.calibrate_cascade)
CONFIDENCE = "confidence.json"
OUTER = "outer"
INNER = "inner"
#: the preset name that trains both members and writes the cascade (not a pipeline config)
CASCADE_PRESET = "cascade"
#: the presets of the two members
OUTER_PRESET, INNER_PRESET = "wide", "default"
FORMAT = "skilladapt-cascade"
VERSION = 1
#: measured on the peg's RGB models, tune split (docs/results/honest_rig.md): the wide set's f for
#: at most 2 s, then the default set with its own 2 s budget, inside the paper's 5 s
DEFAULT_TIME_BUDGET_S = 5.0
DEFAULT_OUTER_BUDGET_S = 2.0
#: files of a member that are not copied (training checkpoints, the previous calibration)
_SKIP_SUFFIXES = (".ckpt.json", ".ckpt.safetensors")


@dataclass(frozen=True)
class CascadeManifest:
    """What ``cascade.json`` says: the total servo budget, the outer stage's share of it, and the
    members' fingerprints."""

    time_budget_s: float = DEFAULT_TIME_BUDGET_S
    outer_budget_s: float = DEFAULT_OUTER_BUDGET_S
    outer_fingerprint: str = ""
    inner_fingerprint: str = ""

    def to_json(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "version": VERSION,
            "time_budget_s": self.time_budget_s,
            "outer_budget_s": self.outer_budget_s,
            "members": {OUTER: self.outer_fingerprint, INNER: self.inner_fingerprint},
        }


def is_cascade(model_dir: Path) -> bool:
    """Whether ``model_dir`` is a cascade model set (it has ``cascade.json``)."""
    p = Path(model_dir) / CASCADE
    return p.is_file() or p.is_symlink()


def member_fingerprint(model_dir: Path) -> str:
    """A short hash of a member's ``bundle.json`` and ``confidence.json`` (what changes when it is
    retrained or recalibrated)."""
    h = hashlib.sha256()
    for name in ("bundle.json", "confidence.json"):
        p = Path(model_dir) / name
        h.update(name.encode() + b"\0")
        if p.is_file():
            h.update(read_bytes(p, MAX_JSON_BYTES, f"model file {name}"))
    return h.hexdigest()[:16]


def read_cascade(model_dir: Path) -> CascadeManifest:
    """The validated manifest of a cascade directory; :class:`CorruptStateError` saying what is wrong."""
    path = Path(model_dir) / CASCADE
    d = read_json(path, MAX_JSON_BYTES, "cascade manifest")
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise CorruptStateError(f"{path} is not a cascade manifest (expected format {FORMAT!r})")
    if d.get("version") != VERSION:
        raise CorruptStateError(f"{path}: cascade manifest version {d.get('version')!r}; this code reads {VERSION}")
    budgets = {}
    for key in ("time_budget_s", "outer_budget_s"):
        v = d.get(key)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
            raise CorruptStateError(f"{path}: {key} must be a positive number of seconds; got {v!r}")
        budgets[key] = float(v)
    if budgets["outer_budget_s"] >= budgets["time_budget_s"]:
        raise CorruptStateError(
            f"{path}: outer_budget_s ({budgets['outer_budget_s']}) must be below time_budget_s "
            f"({budgets['time_budget_s']}): the inner stage needs time"
        )
    members = d.get("members")
    if not isinstance(members, dict) or not all(isinstance(members.get(k), str) for k in (OUTER, INNER)):
        raise CorruptStateError(f"{path}: 'members' must map {OUTER!r} and {INNER!r} to fingerprints")
    for k in (OUTER, INNER):
        if not (Path(model_dir) / k / "bundle.json").is_file():
            raise CorruptStateError(f"{Path(model_dir) / k}: the cascade's {k} model set is missing (no bundle.json)")
    return CascadeManifest(
        budgets["time_budget_s"], budgets["outer_budget_s"], str(members[OUTER]), str(members[INNER])
    )


def _copy_member(src: Path, dest: Path) -> None:
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", dir=dest.parent))
    try:
        for f in sorted(Path(src).iterdir()):
            if f.is_file() and not f.is_symlink() and not f.name.endswith(_SKIP_SUFFIXES):
                shutil.copy2(f, tmp / f.name)
        if dest.exists():
            shutil.rmtree(dest)
        os.replace(tmp, dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def write_cascade(
    dest: Path,
    outer_models: Path,
    inner_models: Path,
    *,
    time_budget_s: float = DEFAULT_TIME_BUDGET_S,
    outer_budget_s: float = DEFAULT_OUTER_BUDGET_S,
) -> Path:
    """Make ``dest`` the cascade of two trained model directories (copied in); returns ``dest``.
    Idempotent: nothing is copied when ``dest`` already holds these members with these budgets."""
    dest = Path(dest)
    for what, src in (("outer", outer_models), ("inner", inner_models)):
        if not (Path(src) / "bundle.json").is_file():
            raise InvalidInputError(f"the cascade's {what} model set {src} is not a trained model directory")
    if not (0 < outer_budget_s < time_budget_s and math.isfinite(time_budget_s)):
        raise InvalidInputError(
            f"a cascade needs 0 < outer_budget_s < time_budget_s; got {outer_budget_s}, {time_budget_s}"
        )
    want = CascadeManifest(
        float(time_budget_s), float(outer_budget_s), member_fingerprint(outer_models), member_fingerprint(inner_models)
    )
    if is_cascade(dest):
        try:
            have = read_cascade(dest)
        except CorruptStateError:
            have = None
        if have == want and all(
            member_fingerprint(dest / k) == fp
            for k, fp in ((OUTER, have.outer_fingerprint), (INNER, have.inner_fingerprint))
        ):
            return dest
    dest.mkdir(parents=True, exist_ok=True)
    (dest / CASCADE).unlink(missing_ok=True)  # not a cascade until both copies are whole
    (dest / CONFIDENCE).unlink(missing_ok=True)  # the cascade's own calibration was of the old members
    _copy_member(Path(outer_models), dest / OUTER)
    _copy_member(Path(inner_models), dest / INNER)
    atomic_write_json(dest / CASCADE, want.to_json())
    return dest


def cascade_models_dir(outer_models: Path, inner_models: Path, modality: str) -> Path:
    """Where the cascade of two members lives: ``<object folder>/<modality>-cascade-<hash>/models``
    beside the members (``<object folder>/<run>/models``), the hash naming both members' runs."""
    outer_models, inner_models = Path(outer_models), Path(inner_models)
    runs = f"{outer_models.parent.name}|{inner_models.parent.name}"
    h = hashlib.sha256(runs.encode()).hexdigest()[:8]
    return outer_models.parent.parent / f"{modality}-{CASCADE_PRESET}-{h}" / "models"


def ensure_cascade(train_member: Callable[[str], Path], modality: str) -> Path:
    """The cascade model set: ``train_member(preset)`` trains (or finds) the ``wide`` then the
    ``default`` members, then :func:`write_cascade` puts both into one directory; returns it.
    The one rule every route that trains a cascade follows (the CLI, the simulator's cache)."""
    outer = Path(train_member(OUTER_PRESET))
    inner = Path(train_member(INNER_PRESET))
    return write_cascade(cascade_models_dir(outer, inner, modality), outer, inner)


def cascade_ready(model_dir: Path) -> bool:
    """A readable manifest and two complete members."""
    from skilladapt.learning.bundle import bundle_complete, read_bundle

    try:
        read_cascade(model_dir)
        return all(bundle_complete(read_bundle(Path(model_dir) / k)) for k in (OUTER, INNER))
    except SkillAdaptError:
        return False

"""Training checkpoints without pickle: tensors in safetensors, everything else in JSON.

A checkpoint ``<stem>`` is two files, ``<stem>.safetensors`` (tensors: weights, optimizer moments,
the torch generator's state as uint8) and ``<stem>.json``::

    {"format": "skilladapt-checkpoint", "version": 1,
     "tensors": {"file": "<stem name>.safetensors", "sha256": ...},
     "meta": {...}}    # step, epoch, numpy RNG state (ints), optimizer param groups, history ...

The JSON is written last (atomically), so a checkpoint is either whole or absent. Loading reads
only data: safetensors cannot run code and JSON is parsed as JSON. Files of the old format
(``*.ckpt``, a torch pickle) are never opened: :func:`discard_legacy` deletes them with a warning.
"""

from __future__ import annotations

import json
import logging
import math
import os
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from skilladapt.errors import CorruptStateError, InvalidInputError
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

FORMAT = "skilladapt-checkpoint"
VERSION = 1
log = logging.getLogger(__name__)


def checkpoint_files(stem: Path) -> tuple[Path, Path]:
    """(tensors, metadata) paths of the checkpoint ``stem`` (suffixes appended, never replaced)."""
    stem = Path(stem)
    return stem.with_name(stem.name + ".safetensors"), stem.with_name(stem.name + ".json")


def discard_legacy(path: Path) -> bool:
    """Delete an old pickled checkpoint at ``path`` without reading it (a planted pickle runs code
    when unpickled); warns and returns True when there was one."""
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        return False
    log.warning("ignoring and deleting %s: an old pickled checkpoint (never loaded); training starts afresh", path)
    if path.is_dir() and not path.is_symlink():
        raise CorruptStateError(f"{path} is a directory where an old checkpoint file was expected; remove it")
    path.unlink()
    return True


def _previous(tpath: Path) -> Path:
    """Where the tensors of the checkpoint before are kept while a new one is written."""
    return tpath.with_name(tpath.name + ".prev")


def remove_checkpoint(stem: Path) -> None:
    """Delete every file of the checkpoint ``stem`` (the tensors kept from the one before included)."""
    tpath, mpath = checkpoint_files(stem)
    for f in (tpath, mpath, _previous(tpath)):
        f.unlink(missing_ok=True)


def save_checkpoint(stem: Path, tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> Path:
    """Write the checkpoint ``stem`` (tensors first, then the JSON naming their sha256); returns the JSON path.

    The previous tensors stay beside them (``.prev``) until the new JSON is written, so an
    interruption between the two writes leaves the previous checkpoint loadable, never a JSON whose
    tensors are gone. ``meta`` must be JSON as it is (ints, floats, strings, bools, None, lists, dicts)."""
    tpath, mpath = checkpoint_files(stem)
    try:
        text = json.dumps(meta)
    except (TypeError, ValueError) as e:
        raise InvalidInputError(f"checkpoint metadata must be plain JSON: {e}") from e
    data = st_save({k: v.detach().to("cpu").contiguous() for k, v in tensors.items()})
    if tpath.is_file() and not tpath.is_symlink():
        os.replace(tpath, _previous(tpath))
    atomic_write_bytes(tpath, data)
    atomic_write_json(
        mpath,
        {
            "format": FORMAT,
            "version": VERSION,
            "tensors": {"file": tpath.name, "sha256": sha256_bytes(data)},
            "meta": json.loads(text),
        },
    )
    _previous(tpath).unlink(missing_ok=True)
    return mpath


def load_checkpoint(stem: Path) -> tuple[dict[str, torch.Tensor], dict[str, Any]] | None:
    """``(tensors, meta)`` of the checkpoint ``stem``; None when there is none. A damaged, foreign or
    unsafe one raises :class:`~skilladapt.errors.CorruptStateError` (the caller may start afresh)."""
    _, mpath = checkpoint_files(stem)
    if not mpath.exists() and not mpath.is_symlink():
        return None
    doc = read_json(mpath, MAX_JSON_BYTES, "checkpoint metadata")
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or doc.get("version") != VERSION:
        raise CorruptStateError(f"{mpath} is not a version-{VERSION} skilladapt checkpoint")
    entry, meta = doc.get("tensors"), doc.get("meta")
    if not isinstance(entry, dict) or not isinstance(meta, dict) or not isinstance(entry.get("sha256"), str):
        raise CorruptStateError(f"{mpath}: checkpoint lacks its tensors entry or its metadata")
    wfile = resolve_inside(mpath.parent, entry.get("file"), MAX_MODEL_BYTES, "checkpoint tensors")
    data = read_bytes(wfile, MAX_MODEL_BYTES, "checkpoint tensors")
    if sha256_bytes(data) != entry["sha256"]:
        prev = _previous(wfile)  # interrupted between the tensors and the JSON: the JSON names the previous ones
        if prev.is_file() and not prev.is_symlink():
            older = read_bytes(prev, MAX_MODEL_BYTES, "checkpoint tensors")
            if sha256_bytes(older) == entry["sha256"]:
                log.warning("%s: resuming from the checkpoint before (the last save was interrupted)", mpath)
                data, wfile = older, prev
        if sha256_bytes(data) != entry["sha256"]:
            raise CorruptStateError(f"checkpoint tensors {wfile} are corrupt: sha256 does not match {mpath.name}")
    try:
        tensors = st_load(data)
    except (SafetensorError, ValueError, RuntimeError) as e:
        raise CorruptStateError(f"checkpoint tensors {wfile} cannot be read: {e}") from e
    return tensors, meta


def with_prefix(tensors: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    """The entries of ``tensors`` under ``prefix`` (e.g. ``"net."``), with the prefix removed."""
    return {k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}


def flatten_optimizer(state: dict[str, Any], prefix: str = "opt.") -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """An optimizer's ``state_dict()`` as tensors ``<prefix><param id>.<name>`` and JSON metadata
    (its param groups and non-tensor per-parameter values)."""
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for pid, entry in state["state"].items():
        for name, v in entry.items():
            if isinstance(v, torch.Tensor):
                tensors[f"{prefix}{int(pid)}.{name}"] = v
            else:
                scalars.setdefault(str(int(pid)), {})[name] = v
    groups = [{k: (list(v) if isinstance(v, tuple) else v) for k, v in g.items()} for g in state["param_groups"]]
    return tensors, {"param_groups": groups, "scalars": scalars}


def unflatten_optimizer(tensors: dict[str, torch.Tensor], meta: dict[str, Any], prefix: str = "opt.") -> dict[str, Any]:
    """Inverse of :func:`flatten_optimizer` (a ``state_dict`` for ``optimizer.load_state_dict``)."""
    try:
        state: dict[int, dict[str, Any]] = {}
        for key, v in with_prefix(tensors, prefix).items():
            pid, name = key.split(".", 1)
            state.setdefault(int(pid), {})[name] = v
        for pid, entry in dict(meta["scalars"]).items():
            state.setdefault(int(pid), {}).update(dict(entry))
        groups = []
        for g in meta["param_groups"]:
            g = dict(g)
            groups.append({k: (tuple(v) if isinstance(v, list) and k != "params" else v) for k, v in g.items()})
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise CorruptStateError(f"checkpoint optimizer state is malformed: {type(e).__name__}: {e}") from e
    return {"state": state, "param_groups": groups}


def finite_or_none(x: float) -> float | None:
    """JSON has no infinity: store an unset best value as None."""
    return float(x) if math.isfinite(x) else None

"""The adapter's saved state: the skill-grasp and deployment-grasp alignments as checksummed JSON.

::

    {"sha256": <sha256 of the state's sorted JSON>, "state": {"format": 1, "objects": [...],
     "skills": {skill: record}, "deployments": {object: record}, "grasp_counter": {object: n}}}

    record = {"object", "X_eef" (4x4), "confidence", "created_at", "grasp_id", "info"}

:func:`write_state` writes it atomically; :func:`read_state` checks the checksum and the format
(a damaged or foreign file is a :class:`~skilladapt.errors.CorruptStateError`). The aligners are
not saved: :meth:`skilladapt.adaptation.adapter.GraspAdapter.load` needs them registered already.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from skilladapt.errors import CorruptStateError
from skilladapt.geometry import se3
from skilladapt.io import atomic_write_json, sha256_bytes, to_jsonable
from skilladapt.types import F64

STATE_FORMAT = 1


@dataclass
class AlignmentRecord:
    object: str
    X_eef: F64
    confidence: float
    created_at: float
    info: dict[str, Any] = field(default_factory=dict)
    grasp_id: int = 0

    def to_json(self) -> dict[str, Any]:
        return {
            "object": self.object,
            "X_eef": self.X_eef.tolist(),
            "confidence": self.confidence,
            "created_at": self.created_at,
            "grasp_id": self.grasp_id,
            "info": to_jsonable(self.info),
        }

    @classmethod
    def from_json(cls, d: Mapping[str, Any], where: str) -> AlignmentRecord:
        try:
            X = se3.check_rigid(np.asarray(d["X_eef"], dtype=np.float64), f"{where}.X_eef")
            return cls(
                object=str(d["object"]),
                X_eef=X,
                confidence=float(d["confidence"]),
                created_at=float(d["created_at"]),
                info=dict(d.get("info", {})),
                grasp_id=int(d.get("grasp_id", 0)),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise CorruptStateError(f"adapter state entry {where} is malformed: {exc}") from exc


def write_state(path: Path, body: Mapping[str, Any]) -> Path:
    """Write an adapter state ``body`` with its checksum, atomically."""
    payload = json.dumps(body, sort_keys=True)
    return atomic_write_json(Path(path), {"sha256": sha256_bytes(payload.encode()), "state": body})


def read_state(path: Path) -> tuple[dict[str, AlignmentRecord], dict[str, AlignmentRecord], dict[str, int]]:
    """The skill records, the deployment records and the grasp counters of a state file written by
    :func:`write_state` (checksum and format checked); FileNotFoundError when there is none."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
        body = doc["state"]
        digest = doc["sha256"]
    except FileNotFoundError:
        raise
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CorruptStateError(f"{path} is not an adapter state file: {exc}") from exc
    if sha256_bytes(json.dumps(body, sort_keys=True).encode()) != digest:
        raise CorruptStateError(f"{path}: checksum mismatch; the adapter state was modified or truncated")
    if body.get("format") != STATE_FORMAT:
        raise CorruptStateError(f"{path}: state format {body.get('format')!r}, expected {STATE_FORMAT}")
    skills = {k: AlignmentRecord.from_json(v, f"skills[{k!r}]") for k, v in body.get("skills", {}).items()}
    deps = {k: AlignmentRecord.from_json(v, f"deployments[{k!r}]") for k, v in body.get("deployments", {}).items()}
    counter = {str(k): int(v) for k, v in body.get("grasp_counter", {}).items()}
    return skills, deps, counter

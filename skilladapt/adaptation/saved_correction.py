"""A correction source that lives in a file: the ``C`` of one skill, read from an adapter's saved state.

A process that aligns (``adapter.deploy(...)`` then ``adapter.save(path)``) and a process that acts
(a LeRobot pipeline restored with ``from_pretrained``, ``lerobot-eval``, a policy server) share the
correction through the adapter's state file (:mod:`skilladapt.adaptation.state`, checksummed JSON).
:class:`SavedCorrection` is a zero-argument callable, so it is a correction source wherever one is
taken (:func:`skilladapt.geometry.commands.resolve_correction`), and it is described by a plain
dict (:meth:`SavedCorrection.to_config`, :func:`correction_source_from_config`), so a pipeline saves
it and restores it.

Every call re-reads the file when it changed (its size or modification time), and refuses, with a
typed error, a file that is missing or damaged (:class:`~skilladapt.errors.CorruptStateError`), a
skill or a deployment grasp it does not hold (:class:`~skilladapt.errors.NoSkillGraspError`), a
confidence below ``min_confidence`` or an alignment older than ``max_age_s``
(:class:`~skilladapt.errors.UntrustedCorrectionError`). Nothing is cached across a failure: a
refused file is refused again until it is rewritten.

Age needs one clock for both processes: ``created_at`` is the aligning robot's time
(:meth:`skilladapt.protocols.Robot.now`), so ``max_age_s`` compares it with the Unix time here, which is
right for a robot whose clock is wall time (ROS time on a real arm); leave it ``None`` otherwise.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from skilladapt.adaptation.state import read_state
from skilladapt.errors import CorruptStateError, InvalidInputError, NoSkillGraspError
from skilladapt.geometry import se3
from skilladapt.geometry.correction import corrective_transform
from skilladapt.safety import UntrustedCorrectionError, check_confidence, combined_confidence
from skilladapt.types import F64

#: the ``type`` of a :class:`SavedCorrection` in a saved configuration
SAVED_CORRECTION_TYPE = "skilladapt_adapter_state"


class SavedCorrection:
    """``C`` of ``skill`` for the deployment grasp recorded in the adapter state file ``path``."""

    def __init__(
        self, path: str | Path, skill: str, *, min_confidence: float = 0.5, max_age_s: float | None = None
    ) -> None:
        if not isinstance(skill, str) or not skill:
            raise InvalidInputError(f"skill must be a non-empty string; got {skill!r}")
        mc = float(min_confidence)
        if not (math.isfinite(mc) and 0.0 <= mc <= 1.0):
            raise InvalidInputError(f"min_confidence must be in [0, 1]; got {min_confidence!r}")
        if max_age_s is not None and not (math.isfinite(float(max_age_s)) and float(max_age_s) > 0):
            raise InvalidInputError(f"max_age_s must be a positive number of seconds or None; got {max_age_s!r}")
        self.path = Path(path)
        self.skill = skill
        self.min_confidence = mc
        self.max_age_s = None if max_age_s is None else float(max_age_s)
        self._key: tuple[int, int] | None = None
        self._entry: tuple[F64, float, float] | None = None  # (C, confidence, created_at)

    def _load(self) -> tuple[F64, float, float]:
        try:
            st = os.stat(self.path)
        except FileNotFoundError:
            raise CorruptStateError(
                f"no adapter state at {self.path}: the aligning process writes it with adapter.save(path)"
            ) from None
        key = (st.st_mtime_ns, st.st_size)
        if key != self._key or self._entry is None:
            self._key, self._entry = None, None
            skills, deployments, _ = read_state(self.path)
            rec = skills.get(self.skill)
            if rec is None:
                raise NoSkillGraspError(
                    f"{self.path} holds no skill grasp of {self.skill!r} (skills: {sorted(skills) or 'none'})"
                )
            dep = deployments.get(rec.object)
            if dep is None:
                raise NoSkillGraspError(
                    f"{self.path} holds no deployment grasp of {rec.object!r}: deploy({rec.object!r}, robot, camera) "
                    "and save the adapter after the robot takes the object"
                )
            conf = combined_confidence(rec.confidence, dep.confidence)
            self._entry = (corrective_transform(rec.X_eef, dep.X_eef), conf, float(dep.created_at))
            self._key = key
        return self._entry

    def __call__(self) -> F64:
        C, conf, created_at = self._load()
        check_confidence(conf, self.min_confidence, f"the saved correction of {self.skill!r} ({self.path})")
        if self.max_age_s is not None:
            age = time.time() - created_at
            if not age <= self.max_age_s:
                raise UntrustedCorrectionError(
                    f"the saved correction of {self.skill!r} ({self.path}) is {age:.0f} s old; at most "
                    f"{self.max_age_s:.0f} s allowed: align the grasp again"
                )
        return se3.check_rigid(C.copy(), f"saved C_eef of {self.skill!r}")

    def to_config(self) -> dict[str, Any]:
        """A JSON-able description that :func:`correction_source_from_config` turns back into this source."""
        return {
            "type": SAVED_CORRECTION_TYPE,
            "path": str(self.path),
            "skill": self.skill,
            "min_confidence": self.min_confidence,
            "max_age_s": self.max_age_s,
        }

    def __repr__(self) -> str:
        return f"SavedCorrection({str(self.path)!r}, {self.skill!r}, min_confidence={self.min_confidence})"


def correction_source_from_config(config: Mapping[str, Any]) -> SavedCorrection:
    """The correction source a saved configuration describes (:meth:`SavedCorrection.to_config`)."""
    if not isinstance(config, Mapping) or config.get("type") != SAVED_CORRECTION_TYPE:
        raise InvalidInputError(
            f"a saved correction source is a dict with type {SAVED_CORRECTION_TYPE!r}; got {config!r}"
        )
    try:
        return SavedCorrection(
            config["path"],
            config["skill"],
            min_confidence=float(config.get("min_confidence", 0.5)),
            max_age_s=config.get("max_age_s"),
        )
    except KeyError as exc:
        raise InvalidInputError(f"a saved correction source needs {exc.args[0]!r}; got {dict(config)!r}") from None


__all__ = ["SAVED_CORRECTION_TYPE", "SavedCorrection", "correction_source_from_config"]

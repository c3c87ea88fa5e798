"""A correction source that lives in a file: the ``C`` of one skill, read from an adapter's saved state.

A process that aligns (``adapter.deploy(...)`` then ``adapter.save(path)``) and a process that acts
(a LeRobot pipeline restored with ``from_pretrained``, ``lerobot-eval``, a policy server) share the
correction through the adapter's state file (:mod:`skilladapt.adaptation.state`, checksummed JSON).
:class:`SavedCorrection` is a zero-argument callable, so it is a correction source wherever one is
taken (:func:`skilladapt.geometry.commands.resolve_correction`), and it is described by a plain
dict (:meth:`SavedCorrection.to_config`, :func:`correction_source_from_config`), so a pipeline saves
it and restores it.

Every call re-reads the file when it changed (its inode, size or modification / change time), and
refuses, with a typed error, a file that is missing, unreadable or damaged
(:class:`~skilladapt.errors.CorruptStateError`), a skill or a deployment grasp it does not hold
(:class:`~skilladapt.errors.NoSkillGraspError`), and whatever :func:`skilladapt.safety.validate_correction`
refuses of the correction the adapter would apply: a confidence below ``min_confidence``
(:class:`~skilladapt.safety.UntrustedCorrectionError`), with ``max_age_s`` an alignment older than that
or stamped in the future (:class:`~skilladapt.safety.StaleCorrectionError`), with ``bounds`` a ``C``
outside the models' trained range (:class:`~skilladapt.safety.CorrectionOutOfRangeError`). Nothing is
cached across a failure: a refused file is refused again until it is rewritten.

Age needs one clock for both processes: ``created_at`` is the aligning robot's time
(:meth:`skilladapt.protocols.Robot.now`) and ``clock`` is this process's reading of the same clock
(default the Unix time, right for a robot whose clock is wall time: ROS time on a real arm,
:class:`skilladapt.integrations.lerobot.robot.LeRobotArm`). With ``max_age_s=None`` no clocks are compared.
The path is made absolute when the source is built, so a configuration restored in another working
directory reads the same file.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from skilladapt.adaptation.state import read_state
from skilladapt.errors import CorruptStateError, InvalidInputError, NoSkillGraspError
from skilladapt.geometry import se3
from skilladapt.geometry.correction import corrective_transform
from skilladapt.safety import CorrectionBounds, CorrectionStamp, combined_confidence, validate_correction
from skilladapt.types import F64

#: the ``type`` of a :class:`SavedCorrection` in a saved configuration
SAVED_CORRECTION_TYPE = "skilladapt_adapter_state"


class SavedCorrection:
    """``C`` of ``skill`` for the deployment grasp recorded in the adapter state file ``path``."""

    def __init__(
        self,
        path: str | Path,
        skill: str,
        *,
        min_confidence: float = 0.5,
        max_age_s: float | None = None,
        bounds: CorrectionBounds | None = None,
        clock: Callable[[], float] = time.time,
    ) -> None:
        if not isinstance(skill, str) or not skill:
            raise InvalidInputError(f"skill must be a non-empty string; got {skill!r}")
        mc = float(min_confidence)
        if not (math.isfinite(mc) and 0.0 <= mc <= 1.0):
            raise InvalidInputError(f"min_confidence must be in [0, 1]; got {min_confidence!r}")
        if max_age_s is not None and not (math.isfinite(float(max_age_s)) and float(max_age_s) > 0):
            raise InvalidInputError(f"max_age_s must be a positive number of seconds or None; got {max_age_s!r}")
        if bounds is not None and not isinstance(bounds, CorrectionBounds):
            raise InvalidInputError(f"bounds must be a CorrectionBounds or None; got {type(bounds).__name__}")
        if not callable(clock):
            raise InvalidInputError(f"clock must be a callable returning seconds; got {clock!r}")
        self.path = Path(path).expanduser().resolve()
        self.skill = skill
        self.min_confidence = mc
        self.max_age_s = None if max_age_s is None else float(max_age_s)
        self.bounds = bounds
        self._clock = clock
        self._key: tuple[int, ...] | None = None
        self._stamp: CorrectionStamp | None = None

    def _load(self) -> CorrectionStamp:
        try:
            st = os.stat(self.path)
        except FileNotFoundError:
            raise CorruptStateError(
                f"no adapter state at {self.path}: the aligning process writes it with adapter.save(path)"
            ) from None
        except OSError as exc:
            raise CorruptStateError(f"cannot read the adapter state at {self.path}: {exc}") from None
        # write_state replaces the file (a new inode); the times catch an in-place rewrite as well
        key = (st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
        if key != self._key or self._stamp is None:
            self._key, self._stamp = None, None
            try:
                skills, deployments, _ = read_state(self.path)
            except OSError as exc:  # removed or made unreadable since the stat
                raise CorruptStateError(f"cannot read the adapter state at {self.path}: {exc}") from None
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
            self._stamp = CorrectionStamp(
                corrective_transform(rec.X_eef, dep.X_eef),
                rec.object,
                str(dep.grasp_id),
                float(dep.created_at),
                combined_confidence(rec.confidence, dep.confidence),
            )
            self._key = key
        return self._stamp

    def __call__(self) -> F64:
        stamp = self._load()
        # with no age limit, no clocks are compared (the stamp is taken as of now)
        now = float(self._clock()) if self.max_age_s is not None else stamp.created_at
        C = validate_correction(
            stamp,
            expected_object=stamp.object,
            expected_grasp_id=stamp.grasp_id,
            now=now,
            max_age_s=math.inf if self.max_age_s is None else self.max_age_s,
            bounds=self.bounds,
            min_confidence=self.min_confidence,
            future_tolerance_s=1.0,
        )
        return se3.check_rigid(np.array(C, dtype=float), f"saved C_eef of {self.skill!r}")

    def to_config(self) -> dict[str, Any]:
        """A JSON-able description that :func:`correction_source_from_config` turns back into this source."""
        return {
            "type": SAVED_CORRECTION_TYPE,
            "path": str(self.path),
            "skill": self.skill,
            "min_confidence": self.min_confidence,
            "max_age_s": self.max_age_s,
            "bounds": None
            if self.bounds is None
            else {
                "max_translation_m": [float(v) for v in self.bounds.max_translation_m],  # type: ignore[union-attr]
                "max_rotation_rad": [float(v) for v in self.bounds.max_rotation_rad],  # type: ignore[union-attr]
            },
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
            bounds=None if config.get("bounds") is None else CorrectionBounds(**config["bounds"]),
        )
    except TypeError as exc:
        raise InvalidInputError(
            f"a saved correction source's fields are malformed ({exc}); got {dict(config)!r}"
        ) from None
    except KeyError as exc:
        raise InvalidInputError(f"a saved correction source needs {exc.args[0]!r}; got {dict(config)!r}") from None


__all__ = ["SAVED_CORRECTION_TYPE", "SavedCorrection", "correction_source_from_config"]

"""How much to trust one alignment: signals, a calibrated model, and the flag it raises.

An aligner that returns a transform whatever it sees drives a tool into the world when it is
wrong. The visual-servoing aligner measures, at the end of every alignment, signals that grow
when its answer is wrong (:data:`SIGNALS`, all "larger = worse"):

``spread_mm`` / ``spread_deg``
    scatter of the last goal estimates about the answer (the servo did not settle);
``fg_mm`` / ``fg_deg``
    disagreement of the coarse model f with the answer at the final pose (two models trained on
    different ranges and crops rarely agree on a wrong answer);
``ref_mask_miss``
    1 − IoU of the segmented object at the final pose with its mask in the collection's reference
    frame: once aligned the object sits where it sat in the reference view, whatever the grasp,
    so a wrong answer, another object or an occluder shows here without any model. The masks are
    compared away from the gripper as each view shows it (its EEF mask less its object mask,
    grown by 4 % of the image): another grasp puts the fingers over other parts of the object;
``area_dev``
    ``|ln(area / reference area)|`` of the segmented object (occlusion, a different object);
``depth_dev_mm``
    (depth and RGB-D models) ``|median depth of the segmented object − its median depth in the
    reference frame|``: once aligned the object is as far from the camera as it was there, so an
    error along the line of sight, which barely changes the image, shows here.

A :class:`ConfidenceModel` holds one threshold per signal, calibrated on alignments known to be
good (:func:`calibrate`): the self-supervised calibration of :mod:`skilladapt.learning.align.calibrate`
emulates grasps by moving the EEF by known displacements, so it needs no ground truth. The
confidence is ``min_i 2^-(v_i / t_i)²``: 1 for a perfect signal, 0.5 exactly at a threshold, so
``GraspAdapter(min_confidence=0.5)`` refuses any alignment with a signal beyond its threshold.
Which signals and thresholds to use was chosen by measurement: ``python -m skilladapt.sim.confidence``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from skilladapt.errors import CorruptStateError, InvalidInputError
from skilladapt.geometry.grasp_family import PlanarGrasps
from skilladapt.io import MAX_JSON_BYTES, atomic_write_json, read_json

SIGNALS = ("spread_mm", "spread_deg", "fg_mm", "fg_deg", "ref_mask_miss", "area_dev", "depth_dev_mm")

#: smallest thresholds (a calibration on a few perfect alignments must not make them zero)
FLOORS = {
    "spread_mm": 0.3,
    "spread_deg": 0.2,
    "fg_mm": 1.5,
    "fg_deg": 1.0,
    "ref_mask_miss": 0.08,
    "area_dev": 0.08,
    "depth_dev_mm": 1.0,
}

#: thresholds of an aligner that was never calibrated: the hammer's calibrated values (RGB,
#: default preset, rounded up); calibrate each object's models instead (``source`` says which)
DEFAULT_THRESHOLDS = {
    "spread_mm": 1.0,
    "spread_deg": 0.6,
    "fg_mm": 6.0,
    "fg_deg": 4.0,
    "ref_mask_miss": 0.3,
    "area_dev": 0.3,
    "depth_dev_mm": 4.0,  # not the hammer's: the RGB models have no depth (a guess, rounded up)
}

#: an alignment is "bad" beyond these errors (translation mm, rotation deg), as the issue defines
BAD_MM = 5.0
BAD_DEG = 3.0

FORMAT = "skilladapt-confidence"


@dataclass
class ConfidenceModel:
    """Per-signal thresholds; :meth:`score` gives ``(confidence, flags)``."""

    thresholds: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_THRESHOLDS))
    source: str = "default (uncalibrated)"
    calibration: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        bad = [k for k in self.thresholds if k not in SIGNALS]
        if bad:
            raise InvalidInputError(f"unknown confidence signals {bad}; known: {SIGNALS}")
        for k, v in self.thresholds.items():
            if not (np.isfinite(v) and v > 0):
                raise InvalidInputError(f"threshold of {k} must be a positive number; got {v!r}")

    def score(self, signals: Mapping[str, float]) -> tuple[float, list[str]]:
        """Confidence in [0, 1] and the signals beyond their thresholds (missing signals are skipped)."""
        conf = 1.0
        flags: list[str] = []
        for k, t in self.thresholds.items():
            v = signals.get(k)
            if v is None:
                continue
            v = float(v)
            if not np.isfinite(v):
                return 0.0, [*flags, k]
            r = v / t
            conf = min(conf, float(2.0 ** (-(r * r))))
            if r > 1.0:
                flags.append(k)
        return conf, flags

    def to_json(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "version": 1,
            "thresholds": dict(self.thresholds),
            "source": self.source,
            "calibration": self.calibration,
        }

    @staticmethod
    def from_json(d: Mapping[str, Any], where: str = "confidence model") -> ConfidenceModel:
        if d.get("format") != FORMAT:
            raise CorruptStateError(f"{where} is not a {FORMAT} file (format {d.get('format')!r})")
        try:
            return ConfidenceModel(
                {str(k): float(v) for k, v in d["thresholds"].items()},
                str(d.get("source", "")),
                dict(d.get("calibration", {})),
            )
        except (KeyError, TypeError, ValueError) as e:
            raise CorruptStateError(f"{where} cannot be read: {e}") from e

    def save(self, path: Path) -> Path:
        atomic_write_json(Path(path), self.to_json())
        return Path(path)

    @staticmethod
    def load(path: Path) -> ConfidenceModel:
        p = Path(path)
        d = read_json(p, MAX_JSON_BYTES, "confidence model")  # size-capped, regular file; else CorruptStateError
        if not isinstance(d, dict):
            raise CorruptStateError(f"{p} is not a confidence model (not a JSON object)")
        return ConfidenceModel.from_json(d, str(p))


#: the key of a calibration record (``ConfidenceModel.calibration``) naming the grasp family it was made with
GRASP_FAMILY_KEY = "grasp_family"


def calibrated_grasp_family(model: ConfidenceModel) -> Any:
    """The grasp family (its JSON, or None) ``model`` was calibrated with; calibrations made before it
    was recorded were made without one."""
    return model.calibration.get(GRASP_FAMILY_KEY)


def record_grasp_family(model: ConfidenceModel, family: PlanarGrasps | None) -> None:
    """Record in ``model``'s calibration the grasp family it was calibrated with (None: none)."""
    model.calibration[GRASP_FAMILY_KEY] = None if family is None else family.to_json()


def calibrated_for(model: ConfidenceModel, family: PlanarGrasps | None) -> bool:
    """Whether ``model`` was calibrated with ``family`` (None: without one)."""
    return calibrated_grasp_family(model) == (None if family is None else family.to_json())


def is_bad(err_mm: float, err_deg: float, bad_mm: float = BAD_MM, bad_deg: float = BAD_DEG) -> bool:
    return bool(err_mm > bad_mm or err_deg > bad_deg)


def calibrate(
    good_signals: Sequence[Mapping[str, float]],
    *,
    quantile: float = 0.95,
    margin: float = 1.25,
    signals: Iterable[str] = SIGNALS,
    source: str = "calibrated",
) -> ConfidenceModel:
    """Thresholds = ``margin`` × the ``quantile`` of each signal over alignments known to be good
    (at least :data:`FLOORS`). Signals absent from every row are left out."""
    if not good_signals:
        raise InvalidInputError("calibration needs at least one good alignment")
    if not 0.5 <= quantile <= 1.0 or margin < 1.0:
        raise InvalidInputError(f"quantile must be in [0.5, 1] and margin >= 1; got {quantile}, {margin}")
    th: dict[str, float] = {}
    for k in signals:
        v = [float(s[k]) for s in good_signals if s.get(k) is not None and np.isfinite(float(s[k]))]
        if v:
            th[k] = max(FLOORS[k], margin * float(np.quantile(v, quantile)))
    return ConfidenceModel(th, source, {"n_good": len(good_signals), "quantile": quantile, "margin": margin})


def flag_rates(
    rows: Sequence[Mapping[str, Any]], model: ConfidenceModel, min_confidence: float = 0.5
) -> dict[str, Any]:
    """Fraction of bad alignments flagged and of good ones wrongly flagged.

    A row has ``err_mm``, ``err_deg`` and ``signals`` (or ``refused=True`` for an alignment that
    raised instead of answering: it is flagged)."""
    bad_f = bad_n = good_f = good_n = 0
    for r in rows:
        if r.get("refused"):
            flagged = True
        else:
            conf, _ = model.score(r["signals"])
            flagged = conf < min_confidence
        if r.get("refused") or is_bad(float(r["err_mm"]), float(r["err_deg"])):
            bad_n += 1
            bad_f += int(flagged)
        else:
            good_n += 1
            good_f += int(flagged)
    return {
        "n": len(rows),
        "n_bad": bad_n,
        "n_good": good_n,
        "bad_flagged": bad_f / bad_n if bad_n else None,
        "good_flagged": good_f / good_n if good_n else None,
    }

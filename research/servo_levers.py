"""Servo levers that need no new models: the learned aligner with other servo settings, as bench providers.

A study, not shipped (research/README.md). Each function below is a model provider for the
experiments (``skilladapt bench peg|accuracy|tasks --provider research.servo_levers:NAME``): the
default provider's aligner and segmenter (the cached models under ``artifacts/models``, trained if
missing), with some fields of its :class:`~skilladapt.learning.align.servo.ServoConfig` changed.
Run each variant into its own ``--out`` folder (the result cache does not key trials by provider)
and on the ``tune`` split, e.g.::

    skilladapt bench peg --methods rgb --split tune --trials 20 --workers 1 \\
        --provider research.servo_levers:dither4 --out out/levers/dither4

Levers (issue "precision over the whole grasp range"):

* ``dither4``, ``dither8``: test-time averaging by motion, the servo's ``dither`` (after the loop,
  the fine model at 4 / 8 small known EEF offsets around the final pose, averaged with the last
  estimates; each visit's robot time comes out of the same 5 s budget);
* ``dither8_wide``: the same with offsets of ±6 mm / ±3° instead of ±3 mm / ±1.5°;
* ``average8``: no new views, the mean of the last 8 servo estimates instead of 4;
* ``fine_early``: the fine model from 30 % of the budget instead of the preset's coarse fraction;
* ``budget5``: the paper's whole 5 s of robot time instead of the default preset's 2 s (the servo
  still stops when it has converged); ``budget5_average8``: that and the mean of the last 8;
* ``with_fine``, ``with_fine_budget5``: the servo finishes with ``g`` even where the calibration
  kept ``f`` alone (``load_aligner(fine=True)``), in 2 s or 5 s.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from skilladapt.sim.experiments.methods import learned_provider


def _with_servo(object_name: str, modality: str, **servo: Any) -> Any:
    aligner, segment = learned_provider(object_name, modality)
    aligner.config = replace(aligner.config, **servo)
    return aligner, segment


def default(object_name: str, modality: str) -> Any:
    """The default provider, unchanged (the baseline of the study, through the same code path)."""
    return _with_servo(object_name, modality)


def dither4(object_name: str, modality: str) -> Any:
    return _with_servo(object_name, modality, dither=4)


def dither8(object_name: str, modality: str) -> Any:
    return _with_servo(object_name, modality, dither=8)


def dither8_wide(object_name: str, modality: str) -> Any:
    return _with_servo(object_name, modality, dither=8, dither_m=0.006, dither_rad=float(np.deg2rad(3.0)))


def average8(object_name: str, modality: str) -> Any:
    return _with_servo(object_name, modality, average_last=8)


def fine_early(object_name: str, modality: str) -> Any:
    return _with_servo(object_name, modality, coarse_fraction=0.3)


def budget5(object_name: str, modality: str) -> Any:
    return _with_servo(object_name, modality, time_budget_s=5.0)


def budget5_average8(object_name: str, modality: str) -> Any:
    return _with_servo(object_name, modality, time_budget_s=5.0, average_last=8)


def _with_fine(object_name: str, modality: str, **servo: Any) -> Any:
    from skilladapt.learning.pipeline import load_aligner
    from skilladapt.sim import learning

    model_dir = learning.ensure_models(object_name, modality, preset="default")
    aligner = load_aligner(model_dir, fine=True)
    aligner.config = replace(aligner.config, **servo)
    return aligner, learning.object_segmenter(model_dir)


def with_fine(object_name: str, modality: str) -> Any:
    """The servo ends with ``g`` even where the calibration kept ``f`` alone (the screwdriver)."""
    return _with_fine(object_name, modality)


def with_fine_budget5(object_name: str, modality: str) -> Any:
    return _with_fine(object_name, modality, time_budget_s=5.0)

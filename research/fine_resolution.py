"""A finer input for the fine model g (issue 17): does g see more at 96² or 128² than at 64²?

A study, not shipped (research/README.md). The default preset crops each sample to one window
fitted to the fine-range samples' masks and resized it to 64² (96² since this study); for the screwdriver that window is
160 px of the 256² camera image, so g sees it shrunk 2.5 times. Here the default preset is trained
again with only g's input size changed (``fine.size``), on the same cached collections and
segmenters (f and g train again, then the calibration; the model cache keys the config, so the
shipped models stay as they are).

Bench providers (``--provider research.fine_resolution:NAME``), each run into its own ``--out``
folder (the result cache does not key trials by provider), on the ``tune`` split, from the
repository root with ``PYTHONPATH=.``::

    skilladapt bench tasks --methods rgb --tasks screwdriver --trials 60 --split tune --seed 0 \\
        --workers 2 --grasp-family planar --provider research.fine_resolution:fine96 --out out/fineres/fine96

* ``fine96``, ``fine128``: the set as its calibration chose (f alone, or f then g);
* ``fine96_forced``, ``fine128_forced``: the servo finishes with g whatever the calibration chose;
* the baselines are ``research.servo_levers:default`` and ``research.servo_levers:with_fine``
  (the shipped set, the same code path and method label: the same grasps, lighting and noise draws).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from skilladapt.learning import pipeline
from skilladapt.learning.pipeline import load_aligner
from skilladapt.sim import learning


def fine_config(size: int) -> pipeline.PipelineConfig:
    """The default preset with g's input ``size``² (f and everything else unchanged)."""
    cfg = pipeline.preset("default")
    cfg.fine = replace(cfg.fine, size=int(size))
    return cfg


def _provider(object_name: str, modality: str, size: int, fine: bool | None) -> Any:
    model_dir = learning.ensure_models(object_name, modality, preset="default", config=fine_config(size))
    aligner = load_aligner(model_dir, fine=fine)  # fine=None: as the calibration chose
    return aligner, learning.object_segmenter(model_dir)


def fine96(object_name: str, modality: str) -> Any:
    return _provider(object_name, modality, 96, None)


def fine96_forced(object_name: str, modality: str) -> Any:
    return _provider(object_name, modality, 96, True)


def fine128(object_name: str, modality: str) -> Any:
    return _provider(object_name, modality, 128, None)


def fine128_forced(object_name: str, modality: str) -> Any:
    return _provider(object_name, modality, 128, True)

"""Occlusion augmentation by rotation (issue 17): do models that saw the fingers at other angles do better?

A study, not shipped (research/README.md). At a grasp turned about the closing axis the fingers
cross the object at another angle than in any training image; the training augmentation hides the
object under the reference EEF mask, shifted in some samples. Here f and g of the ``default``
preset are trained with the mask also rotated about its centroid in half the samples, by up to
±90° (``AugmentConfig.p_occlusion_rotate`` / ``occlusion_rotate_deg``), on the same cached
collections and segmenters; only f and g (and the calibration) are trained again.

Bench providers (``--provider research.occlusion_rotation:NAME``), each run into its own ``--out``
folder (the result cache does not key trials by provider), on the ``tune`` split::

    skilladapt bench peg --methods rgb --tasks peg_2mm peg_4mm peg_8mm peg_12mm --trials 20 \\
        --split tune --seed 0 --workers 2 --provider research.occlusion_rotation:cascade_rotated \\
        --out out/occlusion/cascade_rotated

* ``rotated``: the default set trained with rotated occlusion, alone;
* ``cascade_rotated``: the shipped range cascade (the ``wide`` set's f, then the default set, the
  budgets of :mod:`skilladapt.learning.cascade_set`) with the rotated default set inside;
* the baselines are ``research.range_cascade:default`` and ``research.range_cascade:cascade2``
  (the same code path and method label, so the same grasps, lighting and noise draws).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from skilladapt.learning import pipeline
from skilladapt.learning.align.cascade import CascadeAligner
from skilladapt.learning.cascade_set import DEFAULT_OUTER_BUDGET_S
from skilladapt.learning.pipeline import load_servo_aligner
from skilladapt.sim import learning
from skilladapt.sim.experiments.methods import BUDGET_S, learned_provider

P_ROTATE = 0.5
ROTATE_DEG = 90.0


def rotated_config(p: float = P_ROTATE, deg: float = ROTATE_DEG) -> pipeline.PipelineConfig:
    """The default preset with rotated occlusion in f's and g's augmentation."""
    cfg = pipeline.preset("default")
    for role in ("coarse", "fine"):
        train = getattr(cfg, role)
        augment = replace(train.augment, p_occlusion_rotate=p, occlusion_rotate_deg=deg)
        setattr(cfg, role, replace(train, augment=augment))
    return cfg


def rotated(object_name: str, modality: str) -> Any:
    model_dir = learning.ensure_models(object_name, modality, preset="default", config=rotated_config())
    return load_servo_aligner(model_dir), learning.object_segmenter(model_dir)


def cascade_rotated(object_name: str, modality: str) -> Any:
    outer, _ = learned_provider(object_name, modality, preset="wide")
    inner, segment = rotated(object_name, modality)
    cascade = CascadeAligner(
        outer,  # type: ignore[arg-type]
        inner,
        time_budget_s=BUDGET_S,
        outer_budget_s=DEFAULT_OUTER_BUDGET_S,
    )
    return cascade, segment

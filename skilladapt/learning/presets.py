"""The pipeline's configs and its named presets (``tiny``, ``default``, ``wide``).

:meth:`PipelineConfig.tiny` is for tests/CI (seconds), :meth:`PipelineConfig.default` for the real
demo (minutes on a 2-core CPU), :meth:`PipelineConfig.wide` for skills whose grasps may differ from
the reference grasp by up to 90°. :func:`preset` gives one by name. Also importable from
:mod:`skilladapt.learning.pipeline`, where the steps that use them live.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from skilladapt.errors import InvalidInputError
from skilladapt.learning.align.servo import ServoConfig
from skilladapt.learning.align.train import AlignTrainConfig
from skilladapt.learning.collect import DEFAULT_FINE_FRACTION, DEFAULT_FINE_SCALE, DEFAULT_RANGES
from skilladapt.learning.ranges import Ranges
from skilladapt.learning.segment.train import SegmenterConfig

#: narrower ranges for the tiny preset (a tiny model cannot cover the full range in seconds)
TINY_RANGES = Ranges((0.03, 0.01, 0.02), (float(np.deg2rad(20.0)), float(np.deg2rad(20.0)), float(np.deg2rad(5.0))))
#: the wide preset's ranges: the whole range the benchmarks draw deployment grasps from when the
#: reference grasp is the skill grasp (±10 cm along the handle, ±90° about the closing axis E y,
#: ±8 mm deeper, plus a margin), not ±5 cm / ±45° on each side of a reference between two grasps
WIDE_RANGES = Ranges((0.11, 0.015, 0.04), (float(np.deg2rad(45.0)), float(np.deg2rad(90.0)), float(np.deg2rad(10.0))))


@dataclass
class CollectConfig:
    n_samples: int = 3000
    #: the EEF-only collection repeats the object collection's displacement sequence (same seed,
    #: ranges), so every object sample has a partner at the same pose (paired segmentation targets)
    n_eef_samples: int = 3000
    modality: str = "rgb"
    ranges: Ranges = DEFAULT_RANGES
    fine_scale: float = DEFAULT_FINE_SCALE
    fine_fraction: float = DEFAULT_FINE_FRACTION
    seed: int = 0
    chunk_size: int = 256


@dataclass
class PipelineConfig:
    collect: CollectConfig = field(default_factory=CollectConfig)
    segmenter: SegmenterConfig = field(default_factory=SegmenterConfig)
    coarse: AlignTrainConfig = field(default_factory=AlignTrainConfig)
    fine: AlignTrainConfig = field(default_factory=AlignTrainConfig)
    servo: ServoConfig = field(default_factory=ServoConfig)
    # depth channels of the alignment networks are centred on the object's depth in the reference
    # frame: (d_ref + w - d) / w. Normalised over the whole scene's depth range (the segmenters'
    # choice: far = the backdrop) the encoder learns nothing of a 1 cm offset along the line of
    # sight (research/depth_offset_check.py: slope 0.00 against 0.93 centred). None keeps the
    # segmenters' normalisation. No effect on RGB models.
    depth_window_m: float | None = 0.10
    # emulated alignments of the confidence calibration, per variant (f alone, f then g): more make
    # the choice between them and the thresholds steadier (not part of what is trained)
    calibration_n: int = 24

    @staticmethod
    def tiny() -> PipelineConfig:
        """Seconds on one CPU thread: for tests and CI, not for accuracy. Epoch- and step-limited
        (the wall-clock budgets are only a safety net), so results do not depend on machine load."""
        align = AlignTrainConfig(size=32, widths=(8, 16, 32), hidden=64, batch=16, lr=3e-3, epochs=30, n_backgrounds=64)
        return PipelineConfig(
            collect=CollectConfig(
                n_samples=400,
                n_eef_samples=400,
                chunk_size=128,
                ranges=TINY_RANGES,
                fine_scale=0.4,
                fine_fraction=0.6,
            ),
            segmenter=SegmenterConfig(size=48, widths=(8, 16, 32), steps=200, batch=8),
            coarse=align,
            fine=replace(align),
            servo=ServoConfig(time_budget_s=5.0),
        )

    @staticmethod
    def default() -> PipelineConfig:
        """The demo: 3000 samples; f on 48² crops (40 epochs), g on 96² crops (60 epochs), each with
        one encoder shared by the position and orientation heads (half the compute of two: more
        epochs in the time, which on 2 CPU cores buys more accuracy than the second encoder)."""
        return PipelineConfig(
            collect=CollectConfig(),
            segmenter=SegmenterConfig(size=64, widths=(8, 16, 32), steps=1000, batch=16),
            # f only has to bring the grasp into g's range: a cheaper 48² input, one shared encoder;
            # g decides the final accuracy, so it gets the larger share of the time
            coarse=AlignTrainConfig(size=48, separate=False, epochs=40),
            # measured (honest rig, research/fine_resolution.py): g's crop window is up to 160 px of
            # the 256² image; at 96² instead of 64² the screwdriver's task went 50 -> 62 % (tune, 60
            # grasps) and 35 -> 70 % (test), the hammer's error of C 2.53|1.07 -> 2.28|0.85 mm|°
            # (emulated, tune), for about 90 s more training
            fine=AlignTrainConfig(size=96, separate=False, epochs=60),
            # measured (sim hammer, 20 emulated pairs): switching to g earlier (g's range is ±15 mm /
            # ±11°) with a stiffer gain reaches the 5-s accuracy of the old settings in 2 s of robot time
            servo=ServoConfig(
                time_budget_s=2.0, gain=0.8, switch_tol_m=0.012, switch_tol_rad=0.1, coarse_fraction=0.35
            ),
            # measured: with 24 the choice of f or f then g went the wrong way on close calls (the
            # wrench's depth models: f->g chosen, f alone 0.16 mm / 0.18° better on 20 held-out pairs)
            calibration_n=48,
        )

    @staticmethod
    def wide() -> PipelineConfig:
        """The default models over :data:`WIDE_RANGES`, with a third more samples (4000) for the
        wider box: for skills whose grasps may differ from the reference grasp by up to 90°."""
        cfg = PipelineConfig.default()
        cfg.collect.ranges = WIDE_RANGES
        cfg.collect.n_samples = cfg.collect.n_eef_samples = 4000
        # up to 90° to turn: the baselines' 5 s of robot time (the default's 2 s is 8 steps of 8°), more
        # of it for f, and 12° steps (0.17 s each at the arm's 1.2 rad/s)
        cfg.servo = replace(cfg.servo, time_budget_s=5.0, coarse_fraction=0.6, max_step_rad=float(np.deg2rad(12.0)))
        return cfg

    def to_json(self) -> dict[str, Any]:
        return json.loads(json.dumps(asdict(self), default=str))


PRESETS = {"tiny": PipelineConfig.tiny, "default": PipelineConfig.default, "wide": PipelineConfig.wide}


def preset(name: str) -> PipelineConfig:
    if name not in PRESETS:
        raise InvalidInputError(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}")
    return PRESETS[name]()

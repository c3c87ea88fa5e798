"""The pipeline presets: the wide preset covers every grasp the benchmarks draw, the default does not."""

from __future__ import annotations

import itertools

import numpy as np

from skilladapt.geometry import se3
from skilladapt.learning import pipeline


def _extreme_alignments(R_eef_obj):
    """``X = R · D⁻¹`` of the benchmarks' extreme deployment grasps around the reference grasp ``R``:
    ``D = Tz(depth) · Ry(pitch) · R · Tx(slide)`` (``skilladapt.sim.grasp.GraspSampler``'s defaults)."""
    out = []
    for slide, pitch, depth in itertools.product((-0.10, 0.10), np.deg2rad([-90.0, 90.0]), (-0.008, 0.008)):
        Tz = se3.make(np.eye(3), [0.0, 0.0, depth])
        Ry = se3.make(se3.so3_exp([0.0, pitch, 0.0]), np.zeros(3))
        Tx = se3.make(np.eye(3), [slide, 0.0, 0.0])
        out.append(R_eef_obj @ se3.inverse(Tz @ Ry @ R_eef_obj @ Tx))
    return np.stack(out)


def test_the_wide_preset_covers_the_benchmarks_grasps_and_the_default_covers_half():
    R = se3.make(np.eye(3), [0.0, 0.0, 0.12])  # handle along E x, as for the hammer
    X = _extreme_alignments(R)
    assert pipeline.preset("wide").collect.ranges.contains(X).all()
    assert not pipeline.preset("default").collect.ranges.contains(X).any()
    assert pipeline.preset("default").collect.ranges.contains(X, margin=2.0).all()

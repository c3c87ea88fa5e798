"""Depth input of the alignment networks: centred on the object's depth in the reference frame."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import synthetic_rig as sr

from skilladapt.learning import pipeline
from skilladapt.learning.align.model import AlignmentModel
from skilladapt.learning.dataset import Dataset
from skilladapt.learning.segment.train import Segmenter
from skilladapt.protocols import Frame


def test_reference_depth_is_the_median_of_the_valid_masked_pixels():
    depth = np.full((4, 4), 2.0, np.float32)
    depth[:2, :2] = [[0.5, 0.7], [0.0, np.nan]]  # 0 and NaN: no return from the sensor
    mask = np.zeros((4, 4), bool)
    mask[:2, :2] = True
    assert pipeline.reference_depth(depth, mask) == pytest.approx(0.6)
    assert pipeline.reference_depth(depth, np.zeros((4, 4), bool)) is None  # nothing to centre on
    assert pipeline.reference_depth(None, mask) is None  # an RGB frame


@pytest.mark.parametrize("window", [0.10, None])
def test_depth_models_are_centred_on_the_reference_depth_and_use_it_at_inference(tmp_path, tiny_config, window):
    cfg = replace(
        tiny_config,
        collect=replace(tiny_config.collect, n_samples=160, n_eef_samples=160, modality="depth"),
        segmenter=replace(tiny_config.segmenter, steps=30),
        coarse=replace(tiny_config.coarse, epochs=1),
        depth_window_m=window,
    )
    r, c = sr.make_rig(with_object=False, modality="depth")
    kw = {"config": cfg.collect, "R_world_eef": sr.DEFAULT_R_WORLD_EEF, "progress": False}
    eef = pipeline.collect_eef(r, c, tmp_path / "eef", **kw)
    r, c = sr.make_rig(modality="depth")
    obj = pipeline.collect_object(r, c, tmp_path / "obj", object_name="hammer", **kw)
    models = tmp_path / "models"
    pipeline.train_segmenters(obj.root, eef.root, models, config=cfg, progress=False)
    pipeline.train_alignment(obj.root, models, config=cfg, progress=False, train_fine=False)

    f = AlignmentModel.load(models / pipeline.COARSE, modality="depth")
    ref_mask = np.load(models / pipeline.OBJECT_REFERENCE_MASK)
    d_ref = pipeline.reference_depth(Dataset.open(obj.root).reference_frame().depth, ref_mask)
    if window is None:  # the segmenters' normalisation, over the whole dataset's depth range
        seg = Segmenter.load(models / pipeline.OBJECT_SEGMENTER, role="object")
        assert (f.spec.depth_far_m, f.spec.depth_scale_m) == (seg.spec.depth_far_m, seg.spec.depth_scale_m)
        assert f.spec.depth_far_m > d_ref + 0.2  # the backdrop's depth, not the object's
        return
    assert d_ref is not None and 0.3 < d_ref < 1.2
    assert f.spec.depth_far_m == pytest.approx(d_ref + window) and f.spec.depth_scale_m == pytest.approx(window)
    # the saved spec is what inference uses: the object at the reference depth reads 1
    frame = Frame(rgb=None, depth=np.full(c.resolution, d_ref, np.float32))
    assert np.allclose(f.spec.channels_of(frame), 1.0, atol=1e-5)


class _Stub:
    """Segmenter, model, robot and camera stand-ins for VisualServoAligner.signals."""

    R_world_eef = np.eye(4)

    def __init__(self, depth_m=None):
        from skilladapt.learning.dataset import Ranges

        self.ranges = Ranges((0.05, 0.05, 0.05), (0.5, 0.5, 0.5))
        self.depth_m = depth_m
        self.mask = np.zeros((8, 8), bool)
        self.mask[2:6, 2:6] = True

    def predict(self, frame, mask=None):  # the segmenter's and the model's
        return self.mask.copy() if mask is None else np.eye(4)

    def eef_pose(self):
        return np.eye(4)

    def capture(self):
        d = None if self.depth_m is None else np.full((8, 8), 2.0, np.float32)
        if d is not None:
            d[self.mask] = self.depth_m
            d[2, 2] = 0.0  # a missing return is left out
        return Frame(rgb=np.zeros((8, 8, 3), np.uint8), depth=d)


def test_depth_signal_measures_how_far_the_object_is_from_its_reference_depth():
    from skilladapt.learning.align.servo import VisualServoAligner

    stub = _Stub()
    aligner = VisualServoAligner(stub, stub, reference_depth_m=0.800)  # type: ignore[arg-type]
    for depth_m, dev_mm in [(0.800, 0.0), (0.807, 7.0), (0.795, 5.0)]:
        cam = _Stub(depth_m)
        s = aligner.signals(cam, cam, np.eye(4), None)  # type: ignore[arg-type]
        assert s["depth_dev_mm"] == pytest.approx(dev_mm, abs=1e-3)
    rgb = _Stub(None)  # an RGB frame, or models without a reference depth: no such signal
    assert "depth_dev_mm" not in aligner.signals(rgb, rgb, np.eye(4), None)  # type: ignore[arg-type]
    assert "depth_dev_mm" not in VisualServoAligner(stub, stub).signals(cam, cam, np.eye(4), None)  # type: ignore[arg-type]

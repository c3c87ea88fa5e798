"""Object segmentation targets: paired differences, the subtraction fallback, and the quality gate."""

from __future__ import annotations

import numpy as np
import pytest
import synthetic_rig as sr

from skilladapt.dataset import Samples
from skilladapt.errors import InvalidInputError, SegmentationQualityError
from skilladapt.segment.flow import iou
from skilladapt.segment.train import (
    Segmenter,
    SegmenterConfig,
    check_segmentation,
    object_masks,
    paired_indices,
    train_object_segmenter,
)


def _truth(samples: Samples) -> np.ndarray:
    _, c = sr.make_rig()
    return np.stack([c.true_masks(T) == 2 for T in samples.T_world_eef])


class _EverythingMoving:
    """A shortcut EEF segmenter: calls every pixel that is not the background EEF (the failure
    mode of an EEF segmenter trained on one static background), so subtraction erases the object."""

    def __init__(self, like: Segmenter) -> None:
        self.spec = like.spec
        self.threshold = 0.5

    def predict_small(self, x: np.ndarray) -> np.ndarray:
        return np.ones((len(x), self.spec.size, self.spec.size), np.float32)


def test_every_object_sample_pairs_with_the_eef_sample_at_its_pose(tiny_datasets):
    eef, obj = tiny_datasets
    pairs = paired_indices(obj.load(), eef.load())
    assert (pairs >= 0).all()
    assert (pairs == np.arange(len(pairs))).all()


def test_paired_targets_find_the_object_where_subtraction_with_a_shortcut_segmenter_loses_it(
    tiny_datasets, tiny_models
):
    eef_ds, obj_ds = tiny_datasets
    model_dir, _ = tiny_models
    s, e = obj_ds.load(), eef_ds.load()
    truth = _truth(s)
    eef_seg = Segmenter.load(model_dir / "eef_segmenter", role="eef")
    paired, info = object_masks(s, None, SegmenterConfig(), e)
    assert info["paired_fraction"] == 1.0
    assert info["empty_fraction"] == 0.0
    paired_iou = np.mean([iou(paired[i], truth[i]) for i in range(len(s))])
    assert paired_iou > 0.8, paired_iou
    shortcut, info2 = object_masks(s, _EverythingMoving(eef_seg), SegmenterConfig(), None)  # type: ignore[arg-type]
    assert info2["paired_fraction"] == 0.0
    assert np.mean([iou(shortcut[i], truth[i]) for i in range(len(s))]) < 0.1
    # a trained (not shortcut) EEF segmenter's subtraction still finds most of the object
    sub, _ = object_masks(s, eef_seg, SegmenterConfig(), None)
    assert np.mean([iou(sub[i], truth[i]) for i in range(len(s))]) > 0.4


def test_without_partners_or_eef_segmenter_the_targets_are_refused(tiny_datasets):
    _, obj_ds = tiny_datasets
    with pytest.raises(InvalidInputError, match="no EEF-only partner"):
        object_masks(obj_ds.load(), None, SegmenterConfig(), None)


def test_the_quality_gate_refuses_empty_targets_a_changed_scene_and_a_weak_segmenter():
    cfg = SegmenterConfig()
    ok = {"targets": {"empty_fraction": 0.0, "pair_background_change": 0.001}, "val_iou_vs_targets": 0.9}
    check_segmentation(ok, cfg, "fine")
    for bad, msg in (
        ({"targets": {"empty_fraction": 0.5}}, "empty"),
        ({"targets": {"pair_background_change": 0.2}}, "light or the background changed"),
        ({"targets": {}, "val_iou_vs_targets": 0.2}, "held-out targets"),
    ):
        with pytest.raises(SegmentationQualityError, match=msg):
            check_segmentation(bad, cfg, "bad")


def test_an_object_dataset_without_the_object_is_refused(tmp_path, tiny_config, tiny_datasets, tiny_models):
    """The object collection run with nothing in the gripper: every paired difference is empty."""
    from skilladapt import pipeline

    eef_ds, _ = tiny_datasets
    model_dir, _ = tiny_models
    r, c = sr.make_rig(with_object=False)
    cfg = tiny_config.collect
    small = type(cfg)(**{**cfg.__dict__, "n_samples": 60})
    empty = pipeline.collect_object(
        r, c, tmp_path / "obj", object_name="hammer", config=small, R_world_eef=sr.DEFAULT_R_WORLD_EEF, progress=False
    )
    eef_seg = Segmenter.load(model_dir / "eef_segmenter", role="eef")
    with pytest.raises(SegmentationQualityError, match="empty"):
        train_object_segmenter(
            empty, eef_seg, SegmenterConfig(size=48, widths=(8, 16), steps=5), progress=False, eef_dataset=eef_ds
        )

"""Object segmentation targets: paired differences, the subtraction fallback, and the quality gate."""

from __future__ import annotations

import numpy as np
import pytest
import synthetic_rig as sr

from skilladapt.errors import InvalidInputError, SegmentationQualityError
from skilladapt.learning.dataset import Samples
from skilladapt.learning.segment.flow import iou
from skilladapt.learning.segment.train import (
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
    from skilladapt.learning import pipeline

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


# ---- noise-aware change detection: two captures of a real camera never agree bit for bit ------------


def _noisy_depth_pair(seed: int = 0, res: int = 96, dx: int = 0, dy: int = 0):
    """Two depth captures at one gripper pose (a far backdrop whose noise grows with range, a near
    "gripper" in both, an "object" in the first only), with independent ToF-like noise and a few
    dropouts; ``dx``, ``dy`` move the gripper (pixels). Returns (with object, without, true object mask)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:res, 0:res]
    scene = 1.6 + 0.4 * xx / res  # a slanted backdrop, 1.6-2.0 m
    gripper = (np.abs(xx - 30 - dx) < 8) & (yy < 50 + dy)
    obj = (np.abs(yy - 55 - dy) < 5) & (xx > 20 + dx) & (xx < 80 + dx)
    base = np.where(gripper, 0.55, scene)
    with_obj = np.where(obj & ~gripper, 0.6, base)

    def capture(z):
        sigma = 0.001 + 0.0015 * z**2
        out = np.round((z + rng.standard_normal(z.shape) * sigma) / 0.001) * 0.001
        out[rng.random(z.shape) < 0.003] = 0.0  # isolated dropouts
        return out.astype(np.float32)

    return capture(with_obj), capture(base), obj & ~gripper


def test_noise_is_estimated_from_the_data_and_the_depth_change_test_scales_with_it():
    from skilladapt.learning.segment.flow import DEPTH_LEVEL_EDGES, changed, clean_mask, noise_profile, robust_sigma

    rng = np.random.default_rng(1)
    x = rng.normal(0, 2.0, 20000)
    x[:6000] += rng.uniform(30, 200, 6000)  # 30 % gross outliers (moving things)
    assert robust_sigma(x) == pytest.approx(2.0, rel=0.05)
    z = rng.uniform(0.5, 2.5, 40000)
    d = rng.standard_normal(z.size) * (0.001 + 0.0015 * z**2) * np.sqrt(2)
    c, s = noise_profile(z, d, DEPTH_LEVEL_EDGES)
    np.testing.assert_allclose(s, (0.001 + 0.0015 * c**2) * np.sqrt(2), rtol=0.12)
    a, b, truth = _noisy_depth_pair()
    aware = changed(a, b)
    fixed = changed(a, b, noise_aware=False)
    assert aware[~truth].mean() < 0.01  # the backdrop's noise is not change ...
    assert fixed[~truth].mean() > 0.1  # ... as a fixed 1 cm threshold takes it to be at 2 m
    assert aware[truth].mean() > 0.95
    assert iou(clean_mask(aware, 1, 1), truth) > 0.9
    assert iou(clean_mask(fixed, 1, 1), truth) < 0.5


def test_rgb_change_test_absorbs_exposure_drift_and_sensor_noise():
    from skilladapt.learning.segment.flow import changed, clean_mask

    rng = np.random.default_rng(2)
    res = 96
    yy, xx = np.mgrid[0:res, 0:res]
    scene = np.stack([80 + 120 * xx / res, 60 + 150 * yy / res, np.full((res, res), 140.0)], -1)
    obj = (np.abs(yy - 50) < 6) & (np.abs(xx - 48) < 30)
    with_obj = scene.copy()
    with_obj[obj] = (200, 90, 40)

    def capture(img, gain):
        s = img * gain
        return np.clip(np.round(s + rng.standard_normal(s.shape) * np.sqrt(2.25 + 0.05 * s)), 0, 255).astype(np.uint8)

    a = capture(with_obj, np.array([1.03, 1.02, 1.04]))  # brighter exposure and warmer balance ...
    b = capture(scene, np.array([0.97, 0.98, 0.96]))  # ... than the partner's
    aware = changed(a, b)
    assert aware[~obj].mean() < 0.005
    assert changed(a, b, noise_aware=False)[~obj].mean() > 0.01  # the fixed 18 DN takes drift for change
    assert iou(clean_mask(aware, 1, 1), obj) > 0.9


def test_noisy_pairs_give_clean_targets_and_a_changed_scene_is_still_refused():
    """object_masks on independent-noise pairs: the targets are the object and the background
    gate passes; a light change over part of the backdrop (in the object collection only) trips it."""
    from skilladapt.learning.segment.flow import dataset_masks

    n, res = 10, 128
    moves = np.random.default_rng(3).integers(0, 40, (n, 2))  # the robot moves between samples
    pairs = [_noisy_depth_pair(seed=10 + i, res=res, dx=dx, dy=dy) for i, (dx, dy) in enumerate(moves)]

    def samples(depth):
        eye = np.repeat(np.eye(4)[None], n, 0)
        return Samples(None, np.stack(depth), eye, eye.copy(), eye.copy(), np.arange(n), np.arange(n, dtype=float))

    obj, eef = samples([p[0] for p in pairs]), samples([p[1] for p in pairs])
    truth = np.stack([p[2] for p in pairs])
    assert dataset_masks(obj.depth).shape == (n, res, res)
    targets, info = object_masks(obj, None, SegmenterConfig(), eef)
    assert info["paired_fraction"] == 1.0
    assert np.mean([iou(targets[i], truth[i]) for i in range(n)]) > 0.85
    assert info["pair_background_change"] < SegmenterConfig().max_pair_background_change
    check_segmentation({"targets": info}, SegmenterConfig(), "noisy but fine")
    moved = obj.depth.copy()
    moved[:, 100:, :] += 0.05  # the backdrop's lower part 5 cm nearer in the object collection
    _, info2 = object_masks(samples(list(moved)), None, SegmenterConfig(), eef)
    with pytest.raises(SegmentationQualityError, match="light or the background changed"):
        check_segmentation({"targets": info2}, SegmenterConfig(), "changed")

"""Motion masks over a static background, and UNet segmenters trained on them."""

from __future__ import annotations

import numpy as np
import synthetic_rig as sr

from skilladapt.learning.collect import DEFAULT_RANGES, sample_displacement
from skilladapt.learning.segment.flow import dataset_masks, flow_mask, iou, moving_mask
from skilladapt.learning.segment.train import Segmenter, SegmenterConfig, fit_unet


def _frames(n, with_object=True, res=(96, 96), seed=0, noise_std=None, drift=0.0):
    """``noise_std``: the synthetic camera's per-pixel noise (DN; default its own 2); ``drift``: a
    per-capture exposure gain ±drift and white balance ±drift/2 per channel, as a camera's auto
    exposure gives."""
    r, c = sr.make_rig(res, with_object=with_object)
    if noise_std is not None:
        c.scene.noise_std = float(noise_std)
    rng = np.random.default_rng(seed + 100)
    imgs, labels = [], []
    for i in range(n):
        r.move_eef_to(
            sr.DEFAULT_R_WORLD_EEF @ sample_displacement(seed, i, DEFAULT_RANGES, DEFAULT_RANGES.scaled(0.25), 0.35)
        )
        img = c.capture().rgb
        if drift:
            g = 1 + rng.uniform(-drift, drift) + rng.uniform(-drift / 2, drift / 2, 3)
            img = np.clip(np.round(img * g), 0, 255).astype(np.uint8)
        imgs.append(img)
        labels.append(c.last_labels)
    return np.array(imgs), np.array(labels)


def test_motion_masks_find_the_moving_things():
    imgs, labels = _frames(60)
    masks = dataset_masks(imgs)
    ious = [iou(masks[i], labels[i] > 0) for i in range(len(imgs))]
    assert np.mean(ious) > 0.8, np.mean(ious)
    assert np.min(ious) > 0.5


def test_motion_masks_survive_a_noisier_camera_with_exposure_drift():
    """σ = 8 DN per pixel and ±3 % exposure: the change test's thresholds follow the noise it
    estimates from the frames (measured: IoU 0.80 against 0.50 with the noiseless rig's fixed
    18-level threshold)."""
    imgs, labels = _frames(60, noise_std=8.0, drift=0.03)
    masks = dataset_masks(imgs)
    ious = [iou(masks[i], labels[i] > 0) for i in range(len(imgs))]
    assert np.mean(ious) > 0.72, np.mean(ious)
    assert np.min(ious) > 0.5


def test_stage_one_votes_and_pairwise_flow_see_motion():
    imgs, labels = _frames(8)
    m = moving_mask(imgs[0], list(imgs[1:7]))
    assert iou(m, labels[0] > 0) > 0.5
    f = flow_mask(imgs[0], imgs[1])
    assert f[labels[0] > 0].mean() > 3 * f[labels[0] == 0].mean()  # moving pixels stand out
    assert iou(np.zeros((4, 4), bool), np.zeros((4, 4), bool)) == 1.0


def test_segmenter_trained_briefly_beats_a_trivial_mask():
    imgs, labels = _frames(90, with_object=False, res=(48, 48))
    masks = dataset_masks(imgs)
    x = (imgs.astype(np.float32) / 255.0).transpose(0, 3, 1, 2)
    net, stats = fit_unet(
        x[:70],
        masks[:70],
        SegmenterConfig(size=48, widths=(8, 16, 32), steps=120, batch=8, budget_s=20),
        progress=False,
    )
    from skilladapt.learning.modelio import InputSpec

    seg = Segmenter(net, InputSpec("rgb", (48, 48), 48), "eef", "eef", stats)
    pred = seg.predict_small(x[70:]) > 0.5
    truth = labels[70:] == 1
    learned = np.mean([iou(p, t) for p, t in zip(pred, truth, strict=True)])
    prior = masks[:70].mean(0) > 0.5  # the best fixed mask
    trivial = max(np.mean([iou(prior, t) for t in truth]), np.mean([iou(np.ones_like(t), t) for t in truth]))
    assert learned > trivial + 0.15, (learned, trivial)
    assert learned > 0.5

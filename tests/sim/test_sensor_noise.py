"""The camera's noise is a sensor's: RGB noise and drift at the modelled levels, and every camera
(collection, trial, deployment) drawing its own depth and colour noise, reproducibly."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest

from skilladapt.errors import InvalidInputError, ShapeError
from skilladapt.sim import SimCamera, SimRobot, ToFDepthModel, build_world
from skilladapt.sim.camera import stream_seed
from skilladapt.sim.oracle import Oracle
from skilladapt.sim.rgb_sensor import RGBSensorModel, unit_normal_fast
from skilladapt.sim.scene import SceneConfig


def _gains(capture: np.ndarray, ideal: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Per-channel gain of a capture against the ideal render (median ratio on well-exposed pixels)."""
    return np.array([np.median(capture[..., c][ok[..., c]] / ideal[..., c][ok[..., c]]) for c in range(3)])


def test_two_captures_at_one_pose_differ_by_the_modelled_noise(box_world):
    cam = SimCamera(box_world, "rgb", seed=11)
    model = cam.rgb_model
    assert isinstance(model, RGBSensorModel) and model == RGBSensorModel()  # on by default
    ideal = cam.render_rgb().astype(np.float64)
    a, b = (cam.capture().rgb.astype(np.float64) for _ in range(2))
    assert not np.array_equal(a, b)
    ok = (ideal > 30) & (ideal < 200)  # away from clipping
    assert ok[..., 0].sum() > 1000
    ga, gb = _gains(a, ideal, ok), _gains(b, ideal, ok)
    # drift: within exposure ± white balance, and a different draw per capture
    bound = (1 + model.exposure_drift) * (1 + model.wb_drift) - 1 + 0.005
    assert np.abs(ga - 1).max() < bound and np.abs(gb - 1).max() < bound
    assert np.abs(ga - gb).max() > 1e-3
    # noise: the difference of the two gain-matched captures, against the model's prediction
    # (shot + read noise at each capture's signal, plus rounding: 1/12 DN² per capture)
    d = (a - ideal * ga) - (b - ideal * gb)
    pred_var = model.sigma_dn(ideal * ga) ** 2 + model.sigma_dn(ideal * gb) ** 2 + 2 / 12
    ratio = float(np.std(d[ok]) / np.sqrt(np.mean(pred_var[ok])))
    assert 0.9 < ratio < 1.1, ratio
    # and the noise grows with the signal (shot noise): bright pixels noisier than dark ones
    lum = ideal.mean(-1, keepdims=True).repeat(3, -1)
    dark, bright = ok & (lum < np.percentile(lum[ok], 25)), ok & (lum > np.percentile(lum[ok], 75))
    assert np.std(d[bright]) > np.std(d[dark])
    assert np.std(d[bright]) / np.std(d[dark]) == pytest.approx(
        np.sqrt(np.mean(pred_var[bright]) / np.mean(pred_var[dark])), rel=0.15
    )


def test_equal_seeds_give_equal_images_and_the_switches_turn_each_factor_off(box_world):
    a = SimCamera(box_world, "rgbd", seed=5).capture()
    b = SimCamera(box_world, "rgbd", seed=5).capture()
    c = SimCamera(box_world, "rgbd", seed=6).capture()
    np.testing.assert_array_equal(a.rgb, b.rgb)
    np.testing.assert_array_equal(a.depth, b.depth)
    assert not np.array_equal(a.rgb, c.rgb) and not np.array_equal(a.depth, c.depth)
    # colour and depth are separate streams: the depth of an RGB-D camera is the depth camera's
    np.testing.assert_array_equal(a.depth, SimCamera(box_world, "depth", seed=5).capture().depth)
    ideal = SimCamera(box_world, "rgb").render_rgb()
    off = SimCamera(box_world, "rgb", rgb_model=None)
    np.testing.assert_array_equal(off.capture().rgb, ideal)
    no_noise = SimCamera(box_world, "rgb", rgb_model=RGBSensorModel(noise=False)).capture().rgb
    g = no_noise.astype(float)[ideal > 50] / ideal[ideal > 50]
    assert np.abs(g - 1).max() < 0.05 and np.ptp(g) < 0.05  # drift only: a smooth gain, no per-pixel noise
    no_drift = RGBSensorModel(drift=False)
    x = no_drift.apply(np.full((64, 64, 3), 128, np.uint8), np.random.default_rng(0)).astype(float)
    assert abs(x.mean() - 128) < 0.2 and x.std() == pytest.approx(float(no_drift.sigma_dn(128.0)), rel=0.1)


def test_the_scene_switch_gives_the_ideal_render(tools):
    with build_world(SceneConfig(rgb_noise=None), obj=tools.BoxTool()) as world:
        SimRobot(world).teleport_eef_to(world.T_world_ref)
        cam = SimCamera(world, "rgb")
        assert cam.rgb_model is None
        np.testing.assert_array_equal(cam.capture().rgb, cam.capture().rgb)


def test_bad_sensor_arguments(box_world):
    with pytest.raises(InvalidInputError, match="rgb_model"):
        SimCamera(box_world, "rgb", rgb_model="noisy")  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="seed"):
        SimCamera(box_world, "rgb", seed=-1)
    with pytest.raises(InvalidInputError):
        RGBSensorModel(read_noise_dn=-1.0)
    with pytest.raises(InvalidInputError):
        RGBSensorModel(exposure_drift=1.5)
    with pytest.raises(ShapeError):
        RGBSensorModel().apply(np.zeros((8, 8), np.uint8), np.random.default_rng(0))
    with pytest.raises(InvalidInputError):
        stream_seed()


def test_the_fast_normal_is_unit_normal_enough():
    x = unit_normal_fast(np.random.default_rng(0), (400_000,))
    assert abs(float(x.mean())) < 0.01 and float(x.std()) == pytest.approx(1.0, abs=0.01)
    assert 0.60 < float((np.abs(x) < 1).mean()) < 0.72  # normal: 0.683
    assert 0.04 < float((np.abs(x) > 2).mean()) < 0.055  # normal: 0.0455


def test_stream_seeds_are_stable_and_distinct():
    assert stream_seed("collect", "eef", "depth", 0, 0) == stream_seed("collect", "eef", "depth", 0, 0)
    seeds = {
        stream_seed("collect", "eef", "depth", 0, 0),
        stream_seed("collect", "hammer", "depth", 0, 0),
        stream_seed("collect", "eef", "depth", 1, 0),
        stream_seed("calibrate", "hammer", "depth", 0),
        stream_seed("accuracy", "hammer", "depth", 0),
        stream_seed("accuracy", "hammer", "depth", 1),
    }
    assert len(seeds) == 6 and all(0 <= s < 2**64 for s in seeds)
    assert stream_seed("collect", "eef", "depth", 0, 0) == 6556430257058555745  # the same in every process


@pytest.mark.parametrize("independent", [True, False], ids=["independent", "shared-ablation"])
def test_two_collections_cameras_draw_independent_depth_noise(tmp_path, independent):
    """The EEF-only and the object collection at the same poses: their background depth differs by
    the modelled noise (not bit-identical, as when both cameras shared seed 0). The ablation's switch
    (``SceneConfig(independent_depth_noise=False)``) brings the shared stream back: bit-identical."""
    scene = SceneConfig(independent_depth_noise=independent)
    from skilladapt.learning import pipeline
    from skilladapt.learning.dataset import Dataset
    from skilladapt.sim.learning import ensure_datasets, reference_grasp
    from skilladapt.sim.objects import get_object

    cfg = pipeline.preset("tiny")
    cfg = replace(cfg, collect=replace(cfg.collect, n_samples=6, n_eef_samples=6))
    eef_dir, obj_dir = ensure_datasets(
        "hammer", "depth", preset="tiny", root=tmp_path, config=cfg, scene=scene, progress=False
    )
    eef, obj = Dataset.open(eef_dir).load(), Dataset.open(obj_dir).load()
    assert np.allclose(eef.N, obj.N, atol=1e-3)  # the same poses, sample for sample (to the arm's repeatability)

    model = ToFDepthModel()  # the camera's default depth model
    with build_world(scene, obj=get_object("hammer"), T_eef_obj=reference_grasp("hammer")) as world:
        robot = SimRobot(world)
        cam = SimCamera(world, "depth", depth_model=None)
        oracle = Oracle(world, cam)
        ratios, identical = [], []
        for i in range(len(obj)):
            robot.teleport_eef_to(obj.T_world_eef[i])
            m = oracle.masks()
            near = cv2.dilate((m["robot"] | m["object"]).astype(np.uint8), np.ones((15, 15), np.uint8)).astype(bool)
            z = cam.render_depth_true()
            zmax = cv2.dilate(z, np.ones((3, 3), np.uint8))
            zmin = cv2.erode(z, np.ones((3, 3), np.uint8))
            bg = ~near & (z > 0) & (zmax - zmin < model.edge_threshold_m) & (eef.depth[i] > 0) & (obj.depth[i] > 0)
            assert bg.sum() > 1000
            d = (obj.depth[i] - eef.depth[i])[bg].astype(np.float64)
            sigma = model.noise_base_m + model.noise_quad_m * z[bg].astype(np.float64) ** 2
            pred_px = np.sqrt(2 * sigma**2 + 2 * model.quantization_m**2 / 12)
            core = np.abs(d) < 6 * pred_px  # not what else moved (the arm's other links may differ)
            assert core.mean() > 0.97
            ratios.append(float(np.std(d[core]) / np.sqrt(np.mean(pred_px[core] ** 2))))
            identical.append(float((d == 0).mean()))
    if independent:
        assert 0.85 < np.mean(ratios) < 1.15, ratios
        assert max(identical) < 0.5, identical  # with a shared stream: 99 % of them
    else:
        assert min(identical) > 0.9, identical


def test_shared_depth_noise_ablation_shares_depth_only_and_keys_its_own_caches(box_world):
    """Under ``independent_depth_noise=False`` two cameras of any seeds draw the same depth noise
    but their own colour noise; the switch enters the scene's fingerprint only when off."""
    from skilladapt.sim.learning import scene_fingerprint

    shared = SceneConfig(independent_depth_noise=False)
    with build_world(shared) as world:
        a, b = SimCamera(world, "rgbd", seed=5).capture(), SimCamera(world, "rgbd", seed=6).capture()
    np.testing.assert_array_equal(a.depth, b.depth)
    assert not np.array_equal(a.rgb, b.rgb)
    c, d = SimCamera(box_world, "rgbd", seed=5).capture(), SimCamera(box_world, "rgbd", seed=6).capture()
    assert not np.array_equal(c.depth, d.depth)  # the default: each its own
    assert scene_fingerprint(shared) != scene_fingerprint(SceneConfig())


def test_a_switch_marked_so_leaves_the_fingerprint_alone_at_its_default():
    """Adding a field marked ``FINGERPRINT_OMIT_DEFAULT`` keeps every cache key (the scenes of
    before the field hash the same), and setting it away from its default changes the key."""
    from dataclasses import dataclass, field

    from skilladapt.sim.learning import _fingerprint
    from skilladapt.sim.scene_config import FINGERPRINT_OMIT_DEFAULT

    @dataclass(frozen=True)
    class Before:
        x: int = 1

    @dataclass(frozen=True)
    class After:
        x: int = 1
        y: bool = field(default=True, metadata={FINGERPRINT_OMIT_DEFAULT: True})
        z: tuple[int, ...] = field(default_factory=lambda: (1, 2), metadata={FINGERPRINT_OMIT_DEFAULT: True})

    assert _fingerprint(After()) == _fingerprint(Before())
    assert _fingerprint(After(y=False)) != _fingerprint(Before())
    assert _fingerprint(After(z=(3,))) != _fingerprint(Before())
    assert _fingerprint(After(x=2)) == _fingerprint(Before(x=2)) != _fingerprint(Before())

"""SimCamera: the Camera protocol, modalities, and the time-of-flight depth model per surface kind."""

from __future__ import annotations

import numpy as np
import pytest

from skilladapt.errors import InvalidInputError
from skilladapt.protocols import Camera, Frame
from skilladapt.sim import SimCamera, SimRobot, ToFDepthModel, build_world, randomize_appearance
from skilladapt.sim.oracle import Oracle


def test_is_a_camera_with_each_modality(box_world):
    for modality, has_rgb, has_depth in [("rgb", True, False), ("depth", False, True), ("rgbd", True, True)]:
        cam = SimCamera(box_world, modality, resolution=(48, 64))
        assert isinstance(cam, Camera)
        assert cam.resolution == (48, 64)
        f = cam.capture()
        assert isinstance(f, Frame)
        assert f.shape == (48, 64)
        assert (f.rgb is not None) == has_rgb and (f.depth is not None) == has_depth
        if has_rgb:
            assert f.rgb.dtype == np.uint8 and f.rgb.shape == (48, 64, 3)
        if has_depth:
            assert f.depth.dtype == np.float32 and f.depth.shape == (48, 64)
            assert (f.depth >= 0).all() and (f.depth > 0).mean() > 0.5
        assert f.timestamp == pytest.approx(box_world.data.time)


def test_bad_arguments(box_world):
    with pytest.raises(InvalidInputError):
        SimCamera(box_world, "thermal")  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="offscreen"):
        SimCamera(box_world, "rgb", resolution=(2000, 2000))


def _object_depth_stats(world, seed=0):
    cam = SimCamera(world, "depth", seed=seed)
    oracle = Oracle(world, cam)
    true = cam.render_depth_true()
    mask = oracle.masks()["object"]
    # interior pixels only (away from the object's silhouette, where flying pixels belong)
    import cv2

    interior = cv2.erode(mask.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    meas = cam.capture().depth
    err = np.abs(meas - true)[interior]
    missing = meas[interior] == 0
    bad = missing | (err > 0.01)
    return interior.sum(), float(np.median(err[~missing])) if (~missing).any() else np.inf, missing.mean(), bad.mean()


def test_depth_accurate_on_matte(box_world):
    n, med, missing, bad = _object_depth_stats(box_world)
    assert n > 200
    assert med < 0.003  # ~1 mm noise + 1 mm quantisation at ~0.6 m
    assert missing < 0.05 and bad < 0.05


@pytest.mark.parametrize("surface", ["specular", "transparent"])
def test_depth_missing_or_wrong_on_metal_and_glass(tools, surface):
    with build_world(obj=tools.BoxTool(surface=surface)) as world:
        SimRobot(world).teleport_eef_to(world.T_world_ref)
        n, _, missing, bad = _object_depth_stats(world)
        assert n > 200
        assert missing > 0.2  # holes
        assert bad > 0.8  # and what is returned is mostly wrong (multipath / seen through)
        # RGB still shows the object
        rgb = SimCamera(world, "rgb").capture().rgb
        mask = Oracle(world).masks()["object"]
        assert rgb[mask].std() > 1 or np.abs(rgb[mask].mean(0) - rgb[~mask].mean(0)).max() > 5


def test_depth_noise_is_seeded(box_world):
    a = SimCamera(box_world, "depth", seed=3).capture().depth
    b = SimCamera(box_world, "depth", seed=3).capture().depth
    c = SimCamera(box_world, "depth", seed=4).capture().depth
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_ideal_depth_and_noise_grows_with_range():
    ideal = np.full((64, 64), 0.5, np.float32)
    m = ToFDepthModel(quantization_m=0.0)
    rng = np.random.default_rng(0)
    near = m.apply(ideal, None, rng)
    far = m.apply(ideal * 4, None, rng)
    assert np.std(far) > 2 * np.std(near)
    q = ToFDepthModel().apply(ideal + 0.00037, None, rng)
    np.testing.assert_allclose(np.round(q[q > 0] / 0.001) * 0.001, q[q > 0], atol=1e-6)  # mm steps
    assert (ToFDepthModel().apply(np.full((8, 8), 5.0), None, rng) == 0).all()  # out of range
    step = np.full((32, 32), 0.6, np.float32)
    step[:, 16:] = 1.2
    edges_only = ToFDepthModel(noise_base_m=0, noise_quad_m=0, flying_pixel_prob=1.0, edge_dropout_prob=0)
    out = edges_only.apply(step, None, rng)
    between = (out > 0.62) & (out < 1.18)
    assert between[:, 15:17].any() and not between[:, :14].any()  # flying pixels only at the edge


def test_ideal_depth_camera(box_world):
    cam = SimCamera(box_world, "depth", depth_model=None)
    np.testing.assert_array_equal(cam.capture().depth, cam.render_depth_true())


def test_appearance_variation_is_seeded_and_reversible(fresh_box_world):
    world = fresh_box_world  # the ideal render: the sensor's own noise is tests/sim/test_sensor_noise.py's
    cam = SimCamera(world, "rgb", resolution=(48, 48))
    base = cam.render_rgb()
    randomize_appearance(world, np.random.default_rng(0))
    a = cam.render_rgb()
    randomize_appearance(world, np.random.default_rng(0))
    np.testing.assert_array_equal(cam.render_rgb(), a)
    assert np.abs(a.astype(int) - base).mean() > 1
    world.reset_appearance()
    np.testing.assert_array_equal(cam.render_rgb(), base)

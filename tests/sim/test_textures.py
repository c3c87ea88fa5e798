"""Procedural textures: deterministic, colour-preserving, switchable, and they give feature matching
something to match (SIFT between two renders of an object at nearby poses)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from skilladapt.baselines.registration import correspondence_registration, depth_to_cloud, lift, match_features
from skilladapt.errors import InvalidInputError, ShapeError
from skilladapt.geometry import se3
from skilladapt.sim.camera import SimCamera
from skilladapt.sim.objects import OBJECTS, get_object
from skilladapt.sim.oracle import Oracle
from skilladapt.sim.robot import reference_posture
from skilladapt.sim.scene import SceneConfig, build_world
from skilladapt.sim.textures import KINDS, Finish, add_rgb_texture, cluttered_backdrop, object_texture, part_texture

#: a small grasp change: 3 mm / 2 mm and ~3.5 degrees (EEF frame)
NEARBY = se3.exp(np.array([0.003, 0.0, 0.002, 0.02, -0.03, 0.05]))


@pytest.mark.parametrize("kind", KINDS)
def test_texture_keeps_the_mean_colour_and_is_deterministic(kind):
    for rgb in ((0.72, 0.52, 0.3), (0.12, 0.3, 0.75), (0.25, 0.25, 0.28)):
        fin = Finish(kind, label="FORGE 16oz")
        img = object_texture(fin, rgb, (64, 256), key="hammer_handle")
        assert img.shape == (64, 256, 3) and img.dtype == np.uint8
        np.testing.assert_allclose(img.reshape(-1, 3).mean(axis=0) / 255.0, rgb, atol=2.0 / 255)
        np.testing.assert_array_equal(img, object_texture(fin, rgb, (64, 256), key="hammer_handle"))
        assert not np.array_equal(img, object_texture(fin, rgb, (64, 256), key="hammer_grip"))
        if kind != "glass":  # the glass is deliberately near-uniform
            assert img.astype(float).std(axis=(0, 1)).max() > 8.0, "no visible pattern"


def test_layouts_follow_the_primitive():
    fin = Finish("plastic", label="SL 6x150")
    box = part_texture(fin, "box", (0.14, 0.014, 0.011), (0.8, 0.1, 0.1))
    cyl = part_texture(fin, "cylinder", (0.014, 0.05), (0.8, 0.1, 0.1))
    assert box.shape[1] > box.shape[0]  # along the box's x
    assert cyl.shape[0] > cyl.shape[1]  # MuJoCo: rows along a cylinder's axis, columns around it


def test_bad_input_is_a_typed_error():
    with pytest.raises(InvalidInputError, match="kind"):
        Finish("marble")  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="rgb"):
        object_texture(Finish("wood"), (1.2, 0.0, 0.0), (32, 32))
    with pytest.raises(ShapeError):
        object_texture(Finish("wood"), (0.5, 0.5, 0.5), (4, 32))
    with pytest.raises(ShapeError):
        add_rgb_texture(mujoco.MjSpec(), "t", np.zeros((8, 8), np.uint8))
    with pytest.raises(InvalidInputError, match="backdrop"):
        build_world(SceneConfig(backdrop="wallpaper"))


def test_the_switch_turns_textures_off():
    hammer = get_object("hammer")
    textured_parts = {f"hammer_{p.name}_tex" for p in hammer.parts if p.finish is not None}
    assert len(textured_parts) >= 4
    for on in (True, False):
        spec = mujoco.MjSpec()
        hammer.add_to_body(spec.worldbody.add_body(name="object"), spec, textured=on)
        model = spec.compile()
        names = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TEXTURE, i) for i in range(model.ntex)}
        assert names == (textured_parts if on else set())
        for p in hammer.parts:  # plain: the material carries the part's colour; textured: white x texture
            mat = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MATERIAL, hammer.part_material_name(p))
            want = (1.0, 1.0, 1.0, p.rgba[3]) if on and p.finish is not None else p.rgba
            np.testing.assert_allclose(model.mat_rgba[mat], want, atol=1e-6)


def _render(name: str, textured: bool) -> dict[str, object]:
    """Two renders of ``name`` (reference pose, then a nearby grasp), masks, true depth and motion."""
    w = build_world(SceneConfig(object_textures=textured), OBJECTS[name])
    try:
        w.set_arm_qpos(reference_posture(w))
        cam = SimCamera(w, "rgb")
        oracle = Oracle(w, cam)
        K, T_world_cam = oracle.K(), oracle.T_world_cam()
        rgb0, seg0, z0, T0 = (
            cam.render_rgb().copy(),
            cam.render_segmentation(),
            cam.render_depth_true(),
            w.object_pose(),
        )
        zs0 = cam.render_depth()  # as the time-of-flight sensor model reports it (noisy)
        w.set_grasp(NEARBY, validate=False)
        rgb1, seg1, T1 = cam.render_rgb().copy(), cam.render_segmentation(), w.object_pose()
        z1, zs1 = cam.render_depth_true(), cam.render_depth()
        parts = {}
        for g in w.object_geoms:
            px = seg0 == g
            if px.sum() > 30:
                parts[mujoco.mj_id2name(w.model, mujoco.mjtObj.mjOBJ_GEOM, int(g))] = rgb0[px].mean(axis=0)
        T_cam = se3.inverse(T_world_cam) @ T1 @ se3.inverse(T0) @ T_world_cam  # object motion, camera frame
        return {
            "rgb": (rgb0, rgb1),
            "mask": (np.isin(seg0, w.object_geoms), np.isin(seg1, w.object_geoms)),
            "z0": z0,
            "z1": z1,
            "sensor_depth": (zs0, zs1),
            "K": K,
            "T_cam": T_cam,
            "parts": parts,
        }
    finally:
        w.close()


def _correct_matches(r: dict[str, object]) -> int:
    """SIFT matches (the correspondence baseline's matcher) that agree with the true motion to 2 px."""
    pa, pb = match_features(*r["rgb"], *r["mask"])  # type: ignore[misc]
    P, ok = lift(pa, r["z0"], r["K"])  # type: ignore[arg-type]
    q = se3.transform_points(r["T_cam"], P) @ np.asarray(r["K"]).T  # type: ignore[arg-type]
    uv = q[:, :2] / np.maximum(q[:, 2:3], 1e-9)
    return int((ok & (np.linalg.norm(uv - pb, axis=1) < 2.0)).sum())


@pytest.fixture(scope="module")
def renders():
    # the three objects that fill the most of the 256² frame at the reference pose; the flat spoon
    # and wrench are seen nearly edge-on there and gain little (measured: 2 -> 1-4, 9 -> 4-6)
    return {(n, t): _render(n, t) for n in ("hammer", "bread", "peg", "screwdriver") for t in (False, True)}


def test_textured_objects_give_sift_something_to_match(renders):
    plain = {n: _correct_matches(renders[(n, False)]) for n in ("hammer", "bread", "peg")}
    textured = {n: _correct_matches(renders[(n, True)]) for n in ("hammer", "bread", "peg")}
    # measured at 256²: plain 16 / 9 / 9, textured 33-39 / 37 / 21-23
    assert sum(textured.values()) >= 2 * sum(plain.values()), (plain, textured)
    assert min(textured.values()) >= 15, textured


def test_textured_parts_keep_their_plain_mean_colour(renders):
    for n in ("hammer", "bread", "peg"):
        plain, textured = renders[(n, False)]["parts"], renders[(n, True)]["parts"]
        for part, rgb in plain.items():  # type: ignore[union-attr]
            # within 14/255 per channel as rendered (the print covers more of the visible face than
            # of the whole texture; measured: <= 11)
            assert np.abs(textured[part] - rgb).max() <= 14.0, (part, rgb, textured[part])  # type: ignore[index]


@pytest.mark.parametrize("name", ["hammer", "bread", "peg", "screwdriver"])
def test_correspondence_baseline_recovers_the_motion_of_a_textured_object(renders, name):
    """The known motion between the two renders, from SIFT + depth + RANSAC/SVD: the error is measured
    at the object's own points (mean / max displacement, mm). Measured with ideal depth: mean 0.29-0.50,
    max 0.52-1.24; with the time-of-flight model's depth: mean 0.70-1.82, max 1.97-5.24. (Plain, the
    screwdriver gives too few matches to try.)"""
    r = renders[(name, True)]
    P = depth_to_cloud(r["z0"], r["K"], r["mask"][0]).points
    for depths, tol_mean, tol_max in (((r["z0"], r["z1"]), 1.0, 2.5), (r["sensor_depth"], 3.0, 8.0)):
        T, inliers = correspondence_registration(
            r["rgb"][0],
            depths[0],
            r["mask"][0],
            r["rgb"][1],
            depths[1],
            r["mask"][1],
            r["K"],
            rng=np.random.default_rng(0),
        )
        err_mm = 1e3 * np.linalg.norm(se3.transform_points(T, P) - se3.transform_points(r["T_cam"], P), axis=1)
        assert inliers >= 10
        assert err_mm.mean() < tol_mean and err_mm.max() < tol_max, (err_mm.mean(), err_mm.max(), inliers)


def test_cluttered_backdrop_is_deterministic_per_seed_and_keeps_the_mean():
    rgb = (0.55, 0.6, 0.65, 1.0)
    a, b = cluttered_backdrop(0, rgb, 512), cluttered_backdrop(1, rgb, 512)
    np.testing.assert_array_equal(a, cluttered_backdrop(0, rgb, 512))
    assert np.abs(a.astype(int) - b.astype(int)).mean() > 10
    np.testing.assert_allclose(a.reshape(-1, 3).mean(axis=0) / 255.0, rgb[:3], atol=2.0 / 255)
    stds = []
    for backdrop in ("plain", "cluttered"):
        with build_world(SceneConfig(backdrop=backdrop)) as w:
            w.set_arm_qpos(reference_posture(w))
            cam = SimCamera(w, "rgb")
            seg = cam.render_segmentation()
            bg = seg == mujoco.mj_name2id(w.model, mujoco.mjtObj.mjOBJ_GEOM, "backdrop")
            assert bg.mean() > 0.3
            stds.append(float(cam.render_rgb()[bg].astype(float).std(axis=0).mean()))
    assert stds[1] > 3 * stds[0] + 10, stds

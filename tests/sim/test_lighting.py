"""Shadows and lighting: shadows on by default and visible; a seeded lighting draw within its declared
ranges; a deployment scene lit differently from its collection; equal draws render identically."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from skilladapt.errors import InvalidInputError
from skilladapt.sim import CameraConfig, SceneConfig, SimCamera, SimRobot, build_world, randomize_appearance
from skilladapt.sim.scene import (
    LightDraw,
    LightingConfig,
    apply_lighting,
    colour_temperature_rgb,
    deployment_scene,
    light_values,
)

RES = (96, 96)


def _geom(world, name: str) -> int:
    return int(mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_GEOM, name))


def _light(world, name: str) -> int:
    return int(mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_LIGHT, name))


def _render(scene: SceneConfig, obj=None) -> tuple[np.ndarray, np.ndarray]:
    """RGB render (the renderer's output, no sensor noise) at the reference pose and the backdrop's mask."""
    with build_world(scene, obj=obj) as world:
        SimRobot(world).teleport_eef_to(world.T_world_ref)
        cam = SimCamera(world, "rgb", resolution=RES)
        return cam.render_rgb().astype(int), cam.render_segmentation() == _geom(world, "backdrop")


# ---- shadows ---------------------------------------------------------------------------------


def test_shadows_on_by_default_with_the_declared_set_up():
    with build_world() as world:
        m = world.model
        assert m.light_castshadow[_light(world, "key")] == 1
        assert m.light_castshadow[_light(world, "fill")] == 0
        assert m.vis.quality.shadowsize == LightingConfig().shadow_map_size == 512
    with build_world(SceneConfig(shadows=False)) as world:
        assert not world.model.light_castshadow.any()
    two = SceneConfig(lighting=LightingConfig(shadow_lights=2, shadow_map_size=1024))
    with build_world(two) as world:
        assert world.model.light_castshadow.all() and world.model.vis.quality.shadowsize == 1024


def test_the_held_object_casts_a_visible_shadow_on_the_table_below(tools):
    """A camera looking at the table under the reference pose: with shadows, table pixels are darker
    with the tool held than with the gripper empty (its shadow); without shadows, none are."""
    cam = CameraConfig(pos=(0.35, -0.55, 1.25), lookat=(0.62, 0.05, 0.8), resolution=RES)
    darker = {}
    for shadows in (True, False):
        scene = SceneConfig(camera=cam, shadows=shadows)
        with build_world(scene) as w:
            table = SimCamera(w, "rgb").render_segmentation() == _geom(w, "table")
        empty, _ = _render(scene)
        held, _ = _render(scene, tools.BoxTool())
        darker[shadows] = int((((empty - held).sum(-1) > 30) & table).sum())
    assert darker[True] > 60, darker  # measured: 162 px at 96²
    assert darker[False] == 0, darker


def test_shadows_only_darken_and_the_fingers_shade_the_handle(box_world):
    """Default view: switching the key light's shadow off brightens the handle where the fingers
    shade it, and (up to a few edge pixels) nowhere does a shadow add light."""
    cam = SimCamera(box_world, "rgb", resolution=RES)
    key = _light(box_world, "key")
    on = cam.render_rgb().astype(int)
    box_world.model.light_castshadow[key] = 0
    try:
        off = cam.render_rgb().astype(int)
    finally:
        box_world.model.light_castshadow[key] = 1
    obj = np.isin(cam.render_segmentation(), box_world.object_geoms)
    drop = (off - on).sum(-1)
    assert (drop[obj] > 30).mean() > 0.04, (drop[obj] > 30).mean()  # measured: 11 % of the tool's pixels
    assert (drop < -6).mean() < 2e-3, (drop < -6).sum()  # a few edge pixels rasterise differently


# ---- the lighting draw -----------------------------------------------------------------------


def test_draws_stay_within_the_declared_ranges():
    L = LightingConfig()
    scene = SceneConfig()
    nominal = light_values(scene, LightDraw(colour_temperature_k=L.white_point_k))
    d0 = nominal["key_dir"]
    aim = nominal["key_pos"] + d0 * (nominal["key_pos"][2] - scene.T_world_ref[2, 3]) / -d0[2]
    tilts, temps = [], []
    for k in range(300):
        draw = replace(L, draw=k).resolve()
        assert L.key_intensity_range[0] <= draw.key_intensity <= L.key_intensity_range[1]
        assert L.colour_temperature_range_k[0] <= draw.colour_temperature_k <= L.colour_temperature_range_k[1]
        assert L.ambient_range[0] <= draw.ambient <= L.ambient_range[1]
        v = light_values(scene, draw)
        # the lamp moves about its aim point: its direction turns by the tilt, its beam still hits the aim
        tilt = np.degrees(np.arccos(np.clip(v["key_dir"] @ d0, -1, 1)))
        assert tilt <= L.key_tilt_max_deg + 1e-9 and tilt == pytest.approx(draw.key_tilt_deg, abs=1e-6)
        to_aim = aim - v["key_pos"]
        np.testing.assert_allclose(np.cross(to_aim / np.linalg.norm(to_aim), v["key_dir"]), 0, atol=1e-9)
        np.testing.assert_allclose(v["key_diffuse"].max(), 0.6 * draw.key_intensity, rtol=1e-9)
        tilts.append(tilt)
        temps.append(draw.colour_temperature_k)
    # and they fill the ranges (not a constant): tilts reach past 10°, temperatures both sides of the white point
    assert max(tilts) > 10.0 and min(temps) < 4300 and max(temps) > 6200
    assert replace(L, draw=7).resolve() == replace(L, draw=7).resolve()
    assert replace(L, draw=7).resolve() != replace(L, draw=8).resolve()


def test_nominal_lighting_and_colour_temperature():
    assert LightingConfig().resolve() == LightDraw(colour_temperature_k=LightingConfig().white_point_k)
    np.testing.assert_allclose(colour_temperature_rgb(5250.0, 5250.0), [1.0, 1.0, 1.0])
    warm, cool = colour_temperature_rgb(4000.0, 5250.0), colour_temperature_rgb(6500.0, 5250.0)
    assert warm[0] == 1.0 and warm[2] < 0.85 and cool[2] == 1.0 and cool[0] < 0.9
    with pytest.raises(InvalidInputError, match="temperature_k"):
        colour_temperature_rgb(500.0)


@pytest.mark.parametrize(
    "bad",
    [
        dict(key_intensity_range=(1.2, 0.8)),
        dict(key_tilt_max_deg=95.0),
        dict(colour_temperature_range_k=(300.0, 6500.0)),
        dict(shadow_map_size=0),
        dict(shadow_lights=3),
        dict(draw=-1),
        dict(draw=1.5),
    ],
)
def test_bad_lighting_configs_are_refused(bad):
    with pytest.raises(InvalidInputError, match="LightingConfig"):
        LightingConfig(**bad)


# ---- collection vs deployment ----------------------------------------------------------------


def test_deployment_scene_draws_a_different_lighting_and_can_be_switched_off():
    scene = SceneConfig()
    draws = {deployment_scene(scene, t).lighting.draw for t in range(50)}
    assert None not in draws and len(draws) == 50
    d = deployment_scene(scene, 3)
    assert d == deployment_scene(scene, 3) and replace(d, lighting=scene.lighting) == scene
    # a collection whose draw is exactly the one a trial would derive still gets a different one
    clash = replace(scene, lighting=replace(scene.lighting, draw=d.lighting.draw))
    assert deployment_scene(clash, 3).lighting.draw != clash.lighting.draw
    off = replace(scene, lighting=replace(scene.lighting, change_at_deployment=False))
    assert deployment_scene(off, 3) is off
    with pytest.raises(InvalidInputError, match="trial_seed"):
        deployment_scene(scene, -1)


def test_deployment_lighting_renders_differently_and_equal_draws_identically():
    collection = SceneConfig()
    base, backdrop = _render(collection)
    np.testing.assert_array_equal(_render(collection)[0], base)  # the same draw: the same image
    diffs = []
    for trial in range(3):
        dep = deployment_scene(collection, trial)
        img, _ = _render(dep)
        diffs.append(float(np.abs(img - base)[backdrop].mean()))
        np.testing.assert_array_equal(_render(dep)[0], img)
    # measured: 13.9, 15.7, 20.8 grey levels on the backdrop
    assert min(diffs) > 3.0, diffs
    # two collection draws differ from each other just the same
    a, _ = _render(replace(collection, lighting=replace(collection.lighting, draw=1)))
    b, _ = _render(replace(collection, lighting=replace(collection.lighting, draw=2)))
    assert np.abs(a - b)[backdrop].mean() > 3.0  # measured: 12.5


def test_run_time_lighting_matches_a_built_draw_and_resets(fresh_box_world, tools):
    """apply_lighting (what randomize_appearance uses) sets exactly what build_world gives a drawn scene."""
    world = fresh_box_world
    cam = SimCamera(world, "rgb", resolution=RES)
    base = cam.render_rgb()
    drawn = replace(world.config, lighting=replace(world.config.lighting, draw=11))
    apply_lighting(world, drawn.lighting.resolve())
    at_run_time = cam.render_rgb()
    with build_world(drawn, obj=tools.BoxTool()) as w2:
        w2.set_arm_qpos(world.arm_qpos)
        np.testing.assert_allclose(w2.eef_pose(), world.eef_pose(), atol=1e-9)
        built = SimCamera(w2, "rgb", resolution=RES).render_rgb()
    assert np.abs(at_run_time.astype(int) - built).max() <= 1
    assert np.abs(at_run_time.astype(int) - base).mean() > 1.0
    world.reset_appearance()
    np.testing.assert_array_equal(cam.render_rgb(), base)
    randomize_appearance(world, np.random.default_rng(4), strength=0.0)  # no variation: only the reset
    np.testing.assert_array_equal(cam.render_rgb(), base)


def test_sim_bench_reports_the_shadow_costs_and_collection_rates(tmp_path):
    """``python -m skilladapt.sim.bench`` (tiny settings): every shadow set-up timed, the chosen one
    and the shadowless one named, collection measured with and without shadows, the JSON written."""
    import json

    from skilladapt.sim import bench

    out = tmp_path / "results" / "sim_bench.json"
    assert bench.main(["--resolution", "32", "32", "--samples", "3", "--frames", "1", "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    table = res["shadow_table"]
    assert len(table) == 1 + len(bench.SHADOW_MAP_SIZES) * len(bench.SHADOW_LIGHTS)
    assert {(r["shadow_map_size"], r["shadow_lights"]) for r in table if r["shadows"]} == {
        (s, n) for s in bench.SHADOW_MAP_SIZES for n in bench.SHADOW_LIGHTS
    }
    assert all(r["rgb_ms"] > 0 for r in table)
    assert res["shadow_set_up"] == {"shadows": True, "shadow_map_size": 512, "shadow_lights": 1}
    assert res["rgb_ms"] == next(r["rgb_ms"] for r in table if (r["shadow_map_size"], r["shadow_lights"]) == (512, 1))
    for key in ("collect", "collect_no_shadows"):
        assert res[key]["samples"] == 3 and res[key]["samples_per_s"] > 0
    assert res["collection_samples_per_s"] > 0 and res["collection_no_shadows_samples_per_s"] > 0

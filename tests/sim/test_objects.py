"""The paper's objects: build, compile, sensible masses, frames and named points; registry errors."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from skilladapt.errors import UnknownObjectError
from skilladapt.sim.objects import OBJECTS, ObjectModel, get_object

NAMES = ("peg", "hammer", "screwdriver", "bread", "spoon", "wrench", "glass")


def test_registry_has_the_papers_objects():
    assert set(NAMES) == set(OBJECTS)
    assert get_object("hammer") is OBJECTS["hammer"]


def test_unknown_object_lists_known_names():
    with pytest.raises(UnknownObjectError) as exc:
        get_object("chisel")
    msg = str(exc.value)
    assert "chisel" in msg and all(n in msg for n in NAMES)
    with pytest.raises(KeyError):  # also a KeyError for generic handlers
        get_object("chisel")


@pytest.mark.parametrize("name", NAMES)
def test_object_compiles_standalone_with_sensible_mass(name):
    obj = get_object(name)
    model = obj.standalone_spec().compile()
    assert model.ngeom == len(obj.parts)
    mass = obj.mass_kg()
    assert 0.02 < mass < 0.6, f"{name} weighs {mass} kg"
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    assert np.all(model.body_inertia[body] > 0)
    # every geom is named <object>_<part> and the collision geometry is convex primitives
    for g in range(model.ngeom):
        gname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
        assert gname.startswith(f"{name}_")
        assert model.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH
    # it falls under gravity and stays finite (a smoke test of the inertia)
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=50)
    assert np.isfinite(data.qpos).all()


@pytest.mark.parametrize("name", NAMES)
def test_object_attributes(name):
    obj = get_object(name)
    assert isinstance(obj, ObjectModel)
    assert obj.surface in ("matte", "specular", "transparent")
    assert 0.0075 <= obj.grasp_half_width_m <= 0.03  # within the Rethink gripper's travel
    assert 0.0 < obj.grasp_slide_range_m <= 0.1
    if obj.symmetry_axis is not None:
        assert np.isclose(np.linalg.norm(obj.symmetry_axis), 1.0)
    assert obj.points, "every object names at least one functional point"
    for p in obj.points.values():
        assert p.shape == (3,) and not p.flags.writeable
        assert p[0] > 0.0 or np.allclose(p[0], -np.abs(p[0]))  # finite, in O
    with pytest.raises(UnknownObjectError):
        obj.point("nope")


def test_surfaces_match_the_paper():
    assert get_object("spoon").surface == "specular"
    glass = get_object("glass")
    assert glass.surface == "transparent"
    assert all(p.rgba[3] < 1.0 for p in glass.parts)
    assert np.allclose(glass.symmetry_axis, [1.0, 0.0, 0.0])
    for n in ("peg", "hammer", "screwdriver", "bread", "wrench"):
        assert get_object(n).surface == "matte"


def test_functional_ends_lie_along_plus_x():
    # O x runs from the grasp point towards the functional end
    assert get_object("peg").point("tip")[0] > 0.05
    assert get_object("hammer").point("head_face")[0] > 0.1
    assert get_object("screwdriver").point("tip")[0] > 0.15
    assert get_object("spoon").point("bowl")[0] > 0.05
    assert get_object("bread").point("far_end")[0] > 0.05
    assert get_object("wrench").point("jaw_centre")[0] > 0.1
    assert get_object("glass").point("rim")[0] > 0.1 > get_object("glass").point("foot")[0]


def test_grasp_width_matches_the_geometry():
    # half the thickness across the fingers (O y) at the grasp point = the collision geometry there
    for name in NAMES:
        obj = get_object(name)
        spec = obj.standalone_spec(free=False)
        model = spec.compile()
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        # cast a ray along -y from outside towards the grasp point (origin of O, body at z = 0.5)
        geomid = np.zeros(1, dtype=np.int32)
        origin = np.array([0.0, 0.2, 0.5])
        dist = mujoco.mj_ray(model, data, origin, np.array([0.0, -1.0, 0.0]), None, 1, -1, geomid)
        assert dist > 0
        assert abs((0.2 - dist) - obj.grasp_half_width_m) < 1e-3, name


def test_add_to_body_into_a_scene_spec_uses_scene_materials():
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="object")
    spoon = get_object("spoon")
    spoon.add_to_body(body, spec)
    model = spec.compile()
    metal = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MATERIAL, "sa_metal")
    assert metal >= 0
    for g in range(model.ngeom):  # each part's own material, with the metal's optics
        mat = model.geom_matid[g]
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_MATERIAL, int(mat))
        assert name == f"{mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)}_mat"
        for field in ("mat_specular", "mat_shininess", "mat_reflectance"):
            assert getattr(model, field)[mat] == pytest.approx(getattr(model, field)[metal])


def test_add_assets_twice_is_harmless_and_build_world_honours_the_switch():
    from skilladapt.sim.scene import SceneConfig, build_world

    spec = mujoco.MjSpec()
    hammer = get_object("hammer")
    hammer.add_assets(spec)
    hammer.add_assets(spec, textured=False)  # already there: left alone
    hammer.add_to_body(spec.worldbody.add_body(name="object"))
    assert spec.compile().ntex == sum(p.finish is not None for p in hammer.parts)
    for on in (True, False):
        with build_world(SceneConfig(object_textures=on), hammer) as world:
            tex = [mujoco.mj_id2name(world.model, mujoco.mjtObj.mjOBJ_TEXTURE, i) for i in range(world.model.ntex)]
            assert any(t.startswith("hammer_") for t in tex) == on

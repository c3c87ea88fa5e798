"""Grasps: set at run time, fingers closed without penetration, invalid grasps rejected, sampling."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.sim import GraspSampler, build_world, check_grasp, get_grasp, set_grasp
from skilladapt.sim.grasp import grasp_geometry


def _pad_gaps(world):
    d = world.data
    m = world.model
    return [min(mujoco.mj_geomDistance(m, d, int(p), int(g), 0.05, None) for g in world.object_geoms)
            for p in world.finger_pad_geoms]


def test_fingers_close_on_the_handle(fresh_box_world):
    world = fresh_box_world
    gaps = _pad_gaps(world)
    assert max(abs(g) for g in gaps) < 2e-4  # touching, not penetrating
    # a grasp rotated about the closing axis: the fingers still touch
    G = se3.make(se3.so3_exp([0.0, -0.5, 0.0]), [0.0, 0.0, 0.0])
    world.set_grasp(G)
    assert max(abs(g) for g in _pad_gaps(world)) < 2e-4
    np.testing.assert_allclose(get_grasp(world), G, atol=1e-9)


def test_round_handle_any_roll(rod_world):
    world = rod_world
    G = se3.make(se3.so3_exp([1.1, 0.0, 0.0]), [0.0, 0.0, 0.0]) @ se3.make(np.eye(3), [0.04, 0.0, 0.0])
    set_grasp(world, G)
    assert max(abs(g) for g in _pad_gaps(world)) < 2e-4
    set_grasp(world, se3.identity())


@pytest.mark.parametrize(
    ("T", "match"),
    [
        (se3.make(np.eye(3), [-0.09, 0.0, 0.0]), "along the handle"),  # slid beyond the ±6 cm range
        (se3.make(se3.so3_exp([0.0, 0.0, 0.4]), [0.0, 0.0, 0.0]), "perpendicular to the"),  # closing axis not ⊥ handle
        (se3.make(np.eye(3), [0.0, 0.006, 0.0]), "off centre"),
        (se3.make(np.eye(3), [0.0, 0.0, 0.03]), "from the grip point"),  # too deep for the pads
        (se3.make(se3.so3_exp([0.7, 0.0, 0.0]), [0.0, 0.0, 0.0]), "not round"),  # rolled flat handle
    ],
)
def test_invalid_grasps_raise(fresh_box_world, T, match):
    world = fresh_box_world
    before_pos = world.model.body_pos[world.object_body].copy()
    before_q = world.data.qpos.copy()
    with pytest.raises(InvalidInputError, match=match):
        world.set_grasp(T)
    np.testing.assert_array_equal(world.model.body_pos[world.object_body], before_pos)
    np.testing.assert_array_equal(world.data.qpos, before_q)


def test_penetrating_the_palm_raises(tools):
    # a handle pitched 90° about the closing axis points its head straight into the palm
    with build_world(obj=tools.BoxTool()) as world:
        G = se3.make(se3.so3_exp([0.0, np.pi / 2, 0.0]), [0.0, 0.0, 0.0])
        with pytest.raises(InvalidInputError, match="penetrates"):
            check_grasp(world, G)


def test_too_thick_for_the_fingers_raises(tools):
    with pytest.raises(InvalidInputError, match="pinch"):
        build_world(obj=tools.BoxTool(grasp_half_width_m=0.06))


def test_no_object_raises():
    with build_world() as world, pytest.raises(InvalidInputError, match="no object"):
        world.set_grasp(se3.identity())


def test_sampler_gives_valid_seeded_grasps_within_range(box_world):
    a = GraspSampler(box_world, seed=7).samples(12)
    b = GraspSampler(box_world, seed=7).samples(12)
    for Da, Db in zip(a, b, strict=True):
        np.testing.assert_array_equal(Da, Db)
    pitches = []
    for D in a:
        check_grasp(box_world, D)  # valid
        C = D @ se3.inverse(se3.identity())
        assert np.linalg.norm(C[:3, 3]) < 0.15
        assert np.degrees(se3.geodesic_angle(C)) <= 90.0 + 1e-6
        g = grasp_geometry(D)
        assert abs(g["roll"]) < 1e-6  # flat handle: no roll
        pitches.append(abs(g["pitch"]))
    assert np.degrees(max(pitches)) > 30  # it does explore rotations about the closing axis
    set_grasp(box_world, se3.identity())


def test_sampler_rolls_round_handles(rod_world):
    rolls = [abs(grasp_geometry(D)["roll"]) for D in GraspSampler(rod_world, seed=1).samples(10)]
    assert np.degrees(max(rolls)) > 20

"""The LeRobot mapping without LeRobot (skilladapt.integrations.lerobot.mapping), property-tested against
the command registry (skilladapt.geometry.commands) and the correction algebra; and the registry's own
maps: to_pose / from_pose inverse for every kind, rewrite as the virtual-EEF identity."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import rigid

from skilladapt.errors import InvalidInputError, InvalidTransformError, NoSkillGraspError
from skilladapt.geometry import commands, se3
from skilladapt.geometry.correction import adapt_delta, adapt_pose, adapt_twist, adapt_world_twist, virtual_eef
from skilladapt.integrations import lerobot as lr
from skilladapt.integrations.lerobot import mapping

#: this file's hypothesis settings, applied per test (a loaded profile would be global to the run)
SETTINGS = settings(max_examples=80, deadline=None)

grasps = rigid(max_translation=0.15, max_angle=np.pi)
poses = rigid(max_translation=0.8, max_angle=np.pi)
small = st.floats(-0.3, 0.3, allow_nan=False)
vec6 = st.lists(small, min_size=6, max_size=6).map(np.array)
chunk6 = st.integers(1, 4).flatmap(lambda k: st.lists(vec6, min_size=k, max_size=k).map(np.stack))
TOL = 1e-9


def _has_lerobot() -> bool:
    try:  # "lerobot.processor", not "lerobot": tests/lerobot would import as a namespace package
        return importlib.util.find_spec("lerobot.processor") is not None
    except (ImportError, ValueError):
        return False


HAS_LEROBOT = _has_lerobot()


def test_the_package_imports_without_lerobot_and_its_bound_names_say_how_to_get_it() -> None:
    assert lr.map_eef_actions is mapping.map_eef_actions and lr.layout_indices is mapping.layout_indices
    assert set(lr.__all__) >= {"EEFActionCorrectionStep", "adapt_policy", "map_eef_state", "EE_POSE_KEYS"}
    assert "delta_lerobot" in commands.registered()  # the mapping registered its kind
    if HAS_LEROBOT:
        pytest.skip("lerobot is installed here: tests/lerobot covers the bound names")
    for name in ("EEFActionCorrectionStep", "EEFSafetyStep", "adapt_policy", "AdaptedLeRobotPolicy"):
        with pytest.raises(ImportError, match=r"lerobot_env\.sh"):
            getattr(lr, name)
    with pytest.raises(AttributeError):
        _ = lr.no_such_name


@SETTINGS
@given(vec6, grasps, grasps)
def test_absolute_and_delta_modes_are_the_registry_kinds_carried_as_xyz_rotvec(v, S, D) -> None:
    C = S @ se3.inverse(D)
    out = mapping.map_eef_actions(v, C, "absolute")
    assert np.allclose(se3.from_xyz_rotvec(out), adapt_pose(se3.from_xyz_rotvec(v), C), atol=TOL)
    assert np.array_equal(out, commands.command_kind("xyz_rotvec").rewrite(v, C))
    for alias in ("pose", "xyz_rotvec"):
        assert np.array_equal(mapping.map_eef_actions(v, C, alias), out)
    d = mapping.map_eef_actions(v, C, "delta_eef")
    assert np.allclose(se3.from_xyz_rotvec(d), adapt_delta(se3.from_xyz_rotvec(v), C), atol=TOL)
    assert np.array_equal(d, commands.command_kind("delta_eef").rewrite_xyz_rotvec(v, C))


@SETTINGS
@given(chunk6, grasps, grasps, poses)
def test_twist_modes_match_the_correction_algebra(xi, S, D, T) -> None:
    C = S @ se3.inverse(D)
    assert np.array_equal(mapping.map_eef_actions(xi, C, "twist_eef"), adapt_twist(xi, C))
    assert np.array_equal(mapping.map_eef_actions(xi, C, "twist_world", T), adapt_world_twist(xi, T, C))


@SETTINGS
@given(chunk6, grasps, grasps, poses, st.sampled_from([None, {"x": 0.5, "y": 0.25, "z": 2.0}]))
def test_delta_lerobot_applied_from_the_real_reference_reaches_the_adapted_virtual_target(v, S, D, T, sizes) -> None:
    """EEReferenceAndDelta's target from the rewritten delta and the real reference is exactly the
    virtual target (the delta applied to the virtual reference) times C."""
    C = S @ se3.inverse(D)
    kind = commands.command_kind("delta_lerobot")
    s = mapping.step_scale(sizes)
    out = mapping.map_eef_actions(v, C, "delta_lerobot", T, sizes)
    real_target = kind.to_pose(out, T, step_scale=s)  # type: ignore[call-arg]
    virtual_target = kind.to_pose(v, virtual_eef(T, C), step_scale=s)  # type: ignore[call-arg]
    assert np.allclose(real_target, adapt_pose(virtual_target, C), atol=TOL)


@SETTINGS
@given(vec6, grasps, grasps)
def test_state_maps_to_the_virtual_eef(v, S, D) -> None:
    C = S @ se3.inverse(D)
    out = mapping.map_eef_state(v, C)
    assert np.allclose(se3.from_xyz_rotvec(out), virtual_eef(se3.from_xyz_rotvec(v), C), atol=TOL)


@pytest.mark.parametrize("name", commands.COMMAND_KINDS)
@SETTINGS
@given(data=st.data(), T=poses)
def test_every_core_kind_from_pose_inverts_to_pose(name: str, data: st.DataObject, T: np.ndarray) -> None:
    kind = commands.command_kind(name)
    dt = 0.01
    targets = np.stack([T @ se3.from_xyz_rotvec(x * 0.1) for x in data.draw(chunk6)])
    cmd = kind.from_pose(targets, T, dt)
    assert cmd.shape == (len(targets), *kind.shape)
    assert np.allclose(kind.to_pose(cmd, T, dt), targets, atol=1e-9)


@SETTINGS
@given(vec6, grasps, grasps, poses)
def test_rewrite_is_the_virtual_eef_identity_for_every_core_kind(x, S, D, T) -> None:
    """A command meant for the virtual EEF ``T·C⁻¹``, rewritten, commands the real EEF to the virtual
    target times C (relative kinds from the real reference, with the same dt). ``twist_world`` is left
    out: its rewrite is exact for the velocity (``v + w × r``), and held for a finite ``dt`` the
    straight-line step of :meth:`to_pose` is first order in ``w dt`` (tests/test_correction.py)."""
    C = S @ se3.inverse(D)
    V = virtual_eef(T, C)
    dt = 0.02
    virtual_targets = (V @ se3.from_xyz_rotvec(x * 0.1))[None]
    for name in commands.COMMAND_KINDS:
        if name == "twist_world":
            continue
        kind = commands.command_kind(name)
        cmd = kind.from_pose(virtual_targets, V, dt)
        real = kind.to_pose(kind.rewrite(cmd, C, T), T, dt)
        assert np.allclose(real, adapt_pose(virtual_targets, C), atol=1e-8), name


def test_modes_and_kinds_are_one_vocabulary() -> None:
    assert set(mapping.MODE_KINDS) == set(mapping.ACTION_MODES)
    assert all(k in commands.registered() for k in mapping.MODE_KINDS.values())
    with pytest.raises(InvalidInputError, match="expected one of"):
        mapping.check_mode("relative")
    with pytest.raises(InvalidInputError, match="measured real EEF pose"):
        mapping.map_eef_actions(np.zeros(6), np.eye(4), "twist_world")
    with pytest.raises(InvalidInputError, match="ee_step_sizes"):
        mapping.map_eef_actions(np.zeros(6), np.eye(4), "delta_lerobot", np.eye(4), {"x": 1.0})
    with pytest.raises(InvalidInputError, match="batch shape"):
        mapping.map_eef_actions(np.zeros((2, 3, 6)), np.eye(4), "twist_world", np.stack([np.eye(4)] * 3))


def test_layout_indices_and_checks() -> None:
    names = ["gripper", *mapping.EE_POSE_KEYS[::-1]]
    idx = mapping.layout_indices(names)
    assert [names[i] for i in idx] == list(mapping.EE_POSE_KEYS)
    with pytest.raises(InvalidInputError, match="lack"):
        mapping.layout_indices(names[:-1])
    assert mapping.check_indices(range(6), "indices") == list(range(6))
    with pytest.raises(InvalidInputError, match="six distinct"):
        mapping.check_indices([0, 0, 1, 2, 3, 4], "indices")
    mapping.check_finite(np.zeros(3), "x")
    mapping.check_finite("text", "x")
    with pytest.raises(InvalidTransformError, match="NaN or inf"):
        mapping.check_finite(np.array([0.0, np.nan]), "x")


class _Corr:
    def __init__(self, C: np.ndarray, ok: bool = True) -> None:
        self.C_eef, self.ok, self.checked = C, ok, 0

    def check(self) -> None:
        self.checked += 1
        if not self.ok:
            raise InvalidInputError("untrusted")


def test_the_one_correction_resolver() -> None:
    C = se3.from_xyz_rotvec([0.01, 0.0, 0.02, 0.1, 0.0, 0.0])
    assert np.array_equal(mapping.resolve_correction(C), C)
    assert np.array_equal(mapping.resolve_correction(lambda: C), C)
    corr = _Corr(C)
    assert np.array_equal(mapping.resolve_correction(lambda: corr), C) and corr.checked == 1
    with pytest.raises(InvalidInputError, match="untrusted"):
        mapping.resolve_correction(_Corr(C, ok=False))
    for none in (None, lambda: None):
        with pytest.raises(NoSkillGraspError, match="corrective transform"):
            mapping.resolve_correction(none)
    bad = C.copy()
    bad[0, 0] = 2.0
    with pytest.raises(InvalidTransformError):
        mapping.resolve_correction(bad)
    # the replays pass their own checks; a check may return the validated C itself
    assert np.array_equal(commands.resolve_correction(corr, check=lambda c: np.eye(4), call=False), np.eye(4))

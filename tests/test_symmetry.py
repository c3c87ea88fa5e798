"""Declared symmetries: canonical labels are invariant to the unobservable rotation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import rigid

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.geometry.correction import corrective_from_grasps
from skilladapt.geometry.metrics import symmetric_pose_errors
from skilladapt.geometry.symmetry import Symmetry

#: this file's hypothesis settings, applied per test (a loaded profile would be global to the run)
SETTINGS = settings(max_examples=60, deadline=None)

SYM = Symmetry((0.3, -0.2, 0.9), (0.01, 0.02, 0.1))


@SETTINGS
@given(rigid(0.1), st.floats(-np.pi, np.pi))
def test_canonical_label_is_invariant_to_the_unobservable_rotation(X, phi):
    a = SYM.canonical(X)
    b = SYM.canonical(SYM.rotation(phi) @ X)
    np.testing.assert_allclose(a, b, atol=1e-7)


@SETTINGS
@given(rigid(0.1))
def test_canonical_label_has_the_smallest_rotation_of_its_equivalents(X):
    c = SYM.canonical(X)
    angle = se3.geodesic_angle(c[:3, :3])
    for phi in np.linspace(-np.pi, np.pi, 73):
        assert angle <= se3.geodesic_angle((SYM.rotation(phi) @ X)[:3, :3]) + 1e-9
    # an equivalent: X and its canonical form differ by a rotation about the declared line
    rel = c @ se3.inverse(X)
    u, p = np.asarray(SYM.axis_eef), np.asarray(SYM.point_eef_m)
    np.testing.assert_allclose(rel[:3, :3] @ u, u, atol=1e-9)
    np.testing.assert_allclose(rel[:3, :3] @ p + rel[:3, 3], p, atol=1e-9)


def test_batched_canonical_matches_one_by_one_and_json_round_trips():
    rng = np.random.default_rng(3)
    Xs = se3.random_uniform_box(rng, [0.05] * 3, [0.8] * 3, size=7)
    np.testing.assert_allclose(SYM.canonical(Xs), np.stack([SYM.canonical(X) for X in Xs]), atol=1e-12)
    assert Symmetry.from_json(SYM.to_json()) == SYM
    assert Symmetry.from_json(None) is None


def test_declaration_from_the_object_frame_and_bad_declarations():
    T_eef_obj = se3.exp(np.array([0.0, 0.0, 0.09, 0.0, 1.2, 0.0]))
    s = Symmetry.from_object((1, 0, 0), T_eef_obj)
    np.testing.assert_allclose(s.axis_eef, T_eef_obj[:3, 0], atol=1e-12)
    np.testing.assert_allclose(s.point_eef_m, T_eef_obj[:3, 3], atol=1e-12)
    with pytest.raises(InvalidInputError):
        Symmetry((0.0, 0.0, 0.0))
    with pytest.raises(InvalidInputError):
        Symmetry((1.0, float("nan"), 0.0))


@SETTINGS
@given(rigid(0.05), rigid(0.05), st.floats(-np.pi, np.pi), st.floats(-np.pi, np.pi))
def test_corrective_transform_from_canonical_alignments_is_right_up_to_the_symmetry(A, B, phi_s, phi_d):
    """S_X, D_X each known only up to the symmetry: C = S_X⁻¹ D_X still moves the tool right
    (zero symmetry-aware error), whichever equivalents the aligner returned."""
    R = se3.exp(np.array([0.0, 0.0, 0.09, 0.0, 1.2, 0.0]))  # reference grasp T_eef_obj
    sym = Symmetry.from_object((1, 0, 0), R)
    S, D = R @ A, R @ B
    S_X = sym.canonical(sym.rotation(phi_s) @ R @ se3.inverse(S))
    D_X = sym.canonical(sym.rotation(phi_d) @ R @ se3.inverse(D))
    C = se3.inverse(S_X) @ D_X
    e = symmetric_pose_errors(C, corrective_from_grasps(S, D), D, (1, 0, 0))
    assert e.translation_mm[0] < 1e-6 and e.angle_deg[0] < 1e-6

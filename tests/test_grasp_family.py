"""Grasp families: the planar family of a parallel-jaw grasp, its projection, and the adapter's use of it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mock_rig import BlankCamera, KinematicRobot
from strategies import rigid

from skilladapt.adaptation.adapter import GraspAdapter
from skilladapt.adaptation.aligner import FixedAligner
from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.geometry.correction import corrective_transform
from skilladapt.geometry.grasp_family import (
    PlanarGrasps,
    describe_grasp_family,
    grasp_family_named,
    project_with_info,
)
from skilladapt.geometry.metrics import transform_error
from skilladapt.geometry.symmetry import Symmetry

SETTINGS = settings(max_examples=60, deadline=None)
AXES = {"x": 0, "y": 1, "z": 2}


def member(axis: str, theta: float, a: float, b: float) -> np.ndarray:
    """A grasp change of the planar family: a turn about ``axis`` and a translation normal to it."""
    k = AXES[axis]
    w, t = np.zeros(3), np.zeros(3)
    w[k] = theta
    t[(k + 1) % 3], t[(k + 2) % 3] = a, b
    return se3.make(se3.so3_exp(w), t)


planar_args = st.tuples(
    st.sampled_from(["x", "y", "z"]),
    st.floats(-3.0, 3.0),
    st.floats(-0.2, 0.2),
    st.floats(-0.2, 0.2),
)


@SETTINGS
@given(planar_args)
def test_members_of_the_family_are_left_as_they_are(args):
    axis, theta, a, b = args
    X = member(axis, theta, a, b)
    assert np.allclose(PlanarGrasps(axis).project(X), X, atol=1e-9)
    dm, dr = PlanarGrasps(axis).deviation(X)
    assert dm < 1e-9 and dr < 1e-6


@SETTINGS
@given(planar_args, planar_args)
def test_the_family_is_closed_under_the_corrective_transform(s, d):
    """C = S_X⁻¹ · D_X of two members is a member: projecting the alignments keeps C in the family."""
    axis = s[0]
    S, D = member(axis, *s[1:]), member(axis, *d[1:])
    C = corrective_transform(S, D)
    assert np.allclose(PlanarGrasps(axis).project(C), C, atol=1e-9)


@SETTINGS
@given(rigid(max_translation=0.3), st.sampled_from(["x", "y", "z"]))
def test_the_projection_is_a_member_idempotent_and_the_nearest_turn(X, axis):
    fam = PlanarGrasps(axis)
    P = fam.project(X)
    k = AXES[axis]
    assert abs(P[k, 3]) == 0.0 and np.allclose(
        P[:3, 3][[i for i in range(3) if i != k]], X[:3, 3][[i for i in range(3) if i != k]]
    )
    assert np.allclose(P[:3, k], np.eye(3)[k], atol=1e-9)  # a turn about the closing axis
    assert np.allclose(fam.project(P), P, atol=1e-9)
    # no other turn about the axis is closer to X's rotation (Frobenius)
    best = np.linalg.norm(P[:3, :3] - X[:3, :3])
    for th in np.linspace(-np.pi, np.pi, 73):
        w = np.zeros(3)
        w[k] = th
        assert best <= np.linalg.norm(se3.so3_exp(w) - X[:3, :3]) + 1e-9


@SETTINGS
@given(planar_args, planar_args, st.floats(-np.pi, np.pi), st.floats(-np.pi, np.pi), st.floats(-np.pi, np.pi))
def test_a_roll_about_a_symmetric_handle_leaves_the_grasps_in_the_family_up_to_the_symmetry(s, d, roll_s, roll_d, phi):
    """A tool symmetric about its handle (an axis in the pads' plane through the grip point: the glass
    about its stem) whose grasps also roll it about the handle: each alignment is ``Sym(roll) · P``
    with ``P`` in the family. Its canonical equivalent (what the networks are trained to answer) is
    ``P`` itself, so projecting it changes nothing, and ``C`` from the projected alignments puts the
    tool where the skill had it up to the symmetry: with the reference grasp ``I`` (grasp =
    ``X⁻¹``), ``S_grasp⁻¹ · C · D_grasp = S_X · C · D_X⁻¹`` is a turn about the handle."""
    axis = s[0]
    k = AXES[axis]
    i, j = (k + 1) % 3, (k + 2) % 3
    handle = np.zeros(3)
    handle[i], handle[j] = np.cos(phi), np.sin(phi)  # any direction normal to the closing axis
    sym = Symmetry(tuple(handle))
    fam = PlanarGrasps(axis)
    S = member(axis, float(np.clip(s[1], -3.0, 3.0)), *s[2:])
    D = member(axis, float(np.clip(d[1], -3.0, 3.0)), *d[2:])
    S_X, D_X = sym.rotation(roll_s) @ S, sym.rotation(roll_d) @ D
    assert np.allclose(sym.canonical(S_X), S, atol=1e-7) and np.allclose(sym.canonical(D_X), D, atol=1e-7)
    C = corrective_transform(fam.project(sym.canonical(S_X)), fam.project(sym.canonical(D_X)))
    dm, dr = transform_error(S_X @ C @ se3.inverse(D_X), np.eye(4), sym)
    assert dm < 1e-6 and dr < 1e-5


@SETTINGS
@given(planar_args, st.floats(-np.pi, np.pi), st.floats(-np.pi, np.pi))
def test_a_family_declared_with_the_symmetry_takes_a_raw_rolled_alignment_to_its_member(s, roll, phi):
    """An estimator that answers the raw rotation (the oracle, a registration) gives ``Sym(roll) · P``:
    the family declared with the symmetry projects it to ``P`` and reports nothing dropped."""
    axis = s[0]
    k = AXES[axis]
    handle = np.zeros(3)
    handle[(k + 1) % 3], handle[(k + 2) % 3] = np.cos(phi), np.sin(phi)
    sym = Symmetry(tuple(handle))
    P = member(axis, *s[1:])
    fam = PlanarGrasps(axis, symmetry=sym)
    assert np.allclose(fam.project(sym.rotation(roll) @ P), P, atol=1e-7)
    dm, dr = fam.deviation(sym.rotation(roll) @ P)
    assert dm < 1e-7 and dr < 1e-6
    assert PlanarGrasps.from_json(fam.to_json()) == fam and "up to a turn about" in fam.describe()


def test_without_the_symmetry_a_rolled_alignment_loses_part_of_its_translation():
    """Why the symmetry belongs in the declaration: the plain projection of ``Sym(roll) · P`` keeps the
    rolled translation's in-plane part only (here 5 cm along E z turned by 0.8 rad: 15 mm short)."""
    sym = Symmetry((1.0, 0.0, 0.0))
    P = member("y", 0.3, 0.05, 0.0)  # a turn about E y, 5 cm along E z
    X = sym.rotation(0.8) @ P
    plain = PlanarGrasps("y").project(X)
    assert np.linalg.norm(plain[:3, 3] - P[:3, 3]) > 0.01
    assert np.allclose(PlanarGrasps("y", symmetry=sym).project(X), P, atol=1e-9)
    with pytest.raises(InvalidInputError, match="symmetry"):
        PlanarGrasps("y", symmetry=(1.0, 0.0, 0.0))  # type: ignore[arg-type]


def test_noise_off_the_family_is_removed():
    rng = np.random.default_rng(3)
    X = member("y", 0.8, 0.05, -0.01)
    noisy = X @ se3.exp(np.concatenate([rng.normal(0, 0.003, 3), rng.normal(0, 0.02, 3)]))
    P = PlanarGrasps("y").project(noisy)
    before = se3.inverse(X) @ noisy
    after = se3.inverse(X) @ P
    assert np.linalg.norm(after[:3, 3]) < np.linalg.norm(before[:3, 3])
    assert se3.geodesic_angle(after[:3, :3]) < se3.geodesic_angle(before[:3, :3])


def test_bad_declarations_are_refused():
    with pytest.raises(InvalidInputError, match="closing_axis"):
        PlanarGrasps("w")
    with pytest.raises(InvalidInputError, match="grasp family"):
        PlanarGrasps.from_json({"family": "suction"})
    assert PlanarGrasps.from_json(PlanarGrasps("z").to_json()) == PlanarGrasps("z")
    with pytest.raises(InvalidInputError, match="grasp famil"):
        GraspAdapter({"hammer": FixedAligner(np.eye(4))}, grasp_families={"hammer": "planar"})  # type: ignore[dict-item]
    with pytest.raises(InvalidInputError, match="grasp_families"):
        GraspAdapter({"hammer": FixedAligner(np.eye(4))}, grasp_families=[("hammer", PlanarGrasps())])  # type: ignore[arg-type]


def test_the_adapter_projects_every_alignment_of_a_declared_object():
    S = member("y", 0.3, 0.02, 0.0)
    D = member("y", -0.9, -0.04, 0.006)
    off = se3.exp(np.array([0.001, 0.004, -0.002, 0.03, 0.0, -0.02]))  # noise in the fixed DoF and others
    robot, camera = KinematicRobot(), BlankCamera()
    plain = GraspAdapter({"hammer": FixedAligner(S @ off)}, min_confidence=0.0, camera_check=False)
    declared = GraspAdapter(
        {"hammer": FixedAligner(S @ off)},
        min_confidence=0.0,
        camera_check=False,
        grasp_families={"hammer": PlanarGrasps("y")},
    )
    for adapter in (plain, declared):
        adapter.record_skill_grasp("nail", "hammer", robot, camera)
        adapter.set_deployment_alignment("hammer", D @ off)
    C_true = corrective_transform(S, D)
    err = {
        name: se3.inverse(C_true) @ a.correction("nail").C_eef for name, a in (("plain", plain), ("declared", declared))
    }
    assert np.linalg.norm(err["declared"][:3, 3]) < np.linalg.norm(err["plain"][:3, 3])
    assert se3.geodesic_angle(err["declared"][:3, :3]) < se3.geodesic_angle(err["plain"][:3, :3])
    C = declared.correction("nail").C_eef
    assert np.allclose(PlanarGrasps("y").project(C), C, atol=1e-9)  # C in the family
    a = declared.record_skill_grasp("nail", "hammer", robot, camera)  # what is returned is what is recorded
    assert a.X_eef[1, 3] == 0.0 and a.info["grasp_family_dropped_mm"] > 0
    assert plain.record_skill_grasp("nail", "hammer", robot, camera).X_eef[1, 3] != 0.0
    declared.set_grasp_family("hammer", None)  # withdrawn: later alignments as measured
    assert declared.record_skill_grasp("nail", "hammer", robot, camera).X_eef[1, 3] != 0.0
    with pytest.raises(Exception, match="unknown object"):
        declared.set_grasp_family("spoon", PlanarGrasps())


class DeclaringAligner(FixedAligner):
    """An aligner whose models declare a grasp family (what load_aligner gives from grasp_family.json)."""

    def __init__(self, X_eef: np.ndarray, family: PlanarGrasps | None) -> None:
        super().__init__(X_eef)
        self.grasp_family = family


def test_the_adapter_takes_the_family_its_aligner_declares_unless_told_otherwise():
    S = member("y", 0.3, 0.02, 0.0) @ se3.exp(np.array([0.001, 0.004, -0.002, 0.03, 0.0, -0.02]))
    robot, camera = KinematicRobot(), BlankCamera()
    adapter = GraspAdapter({"hammer": DeclaringAligner(S, PlanarGrasps("y"))}, min_confidence=0.0, camera_check=False)
    assert adapter.grasp_family("hammer") == PlanarGrasps("y")
    a = adapter.record_skill_grasp("nail", "hammer", robot, camera)
    assert a.X_eef[1, 3] == 0.0 and a.info["grasp_family"] == "planar, closing axis E y"
    adapter.set_grasp_family("hammer", None)  # the adapter's own word wins: no family, whatever the models say
    assert adapter.grasp_family("hammer") is None
    assert adapter.record_skill_grasp("nail", "hammer", robot, camera).X_eef[1, 3] != 0.0
    adapter.use_model_grasp_family("hammer")
    assert adapter.record_skill_grasp("nail", "hammer", robot, camera).X_eef[1, 3] == 0.0
    told = GraspAdapter(
        {"hammer": DeclaringAligner(S, PlanarGrasps("y"))},
        min_confidence=0.0,
        camera_check=False,
        grasp_families={"hammer": PlanarGrasps("x")},
    )
    assert told.record_skill_grasp("nail", "hammer", robot, camera).X_eef[0, 3] == 0.0  # x, not the models' y
    wrong = GraspAdapter({"hammer": DeclaringAligner(S, "planar")}, min_confidence=0.0, camera_check=False)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="declared by the aligner of 'hammer'"):
        wrong.record_skill_grasp("nail", "hammer", robot, camera)


class SearchingAligner(DeclaringAligner):
    """A family-aware aligner: records the family each ``align`` call was asked to search within."""

    accepts_grasp_family = True
    accepts_start_offset = True

    def __init__(self, X_eef: np.ndarray, family: PlanarGrasps | None) -> None:
        super().__init__(X_eef, family)
        self.asked: list[object] = []

    def align(self, robot, camera, *, start_offset=None, grasp_family="unset"):  # type: ignore[override]
        self.asked.append(grasp_family)
        return super().align(robot, camera)


def test_the_adapter_tells_a_family_aware_aligner_the_family_it_applies():
    S = member("y", 0.3, 0.02, 0.0)
    robot, camera = KinematicRobot(), BlankCamera()
    al = SearchingAligner(S, PlanarGrasps("y"))
    adapter = GraspAdapter({"hammer": al}, min_confidence=0.0, camera_check=False)
    adapter.record_skill_grasp("nail", "hammer", robot, camera)
    adapter.set_grasp_family("hammer", None)
    adapter.record_skill_grasp("nail", "hammer", robot, camera)
    adapter.set_grasp_family("hammer", PlanarGrasps("x"))
    adapter.record_skill_grasp("nail", "hammer", robot, camera)
    assert al.asked == [PlanarGrasps("y"), None, PlanarGrasps("x")]  # the models', then the adapter's words
    al.confidence = 0.0  # untrusted: asked again from other start poses, within the same family
    retrying = GraspAdapter({"hammer": al}, min_confidence=0.5, camera_check=False, realign_attempts=2)
    al.asked.clear()
    with pytest.raises(Exception, match="confidence"):
        retrying.record_skill_grasp("nail", "hammer", robot, camera)
    assert al.asked == [PlanarGrasps("y")] * 3
    plain = FixedAligner(S)  # not family-aware: called as before, without the keyword
    assert GraspAdapter({"hammer": plain}, min_confidence=0.0, camera_check=False).record_skill_grasp(
        "nail", "hammer", robot, camera
    )


def test_a_family_is_named_by_the_cli_and_projection_reports_what_it_drops():
    assert grasp_family_named("none") is None
    assert grasp_family_named("planar", "z") == PlanarGrasps("z")
    with pytest.raises(InvalidInputError, match="none, planar"):
        grasp_family_named("suction")
    X = member("y", 0.4, 0.01, 0.02) @ se3.exp(np.array([0.0, 0.003, 0.0, 0.0, 0.0, 0.0]))
    P, info = project_with_info(PlanarGrasps("y"), X, {"iterations": 3})
    assert np.allclose(P, PlanarGrasps("y").project(X)) and info["iterations"] == 3
    assert info["grasp_family_dropped_mm"] == pytest.approx(3.0, abs=1e-3) and info["grasp_family_dropped_deg"] == 0
    same, info = project_with_info(None, X, {"iterations": 3})
    assert np.array_equal(same, X) and info == {"iterations": 3}
    assert "none declared" in describe_grasp_family(None) and "E y" in describe_grasp_family(PlanarGrasps())

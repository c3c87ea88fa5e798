"""A cascade model set (skilladapt.learning.cascade_set): written, read back as a CascadeAligner, refused if broken."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from skilladapt.errors import CorruptStateError, InvalidInputError
from skilladapt.learning.align.cascade import CascadeAligner
from skilladapt.learning.align.servo import VisualServoAligner
from skilladapt.learning.cascade_set import (
    CASCADE,
    INNER,
    OUTER,
    cascade_models_dir,
    cascade_ready,
    ensure_cascade,
    is_cascade,
    read_cascade,
    write_cascade,
)
from skilladapt.learning.loader import load_aligner, load_servo_aligner


@pytest.fixture
def members(tiny_models, tmp_path):
    """Two members in the layout the caches use (<object>/<run>/models), copies of the tiny models."""
    import shutil

    src, _ = tiny_models
    out = []
    for run in ("rgb-wide-aaaa", "rgb-default-bbbb"):
        d = tmp_path / "hammer" / run / "models"
        shutil.copytree(src, d)
        out.append(d)
    return out


def test_a_cascade_directory_loads_as_a_cascade_of_its_two_members(members):
    outer, inner = members
    dest = cascade_models_dir(outer, inner, "rgb")
    assert dest.parent.parent == outer.parent.parent and dest.parent.name.startswith("rgb-cascade-")
    assert not is_cascade(dest)
    write_cascade(dest, outer, inner, time_budget_s=5.0, outer_budget_s=2.0)
    assert is_cascade(dest) and cascade_ready(dest)
    assert (dest / OUTER / "bundle.json").is_file() and (dest / INNER / "bundle.json").is_file()
    al = load_aligner(dest)
    assert isinstance(al, CascadeAligner)
    assert (al.time_budget_s, al.outer_budget_s) == (5.0, 2.0)
    assert al.outer.fine is None  # the outer stage runs f alone
    np.testing.assert_allclose(al.R_world_eef, load_servo_aligner(inner).R_world_eef)
    assert isinstance(load_aligner(inner), VisualServoAligner)  # a plain model dir is what it was
    with pytest.raises(InvalidInputError, match="cascade"):
        load_servo_aligner(dest)
    half = al.with_time_budget(2.5)
    assert (half.time_budget_s, half.outer_budget_s, half.outer.config.time_budget_s) == (2.5, 1.0, 1.0)
    assert al.time_budget_s == 5.0  # a copy: the loaded one is unchanged


def test_writing_again_copies_only_when_a_member_changed(members):
    outer, inner = members
    dest = cascade_models_dir(outer, inner, "rgb")
    write_cascade(dest, outer, inner)
    copied = dest / INNER / "bundle.json"
    os.utime(copied, (1, 1))
    write_cascade(dest, outer, inner)
    assert copied.stat().st_mtime == 1, "an unchanged member was copied again"
    # a recalibration changes the member's confidence.json: the copy is redone
    (inner / "confidence.json").write_text(json.dumps({"recalibrated": True}))
    write_cascade(dest, outer, inner)
    assert copied.stat().st_mtime != 1
    assert json.loads((dest / INNER / "confidence.json").read_text()) == {"recalibrated": True}


def test_ensure_cascade_trains_the_wide_then_the_default_member(members):
    outer, inner = members
    asked = []

    def train(preset):
        asked.append(preset)
        return {"wide": outer, "default": inner}[preset]

    dest = ensure_cascade(train, "rgb")
    assert asked == ["wide", "default"]
    assert dest == cascade_models_dir(outer, inner, "rgb") and cascade_ready(dest)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda d: d.update(outer_budget_s=6.0), "below time_budget_s"),
        (lambda d: d.update(time_budget_s=float("nan")), "positive number"),
        (lambda d: d.update(time_budget_s=True), "positive number"),
        (lambda d: d.update(version=99), "version"),
        (lambda d: d.update(format="something else"), "not a cascade manifest"),
        (lambda d: d.update(members=["a", "b"]), "members"),
    ],
)
def test_a_broken_manifest_is_refused_saying_what_is_wrong(members, edit, match):
    outer, inner = members
    dest = write_cascade(cascade_models_dir(outer, inner, "rgb"), outer, inner)
    d = json.loads((dest / CASCADE).read_text())
    edit(d)
    (dest / CASCADE).write_text(json.dumps(d))
    with pytest.raises(CorruptStateError, match=match):
        read_cascade(dest)
    with pytest.raises(CorruptStateError, match=match):
        load_aligner(dest)
    assert not cascade_ready(dest)


def test_a_missing_member_or_bad_inputs_are_refused(members, tmp_path):
    outer, inner = members
    dest = write_cascade(cascade_models_dir(outer, inner, "rgb"), outer, inner)
    (dest / OUTER / "bundle.json").unlink()
    with pytest.raises(CorruptStateError, match="outer model set is missing"):
        load_aligner(dest)
    with pytest.raises(InvalidInputError, match="not a trained model directory"):
        write_cascade(tmp_path / "c", tmp_path / "nothing", inner)
    with pytest.raises(InvalidInputError, match="outer_budget_s"):
        write_cascade(tmp_path / "c", outer, inner, time_budget_s=2.0, outer_budget_s=2.0)
    # a rewrite repairs the broken copy
    write_cascade(dest, outer, inner)
    assert isinstance(load_aligner(dest), CascadeAligner)


def test_a_cascade_is_calibrated_on_its_own_over_the_wide_range_and_scores_with_it(members):
    import synthetic_rig as sr

    from skilladapt.learning.calibration import CASCADE_CALIBRATION_SCALE, calibrate_cascade

    outer, inner = members
    dest = write_cascade(cascade_models_dir(outer, inner, "rgb"), outer, inner)
    with pytest.raises(InvalidInputError, match="not a cascade"):
        calibrate_cascade(inner, *sr.make_rig(), n=3)
    robot, camera = sr.make_rig()
    model = calibrate_cascade(dest, robot, camera, n=6)
    assert (dest / "confidence.json").is_file()
    wide = load_servo_aligner(outer).coarse.ranges.scaled(CASCADE_CALIBRATION_SCALE)
    np.testing.assert_allclose(model.calibration["grasp_range"]["rotation_rad"], wide.rotation_rad)
    assert len([r for r in model.calibration["records"] if not r.get("reference")]) == 6
    al = load_aligner(dest)
    assert isinstance(al, CascadeAligner) and al.confidence_model is not None
    assert al.confidence_model.source == model.source
    a = al.align(*sr.make_rig())
    if "inner_failure" not in a.info:  # the inner answer is judged by the cascade's calibration
        assert a.info["confidence_model"] == model.source
    # a member changed: the copy is redone and the cascade's calibration, of the old members, dropped
    from skilladapt.learning.confidence import ConfidenceModel

    ConfidenceModel(source="recalibrated").save(inner / "confidence.json")
    write_cascade(dest, outer, inner)
    assert not (dest / "confidence.json").exists()
    assert load_aligner(dest).confidence_model is None


def test_a_grasp_family_declared_with_the_models_reaches_the_loaded_aligner(members):
    """grasp_family.json beside a plain or a cascade model set: load_aligner's ``grasp_family``; declaring
    it touches neither bundle.json nor a cascade's member fingerprints; a damaged file is refused."""
    from skilladapt.geometry.grasp_family import PlanarGrasps
    from skilladapt.learning.bundle import BUNDLE, GRASP_FAMILY, read_grasp_family, write_grasp_family

    outer, inner = members
    dest = write_cascade(cascade_models_dir(outer, inner, "rgb"), outer, inner)
    assert load_aligner(inner).grasp_family is None and load_aligner(dest).grasp_family is None
    before = (inner / BUNDLE).read_bytes()
    write_grasp_family(inner, PlanarGrasps("y"))
    assert (inner / BUNDLE).read_bytes() == before
    assert load_aligner(inner).grasp_family == PlanarGrasps("y")
    assert load_aligner(inner).with_time_budget(2.0).grasp_family == PlanarGrasps("y")
    write_grasp_family(dest, PlanarGrasps("x"))  # the cascade's own declaration, not its members'
    assert load_aligner(dest).grasp_family == PlanarGrasps("x") and cascade_ready(dest)
    assert write_cascade(dest, outer, inner) == dest and read_grasp_family(dest) == PlanarGrasps("x")
    write_grasp_family(inner, None)  # withdrawn
    assert not (inner / GRASP_FAMILY).exists() and load_aligner(inner).grasp_family is None
    for bad in ('{"family": "suction"}', '{"family": "planar", "closing_axis": "w"}', "[1, 2"):
        (inner / GRASP_FAMILY).write_text(bad)
        with pytest.raises(CorruptStateError, match="grasp famil"):
            load_aligner(inner)
    with pytest.raises(InvalidInputError, match="not a model directory"):
        write_grasp_family(inner / "absent", PlanarGrasps())

"""SavedCorrection: the C of a skill read from an adapter's state file, as another process sees it."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from mock_rig import BlankCamera, KinematicRobot, TrueGraspAligner

from skilladapt.adaptation.adapter import GraspAdapter
from skilladapt.adaptation.saved_correction import SavedCorrection, correction_source_from_config
from skilladapt.errors import CorruptStateError, InvalidInputError, NoSkillGraspError
from skilladapt.geometry import se3
from skilladapt.geometry.commands import resolve_correction
from skilladapt.safety import (
    CorrectionBounds,
    CorrectionOutOfRangeError,
    StaleCorrectionError,
    UntrustedCorrectionError,
)

R_REF = se3.exp(np.array([0.01, 0.0, 0.02, 0.1, 0.0, 0.2]))


def _aligned(tmp_path, S, D, confidence=1.0):
    aligner = TrueGraspAligner(R_REF)
    adapter = GraspAdapter({"hammer": aligner}, min_confidence=0.0)
    robot, cam = KinematicRobot(), BlankCamera()
    aligner.grasp = S
    adapter.record_skill_grasp("hammer_nail", "hammer", robot, cam)
    aligner.grasp = D
    adapter.deploy("hammer", robot, cam)
    path = adapter.save(tmp_path / "state.json")
    return adapter, aligner, robot, cam, path


def test_reads_the_adapters_C_and_follows_a_new_deployment(tmp_path) -> None:
    rng = np.random.default_rng(3)
    S, D, D2 = (se3.exp(rng.normal(size=6) * 0.2) for _ in range(3))
    adapter, aligner, robot, cam, path = _aligned(tmp_path, S, D)
    source = SavedCorrection(path, "hammer_nail")
    first = source()
    np.testing.assert_allclose(first, adapter.correction("hammer_nail").C_eef, atol=1e-12)
    np.testing.assert_allclose(resolve_correction(source), adapter.correction("hammer_nail").C_eef, atol=1e-12)
    # the aligning process deploys a new grasp and saves: the next call reads it
    aligner.grasp = D2
    adapter.deploy("hammer", robot, cam)
    adapter.save(path)
    st = os.stat(path)
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))  # a new mtime even on a coarse clock
    np.testing.assert_allclose(source(), adapter.correction("hammer_nail").C_eef, atol=1e-12)
    assert not np.allclose(source(), first, atol=1e-3)


def test_config_round_trip(tmp_path) -> None:
    rng = np.random.default_rng(4)
    S, D = (se3.exp(rng.normal(size=6) * 0.2) for _ in range(2))
    *_, path = _aligned(tmp_path, S, D)
    source = SavedCorrection(path, "hammer_nail", min_confidence=0.25, max_age_s=None)
    cfg = json.loads(json.dumps(source.to_config()))  # JSON-able
    again = correction_source_from_config(cfg)
    assert again.to_config() == source.to_config()
    np.testing.assert_array_equal(again(), source())
    # bounds travel with the configuration; a relative path is saved absolute
    bounded = SavedCorrection(path, "hammer_nail", bounds=CorrectionBounds(5.0, 3.1))
    restored = correction_source_from_config(json.loads(json.dumps(bounded.to_config())))
    np.testing.assert_allclose(restored.bounds.max_rotation_rad, [3.1, 3.1, 3.1])
    np.testing.assert_array_equal(restored(), source())
    with pytest.raises(InvalidInputError, match="malformed"):
        correction_source_from_config({**cfg, "bounds": {"max_translation": 0.1}})
    cwd = os.getcwd()
    try:
        os.chdir(path.parent)
        rel = SavedCorrection(path.name, "hammer_nail")
    finally:
        os.chdir(cwd)
    assert rel.to_config()["path"] == str(path.resolve())
    np.testing.assert_array_equal(rel(), source())
    with pytest.raises(InvalidInputError, match="type"):
        correction_source_from_config({"path": str(path)})
    with pytest.raises(InvalidInputError, match="skill"):
        correction_source_from_config({"type": cfg["type"], "path": str(path)})


def test_refusals_are_typed(tmp_path) -> None:
    rng = np.random.default_rng(5)
    S, D = (se3.exp(rng.normal(size=6) * 0.2) for _ in range(2))
    adapter, *_, path = _aligned(tmp_path, S, D)
    with pytest.raises(CorruptStateError, match=r"adapter\.save"):
        SavedCorrection(tmp_path / "missing.json", "hammer_nail")()
    with pytest.raises(NoSkillGraspError, match="pour"):
        SavedCorrection(path, "pour")()
    # the alignment's confidence is 1 (TrueGraspAligner); a stricter threshold than any confidence refuses
    adapter._deployments["hammer"].confidence = 0.3
    adapter.save(path)
    os.utime(path, ns=(os.stat(path).st_atime_ns, os.stat(path).st_mtime_ns + 2_000_000))
    with pytest.raises(UntrustedCorrectionError, match=r"confidence 0\.300"):
        SavedCorrection(path, "hammer_nail")()
    assert SavedCorrection(path, "hammer_nail", min_confidence=0.2)() is not None
    # robot time 0 is long ago in Unix time: an age limit refuses it
    with pytest.raises(StaleCorrectionError, match="old"):
        SavedCorrection(path, "hammer_nail", min_confidence=0.0, max_age_s=60)()
    # the robot's clock, read here: fresh is accepted, a stamp from the future is refused
    created = adapter._deployments["hammer"].created_at
    assert (
        SavedCorrection(path, "hammer_nail", min_confidence=0.0, max_age_s=60, clock=lambda: created + 59)() is not None
    )
    with pytest.raises(StaleCorrectionError, match="future"):
        SavedCorrection(path, "hammer_nail", min_confidence=0.0, max_age_s=60, clock=lambda: created - 5.0)()
    # a C beyond the models' trained range is refused with bounds, as the adapter refuses it
    tiny = CorrectionBounds(max_translation_m=1e-4, max_rotation_rad=1e-4)
    with pytest.raises(CorrectionOutOfRangeError, match="range"):
        SavedCorrection(path, "hammer_nail", min_confidence=0.0, bounds=tiny)()
    # a damaged file is refused, not read
    path.write_text(path.read_text().replace('"confidence": 0.3', '"confidence": 0.9'))
    with pytest.raises(CorruptStateError, match="checksum"):
        SavedCorrection(path, "hammer_nail", min_confidence=0.0)()
    for bad in (
        {"skill": ""},
        {"skill": "s", "min_confidence": 2.0},
        {"skill": "s", "max_age_s": -1.0},
        {"skill": "s", "bounds": (0.1, 0.1)},
        {"skill": "s", "clock": 0.0},
    ):
        with pytest.raises(InvalidInputError):
            SavedCorrection(path, **bad)

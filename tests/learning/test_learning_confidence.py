"""On a tiny trained model, the confidence separates a correct alignment from a corrupted one."""

from __future__ import annotations

import numpy as np
import synthetic_rig as sr

from skilladapt.errors import AlignmentError
from skilladapt.geometry import se3
from skilladapt.learning import pipeline
from skilladapt.learning.confidence import SIGNALS, calibrate
from skilladapt.protocols import Frame


class _Occluded:
    """The rig's camera with a grey box over the right half of the image (where the tool is)."""

    def __init__(self, cam):
        self.cam = cam

    @property
    def resolution(self):
        return self.cam.resolution

    def capture(self):
        f = self.cam.capture()
        rgb = f.rgb.copy()
        rgb[:, rgb.shape[1] // 2 :] = 128
        return Frame(rgb=rgb, depth=None, timestamp=f.timestamp)


def _signals(aligner, grasp, occluded=False):
    robot, cam = sr.make_rig(T_eef_obj=grasp)
    try:
        a = aligner.align(robot, _Occluded(cam) if occluded else cam)
    except AlignmentError:
        return None  # refused: the strongest flag
    return a.info["signals"]


def test_confidence_separates_correct_from_corrupted_alignments(tiny_models):
    model_dir, _ = tiny_models
    aligner = pipeline.load_aligner(model_dir)
    rng = np.random.default_rng(11)
    grasps = [se3.random_uniform_box(rng, [0.01, 0.003, 0.006], np.deg2rad([6, 6, 2])) for _ in range(6)]
    good = [_signals(aligner, g) for g in grasps]
    assert all(s is not None and set(s) == set(SIGNALS) - {"depth_dev_mm"} for s in good), good  # RGB: no depth
    model = calibrate(good[:4])  # thresholds from alignments known to be right
    kept = [model.score(s)[0] >= 0.5 for s in good[4:]]
    bad = [_signals(aligner, g, occluded=True) for g in grasps[:4]]
    flagged = [s is None or model.score(s)[0] < 0.5 for s in bad]
    assert all(flagged), bad
    assert sum(kept) >= 1, [model.score(s) for s in good[4:]]
    # the confidence ranks every corrupted alignment below every correct one
    good_conf = [model.score(s)[0] for s in good]
    bad_conf = [0.0 if s is None else model.score(s)[0] for s in bad]
    assert max(bad_conf) < min(good_conf), (good_conf, bad_conf)


def _calibrated_copy(tiny_models, tmp_path, monkeypatch, fine_bias_m=None):
    import shutil

    from skilladapt.learning.align.model import AlignmentModel

    src, _ = tiny_models
    model_dir = tmp_path / "models"
    shutil.copytree(src, model_dir)
    if fine_bias_m is not None:  # a g that is wrong by a constant shift along E x
        plain = AlignmentModel.predict_inputs

        def biased(self, x):
            out = plain(self, x)
            if self.role == "fine":
                out = out.copy()
                out[:, 0, 3] += fine_bias_m
            return out

        monkeypatch.setattr(AlignmentModel, "predict_inputs", biased)
    robot, cam = sr.make_rig()
    model = pipeline.calibrate_confidence(model_dir, robot, cam, n=6)
    monkeypatch.undo()
    return model_dir, model


def test_calibration_chooses_f_alone_when_g_is_worse_on_the_emulated_grasps(tiny_models, tmp_path, monkeypatch):
    import json

    model_dir, model = _calibrated_copy(tiny_models, tmp_path, monkeypatch, fine_bias_m=0.02)
    scores = model.calibration["selection_scores"]
    assert set(scores) == {"f", "f->g"} and scores["f"] < scores["f->g"], scores
    assert model.calibration["servo_models"] == "f"
    assert json.loads((model_dir / pipeline.BUNDLE).read_text())["use_fine"] is False
    assert pipeline.load_aligner(model_dir).fine is None  # what a user now gets
    assert pipeline.load_aligner(model_dir, fine=True).fine is not None  # still there when asked for


def test_calibration_records_its_choice_and_the_aligner_follows_it(tiny_models, tmp_path, monkeypatch):
    import json

    model_dir, model = _calibrated_copy(tiny_models, tmp_path, monkeypatch)
    chosen = model.calibration["servo_models"]
    scores = model.calibration["selection_scores"]
    sel = model.calibration["selection"]  # f alone only when better by the margin
    assert sel["coarse_alone"] == scores["f"] and sel["coarse_then_fine"] == scores["f->g"]
    assert chosen == ("f" if scores["f"] + sel["margin"] <= scores["f->g"] else "f->g"), sel
    use_fine = json.loads((model_dir / pipeline.BUNDLE).read_text())["use_fine"]
    assert use_fine == (chosen == "f->g") and (pipeline.load_aligner(model_dir).fine is not None) == use_fine


class _YNoiseAligner:
    """Answers the emulated grasp's truth M⁻¹ with noise along E y alone (what a single camera
    looking along E y misses), and remembers every M it was asked about."""

    def __init__(self):
        self.R_world_eef = sr.DEFAULT_R_WORLD_EEF.copy()
        self.rng = np.random.default_rng(3)
        self.asked = []

    def align(self, robot, camera):
        from skilladapt.adaptation.aligner import Alignment

        self.asked.append(robot.M.copy())
        noise = se3.exp(np.array([0.0, self.rng.uniform(-0.012, 0.012), 0.0, 0.0, 0.0, 0.0]))
        return Alignment(se3.inverse(robot.M) @ noise, 1.0, {"signals": {}})


def test_a_declared_grasp_family_draws_the_emulated_grasps_in_it_and_judges_them_as_deployed():
    from skilladapt.geometry.grasp_family import PlanarGrasps
    from skilladapt.learning.align.calibrate import emulated_alignments

    family = PlanarGrasps("y")
    robot, cam = sr.make_rig()
    plain = emulated_alignments(_YNoiseAligner(), robot, cam, n=8)  # type: ignore[arg-type]
    declared_aligner = _YNoiseAligner()
    declared = emulated_alignments(declared_aligner, robot, cam, n=8, grasp_family=family)  # type: ignore[arg-type]
    judged = [r for r in plain if not r.get("reference")]
    assert max(r["err_mm"] for r in judged) > 3.0  # the noise along E y counts without the family
    for r in (r for r in declared if not r.get("reference")):
        assert r["err_mm"] < 1e-6 and r["err_deg"] < 1e-6  # projected as the adapter projects it: gone
    for M in declared_aligner.asked:
        assert np.allclose(family.project(M), M, atol=1e-12)  # every emulated grasp is one the gripper allows
    assert any(abs(M[0, 3]) > 1e-3 for M in declared_aligner.asked)  # and they still vary


def test_the_calibration_records_the_declared_family_and_the_loader_warns_on_another(
    tiny_models, tmp_path, monkeypatch, caplog
):
    from skilladapt.geometry.grasp_family import PlanarGrasps
    from skilladapt.learning.bundle import calibrated_for_grasp_family, write_grasp_family

    model_dir, model = _calibrated_copy(tiny_models, tmp_path, monkeypatch)
    assert model.calibration["grasp_family"] is None and calibrated_for_grasp_family(model_dir)
    write_grasp_family(model_dir, PlanarGrasps("y"))
    assert not calibrated_for_grasp_family(model_dir)
    with caplog.at_level("WARNING"):
        assert pipeline.load_aligner(model_dir).grasp_family == PlanarGrasps("y")
    assert "calibrated with grasp family None" in caplog.text and "skilladapt calibrate" in caplog.text
    robot, cam = sr.make_rig()
    again = pipeline.calibrate_confidence(model_dir, robot, cam, n=6)
    assert again.calibration["grasp_family"] == {"family": "planar", "closing_axis": "y"}
    assert calibrated_for_grasp_family(model_dir)

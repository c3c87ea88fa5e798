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
    assert chosen == min(scores, key=lambda k: (scores[k], k != "f->g"))
    use_fine = json.loads((model_dir / pipeline.BUNDLE).read_text())["use_fine"]
    assert use_fine == (chosen == "f->g") and (pipeline.load_aligner(model_dir).fine is not None) == use_fine

"""Confidence models, refusal before any command is sent, and asking again from another pose."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest
from mock_rig import BlankCamera, KinematicRobot

from skilladapt.adaptation.adapter import REALIGN_OFFSETS, GraspAdapter
from skilladapt.adaptation.aligner import Alignment
from skilladapt.errors import CorruptStateError, InvalidInputError, LowConfidenceError
from skilladapt.geometry import se3
from skilladapt.learning.confidence import FLOORS, ConfidenceModel, calibrate, flag_rates

GOOD = {"spread_mm": 0.2, "spread_deg": 0.1, "fg_mm": 1.0, "fg_deg": 0.5, "ref_mask_miss": 0.1, "area_dev": 0.05}


def test_score_is_half_at_a_threshold_and_flags_what_exceeds_it():
    m = ConfidenceModel({"fg_mm": 4.0, "area_dev": 0.2}, "test")
    conf, flags = m.score({"fg_mm": 4.0, "area_dev": 0.0})
    assert conf == pytest.approx(0.5) and flags == []
    conf, flags = m.score({"fg_mm": 1.0, "area_dev": 0.5})
    assert conf < 0.5 and flags == ["area_dev"]
    assert m.score({})[0] == 1.0  # missing signals are skipped
    assert m.score({"fg_mm": float("nan")}) == (0.0, ["fg_mm"])


def test_calibration_puts_thresholds_above_the_good_alignments_with_floors():
    rng = np.random.default_rng(0)
    rows = [{k: v * rng.uniform(0.5, 1.5) for k, v in GOOD.items()} for _ in range(40)]
    m = calibrate(rows)
    for k, t in m.thresholds.items():
        assert t >= FLOORS[k]
        assert t >= 1.25 * np.quantile([r[k] for r in rows], 0.95) - 1e-12
    assert np.mean([m.score(r)[0] >= 0.5 for r in rows]) >= 0.95
    worse = {k: 5 * v for k, v in GOOD.items()}
    assert m.score(worse)[0] < 0.5
    with pytest.raises(InvalidInputError):
        calibrate([])


def test_flag_rates_count_refusals_as_flagged_bad_alignments():
    m = ConfidenceModel({"fg_mm": 3.0}, "t")
    rows = [
        {"err_mm": 1.0, "err_deg": 0.5, "signals": {"fg_mm": 1.0}},  # good, kept
        {"err_mm": 1.0, "err_deg": 0.5, "signals": {"fg_mm": 9.0}},  # good, false alarm
        {"err_mm": 9.0, "err_deg": 0.5, "signals": {"fg_mm": 9.0}},  # bad, flagged
        {"err_mm": 0.5, "err_deg": 4.0, "signals": {"fg_mm": 1.0}},  # bad, missed
        {"refused": True, "err_mm": float("inf"), "err_deg": float("inf")},
    ]
    r = flag_rates(rows, m)
    assert (r["n_bad"], r["n_good"]) == (3, 2)
    assert r["bad_flagged"] == pytest.approx(2 / 3) and r["good_flagged"] == pytest.approx(0.5)


def test_confidence_model_round_trips_and_refuses_corrupt_files(tmp_path):
    m = ConfidenceModel({"fg_mm": 3.0}, "calibrated", {"n_good": 5})
    back = ConfidenceModel.load(m.save(tmp_path / "c.json"))
    assert back.thresholds == m.thresholds and back.source == "calibrated"
    (tmp_path / "bad.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(CorruptStateError, match="not a skilladapt-confidence"):
        ConfidenceModel.load(tmp_path / "bad.json")
    with pytest.raises(InvalidInputError, match="unknown confidence signals"):
        ConfidenceModel({"nonsense": 1.0})
    with pytest.raises(InvalidInputError, match="positive"):
        ConfidenceModel({"fg_mm": 0.0})


class _Restartable:
    """Low confidence from the reference start; from any other start pose, ``later``."""

    accepts_start_offset = True  # declared: RestartableAligner

    def __init__(self, later: float) -> None:
        self.later = later
        self.starts: list[object] = []

    def align(self, robot, camera, *, start_offset=None):
        self.starts.append(start_offset)
        conf = 0.1 if start_offset is None else self.later
        return Alignment(np.eye(4), conf, {"signals": {"fg_mm": 9.0}, "flags": ["fg_mm"]})


def test_an_untrusted_alignment_is_asked_again_from_other_poses_and_the_confident_one_kept(caplog):
    al = _Restartable(later=0.9)
    adapter = GraspAdapter({"hammer": al}, min_confidence=0.5, realign_attempts=2)
    with caplog.at_level(logging.INFO, logger="skilladapt.adaptation.adapter"):
        a = adapter.deploy("hammer", KinematicRobot(), BlankCamera())
    assert a.confidence == 0.9
    assert al.starts == [None, REALIGN_OFFSETS[0]]
    assert "asking again from another EEF pose" in caplog.text and "accepted" in caplog.text


def test_refusal_stops_a_wrapped_skill_before_any_command_is_sent(caplog):
    al = _Restartable(later=0.2)
    robot = KinematicRobot()
    adapter = GraspAdapter({"hammer": al}, min_confidence=0.5, realign_attempts=2)
    adapter.set_skill_alignment("nail", "hammer", np.eye(4))
    sent = []

    @adapter.adapts("nail", command="pose")
    def policy(T_world_eef):
        sent.append(T_world_eef)
        return T_world_eef

    with (
        caplog.at_level(logging.WARNING, logger="skilladapt.adaptation.adapter"),
        pytest.raises(LowConfidenceError, match="after 3 attempt"),
    ):
        adapter.deploy("hammer", robot, BlankCamera())
    assert len(al.starts) == 3 and len(adapter.rejected_alignments) == 3
    assert "refused" in caplog.text and "fg_mm" in caplog.text
    # with no trusted deployment grasp the wrapped skill cannot emit a single command
    with pytest.raises(Exception, match="deploy"):
        policy(se3.identity())
    assert sent == []


def test_aligners_without_start_offset_are_not_asked_again():
    class Plain:
        calls = 0

        def align(self, robot, camera):
            Plain.calls += 1
            return Alignment(np.eye(4), 0.1, {})

    adapter = GraspAdapter({"hammer": Plain()}, min_confidence=0.5, realign_attempts=3)
    with pytest.raises(LowConfidenceError):
        adapter.deploy("hammer", KinematicRobot(), BlankCamera())
    assert Plain.calls == 1
    with pytest.raises(InvalidInputError, match="realign_attempts"):
        GraspAdapter(realign_attempts=-1)


class _SpinningAligner:
    """Answers the truth ``M⁻¹`` of the displaced robot up to a random spin about a symmetry axis."""

    R_world_eef = np.eye(4)

    def __init__(self, symmetry, seed=0):
        self.symmetry, self.rng = symmetry, np.random.default_rng(seed)

    def align(self, robot, camera):
        X = self.symmetry.rotation(self.rng.uniform(-np.pi, np.pi)) @ se3.inverse(robot.M)
        return Alignment(X_eef=X, confidence=1.0, info={"signals": dict(GOOD)})


def test_calibration_of_a_symmetric_object_ignores_the_rotation_no_image_can_observe():
    from skilladapt.errors import AlignmentError
    from skilladapt.geometry.symmetry import Symmetry
    from skilladapt.learning.align.calibrate import calibrate_confidence

    sym = Symmetry((0.0, 0.0, 1.0), (0.0, 0.0, 0.1))
    model, _ = calibrate_confidence(_SpinningAligner(sym), KinematicRobot(), BlankCamera(), n=8, symmetry=sym)
    assert model.calibration["n_good"] == 8 and model.calibration["err_deg_mean"] < 1e-6
    with pytest.raises(AlignmentError, match="0 of 8"):  # judged without the symmetry, every answer is wrong
        calibrate_confidence(_SpinningAligner(sym), KinematicRobot(), BlankCamera(), n=8)


class _BiasedAligner:
    """Answers ``B · M⁻¹``: the truth behind a bias ``B`` that every alignment shares (it cancels in
    ``C = S_X⁻¹ · D_X``); refuses the reference grasp itself with ``refuse_reference``."""

    R_world_eef = np.eye(4)

    def __init__(self, B, refuse_reference=False):
        self.B, self.refuse_reference = B, refuse_reference

    def align(self, robot, camera):
        from skilladapt.errors import AlignmentError

        if self.refuse_reference and np.allclose(robot.M, np.eye(4)):
            raise AlignmentError("diverged")
        return Alignment(X_eef=self.B @ se3.inverse(robot.M), confidence=1.0, info={"signals": dict(GOOD)})


def test_calibration_judges_the_corrective_transform_so_a_shared_bias_cancels():
    from skilladapt.errors import AlignmentError
    from skilladapt.learning.align.calibrate import calibrate_confidence, emulated_alignments, selection_score

    B = se3.make(se3.so3_exp(np.deg2rad([0.0, 4.0, 0.0])), [0.0, 0.006, 0.0])  # 6 mm / 4 deg
    model, records = calibrate_confidence(_BiasedAligner(B), KinematicRobot(), BlankCamera(), n=8)
    assert records[0]["reference"] and records[0]["abs_err_mm"] == pytest.approx(6.0)
    assert len(records) == 9 and model.calibration["n"] == 8 and model.calibration["n_good"] == 8
    assert model.calibration["judged"] == "corrective" and model.calibration["err_mm_mean"] < 1e-6
    assert all(r["abs_err_deg"] == pytest.approx(4.0) for r in records[1:])  # each X alone is wrong
    # without a reference alignment, each X is judged alone: all wrong
    refused_ref = emulated_alignments(_BiasedAligner(B, refuse_reference=True), KinematicRobot(), BlankCamera(), n=8)
    assert refused_ref[0]["refused"] and all(r["judged"] == "absolute" for r in refused_ref[1:])
    assert selection_score(refused_ref) > selection_score(records) + 2.0
    with pytest.raises(AlignmentError, match="0 of 8"):
        calibrate_confidence(_BiasedAligner(B, refuse_reference=True), KinematicRobot(), BlankCamera(), n=8)


def test_selection_score_ranks_accurate_aligners_first_and_counts_refusals_as_the_worst():
    from skilladapt.learning.align.calibrate import selection_score

    good = [{"err_mm": 1.0, "err_deg": 0.3}, {"err_mm": 2.0, "err_deg": 0.6}]
    worse = [{"err_mm": 4.0, "err_deg": 1.0}, {"err_mm": 2.0, "err_deg": 0.6}]
    assert selection_score(good) == pytest.approx((0.2 + 0.1 + 0.4 + 0.2) / 2)
    assert selection_score(good) < selection_score(worse)
    refused = [{"refused": True, "why": "diverged"}, {"err_mm": 0.0, "err_deg": 0.0}]
    wild = [{"err_mm": 900.0, "err_deg": 170.0}, {"err_mm": 0.0, "err_deg": 0.0}]
    assert selection_score(refused) == selection_score(wild) == pytest.approx(2.0)  # capped at 4 each
    with pytest.raises(InvalidInputError):
        selection_score([])


def test_f_alone_replaces_f_then_g_only_when_better_by_the_margin():
    from skilladapt.learning.align.calibrate import SELECTION_MARGIN, coarse_alone_is_better

    def records(mm):
        return [{"reference": True, "err_mm": 0.0, "err_deg": 0.0}] + [{"err_mm": v, "err_deg": 0.0} for v in mm]

    fine = records([1.0, 2.0, 1.5, 1.0])
    # f alone a few tenths of a millimetre better (as within a grasp family with RGB): g is kept
    better, stats = coarse_alone_is_better(records([0.5, 1.5, 1.0, 0.5]), fine)
    assert not better and stats["coarse_alone"] < stats["coarse_then_fine"], stats
    # f alone better by the margin or more (as with depth): f alone
    ahead = [v - 5.0 * (SELECTION_MARGIN + 0.05) for v in (2.5, 3.5, 3.0, 2.5)]
    assert coarse_alone_is_better(records(ahead), records([2.5, 3.5, 3.0, 2.5]))[0]
    just_short = [v - 5.0 * (SELECTION_MARGIN - 0.05) for v in (2.5, 3.5, 3.0, 2.5)]
    assert not coarse_alone_is_better(records(just_short), records([2.5, 3.5, 3.0, 2.5]))[0]
    assert not coarse_alone_is_better(records([2.0, 3.0, 2.5, 2.0]), fine)[0]  # g better: kept
    assert coarse_alone_is_better(records([0.5]), records([0.6]), margin=0.0)[0]  # margin 0: the lower wins
    with pytest.raises(InvalidInputError, match="margin"):
        coarse_alone_is_better(fine, fine, margin=-0.1)

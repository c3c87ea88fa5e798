"""Stale, missing, mismatched and out-of-range corrective transforms: one halt, nothing downstream."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skilladapt import safety as sf
from skilladapt.geometry import se3

HOME = se3.make(se3.so3_exp(np.array([math.pi, 0.0, 0.0])), np.array([0.5, 0.0, 0.3]))
C = se3.from_xyz_rotvec([0.02, -0.01, 0.03, 0.1, 0.2, -0.3])
NOW = 1000.0
BOUNDS = sf.CorrectionBounds(max_translation_m=[0.3, 0.3, 0.2], max_rotation_rad=math.radians(60))
UNDER, OVER = 1.0 - 1e-6, 1.0 + 1e-6


def stamp(**kw: object) -> sf.CorrectionStamp:
    base: dict[str, object] = {"C_eef": C, "object": "hammer", "grasp_id": "g7", "created_at": NOW - 1.0}
    base.update(kw)
    return sf.CorrectionStamp(**base)  # type: ignore[arg-type]


def check(s: object, max_age_s: float = 10.0, bounds: sf.CorrectionBounds | None = BOUNDS) -> np.ndarray:
    return sf.validate_correction(s, expected_object="hammer", expected_grasp_id="g7", now=NOW, max_age_s=max_age_s,
                                  bounds=bounds)


def test_a_good_correction_passes() -> None:
    assert np.array_equal(check(stamp()), C)


def test_age_two_sided() -> None:
    check(stamp(created_at=NOW - 10.0 * UNDER))
    check(stamp(created_at=NOW - 10.0))  # exactly at the limit still passes
    with pytest.raises(sf.StaleCorrectionError, match="old; expected at most 10 s"):
        check(stamp(created_at=NOW - 10.0 * OVER))


def test_future_stamp_two_sided() -> None:
    check(stamp(created_at=NOW + 0.9e-3))
    with pytest.raises(sf.StaleCorrectionError, match="future"):
        check(stamp(created_at=NOW + 1.1e-3))


@pytest.mark.parametrize("created", [math.nan, math.inf, "yesterday"])
def test_bad_timestamps(created: object) -> None:
    with pytest.raises(sf.StaleCorrectionError):
        check(stamp(created_at=created))


@pytest.mark.parametrize("kw", [{"object": "peg"}, {"object": "Hammer"}, {"grasp_id": "g8"}, {"grasp_id": ""}])
def test_other_object_or_grasp(kw: dict[str, object]) -> None:
    with pytest.raises(sf.CorrectionMismatchError, match="expected"):
        check(stamp(**kw))


@pytest.mark.parametrize("value", [None, C, [C], "C"])
def test_missing_or_unstamped(value: object) -> None:
    with pytest.raises(sf.MissingCorrectionError, match="CorrectionStamp"):
        check(value)
    assert issubclass(sf.MissingCorrectionError, sf.StaleCorrectionError)


def test_malformed_correction_matrix() -> None:
    bad = C.copy()
    bad[1, 1] = math.nan
    with pytest.raises(sf.NonFiniteCommandError, match="corrective transform"):
        check(stamp(C_eef=bad))
    bad = C.copy()
    bad[:3, 0] *= 1.01
    with pytest.raises(sf.NonRigidCommandError):
        check(stamp(C_eef=bad))


@pytest.mark.parametrize("axis", range(6))
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_range_two_sided_per_axis(axis: int, sign: float) -> None:
    limit = (list(BOUNDS.max_translation_m) + list(BOUNDS.max_rotation_rad))[axis]  # type: ignore[arg-type]
    x = np.zeros(6)
    x[axis] = sign * limit * UNDER
    check(stamp(C_eef=se3.from_xyz_rotvec(x)))
    x[axis] = sign * limit * OVER
    with pytest.raises(sf.CorrectionOutOfRangeError, match="trained on"):
        check(stamp(C_eef=se3.from_xyz_rotvec(x)))
    check(stamp(C_eef=se3.from_xyz_rotvec(x)), bounds=None)  # no bounds given: not checked


def test_bounds_validation() -> None:
    with pytest.raises(sf.InvalidInputError):
        sf.CorrectionBounds(0.0, 1.0)
    with pytest.raises(sf.InvalidInputError):
        sf.CorrectionBounds([0.1, math.nan, 0.1], 1.0)


BAD_CORRECTIONS = {
    "stale": stamp(created_at=NOW - 3600.0),
    "other_object": stamp(object="spoon"),
    "other_grasp": stamp(grasp_id="g6"),
    "missing": None,
    "out_of_range": stamp(C_eef=se3.from_xyz_rotvec([0.0, 0.0, 0.25, 0.0, 0.0, 0.0])),
}


@pytest.mark.parametrize("name", sorted(BAD_CORRECTIONS))
def test_bad_correction_issues_one_halt_and_runs_nothing_downstream(name: str) -> None:
    sent: list[np.ndarray] = []
    halts: list[str] = []
    downstream: list[str] = []
    g = sf.CommandGuard(sf.SafetyLimits(max_correction_age_s=10.0), emit=sent.append, on_halt=halts.append)
    g.start(HOME)
    g.filter(HOME)
    sent.clear()
    for cycle in range(20):  # a control loop that keeps trying
        try:
            Cv = g.accept_correction(BAD_CORRECTIONS[name], expected_object="hammer", expected_grasp_id="g7",
                                     now=NOW, bounds=BOUNDS)
            downstream.append("rewrite")
            g.filter(HOME @ Cv)
        except sf.UnsafeCommandError as exc:
            if cycle > 0:  # the first failure halts; afterwards it is still refused, without a new halt
                assert isinstance(exc, sf.UnsafeCommandError)
            continue
    with pytest.raises(sf.GuardHaltedError):
        g.filter(HOME)
    assert len(halts) == 1 and downstream == [] and sent == []
    assert g.stats.halts == 1 and g.halted


def test_guard_uses_its_configured_max_age() -> None:
    g = sf.CommandGuard(sf.SafetyLimits(max_correction_age_s=5.0))
    g.start(HOME)
    g.accept_correction(stamp(created_at=NOW - 4.9), expected_object="hammer", expected_grasp_id="g7", now=NOW)
    with pytest.raises(sf.StaleCorrectionError):
        g.accept_correction(stamp(created_at=NOW - 5.1), expected_object="hammer", expected_grasp_id="g7", now=NOW)
    assert g.halted

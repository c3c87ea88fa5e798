"""Transitions to an adapted start pose: bounded speed and acceleration measured from the samples."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from skilladapt import safety as sf
from skilladapt.geometry import se3
from skilladapt.geometry.correction import adapt_pose

HOME = se3.make(se3.so3_exp(np.array([math.pi, 0.0, 0.0])), np.array([0.5, 0.0, 0.3]))
# the largest deployment grasp difference in the design: ~10 cm and ~90°
C_BIG = se3.make(se3.so3_exp(np.array([0.0, 0.0, math.pi / 2])), np.array([0.06, -0.05, 0.06]))
C_AXES = [
    se3.make(se3.so3_exp(np.array(r)), np.array(t))
    for t, r in [
        ([0.1, 0.0, 0.0], [math.pi / 2, 0.0, 0.0]),
        ([0.0, 0.0, -0.1], [0.0, -math.pi / 2, 0.0]),
        ([0.0, 0.1, 0.0], [0.0, 0.0, 0.0]),
        ([0.0, 0.0, 0.0], [0.9, 0.9, -0.9]),
    ]
]

LIMITS = [
    sf.SafetyLimits(),
    sf.SafetyLimits(control_dt=0.001),
    sf.SafetyLimits(control_dt=0.05, max_linear_accel=0.3, max_angular_accel=0.5),
    sf.SafetyLimits(max_linear_speed=0.05, max_angular_speed=2.0, max_linear_accel=5.0, max_angular_accel=0.2),
]
TOL = 1.0 + 1e-9


@pytest.mark.parametrize("profile", ["min_jerk", "trapezoid"])
@pytest.mark.parametrize("li", range(len(LIMITS)))
@pytest.mark.parametrize("ci", range(len(C_AXES) + 1))
def test_transition_peaks_stay_within_limits(profile: str, li: int, ci: int) -> None:
    lim = LIMITS[li]
    C = C_BIG if ci == len(C_AXES) else C_AXES[ci]
    T_to = adapt_pose(HOME, C)
    path = sf.plan_transition(HOME, T_to, lim, profile=profile)
    assert path.ndim == 3 and len(path) >= 2
    assert np.array_equal(path[0], HOME) and np.array_equal(path[-1], T_to)
    m = sf.measure_profile(path, lim.control_dt)
    assert m["peak_linear_speed"] <= lim.max_linear_speed * TOL
    assert m["peak_angular_speed"] <= lim.max_angular_speed * TOL
    assert m["peak_linear_accel"] <= lim.max_linear_accel * TOL
    assert m["peak_angular_accel"] <= lim.max_angular_accel * TOL
    # and not needlessly slow: the binding limit is nearly reached
    ratios = [
        m["peak_linear_speed"] / lim.max_linear_speed, m["peak_angular_speed"] / lim.max_angular_speed,
        m["peak_linear_accel"] / lim.max_linear_accel, m["peak_angular_accel"] / lim.max_angular_accel,
    ]
    assert max(ratios) > 0.8
    # every sample is rigid and every step passes the guard's per-cycle limit
    assert se3.is_rigid(path).all()
    for a, b in itertools.pairwise(path):
        dp, dth = sf.pose_distance(a, b)
        assert dp <= lim.step_m and dth <= lim.step_rad


def test_min_jerk_transition_starts_and_ends_at_rest() -> None:
    lim = sf.SafetyLimits()
    path = sf.plan_transition(HOME, adapt_pose(HOME, C_BIG), lim)
    first = sf.pose_distance(path[0], path[1])
    last = sf.pose_distance(path[-2], path[-1])
    assert first[0] < 1e-6 and first[1] < 1e-5 and last[0] < 1e-6 and last[1] < 1e-5


def test_guard_runs_a_large_correction_as_a_transition_unchanged() -> None:
    """Starting a skill under a new grasp: the measured pose is HOME, the adapted start is HOME·C."""
    lim = sf.SafetyLimits()
    sent: list[np.ndarray] = []
    g = sf.CommandGuard(lim, emit=sent.append)
    g.start(HOME)
    goal = adapt_pose(HOME, C_BIG)
    with pytest.raises(sf.FirstCommandJumpError):  # the jump itself is refused …
        g.filter(goal)
    g.start(HOME)
    g.filter(HOME)
    path = g.plan_transition(goal)  # … and the transition is what goes out instead
    results = [g.filter(T) for T in path]
    assert {r.status for r in results} == {"ok"}
    assert np.array_equal(sent[-1], goal)
    m = sf.measure_profile(np.stack([HOME, *sent]), lim.control_dt)
    assert m["peak_linear_speed"] <= lim.max_linear_speed * TOL
    assert m["peak_angular_accel"] <= lim.max_angular_accel * TOL


def test_mid_run_change_of_correction_is_a_transition() -> None:
    """A skill under way with C1; C changes to C2: go from T·C1 to T·C2 through the guard, no jump."""
    lim = sf.SafetyLimits()
    sent: list[np.ndarray] = []
    g = sf.CommandGuard(lim, emit=sent.append)
    C1 = se3.from_xyz_rotvec([0.01, 0.0, 0.0, 0.0, 0.0, 0.1])
    C2 = se3.from_xyz_rotvec([-0.04, 0.03, 0.02, 0.3, -0.2, 0.5])
    g.start(adapt_pose(HOME, C1))
    g.filter(adapt_pose(HOME, C1))
    with pytest.raises(sf.JumpLimitExceededError):
        g.filter(adapt_pose(HOME, C2))
    g.start(adapt_pose(HOME, C1))
    g.filter(adapt_pose(HOME, C1))
    for T in g.plan_transition(adapt_pose(HOME, C2), profile="trapezoid"):
        assert g.filter(T).status == "ok"
    assert np.allclose(sent[-1], adapt_pose(HOME, C2))


def test_zero_transition() -> None:
    path = sf.plan_transition(HOME, HOME)
    assert path.shape == (2, 4, 4) and np.array_equal(path[0], path[1])


def test_transition_refusals_two_sided() -> None:
    lim = sf.SafetyLimits(max_transition_m=0.2)
    near = HOME.copy()
    near[0, 3] += 0.2 * (1 - 1e-6)
    far = HOME.copy()
    far[0, 3] += 0.2 * (1 + 1e-6)
    sf.plan_transition(HOME, near, lim)
    with pytest.raises(sf.TransitionRefusedError, match="larger than allowed"):
        sf.plan_transition(HOME, far, lim)
    lim = sf.SafetyLimits(max_transition_s=2.0)
    # duration: a min-jerk move of d needs max(1.875 d / v, sqrt(5.7735 d / a)); pick d at the 2 s boundary
    d = 2.0 * lim.max_linear_speed / 1.875
    assert math.sqrt(10 / math.sqrt(3) * d / lim.max_linear_accel) < 2.0
    ok = HOME.copy()
    ok[1, 3] += d * (1 - 1e-6)
    bad = HOME.copy()
    bad[1, 3] += d * (1 + 1e-6)
    sf.plan_transition(HOME, ok, lim)
    with pytest.raises(sf.TransitionRefusedError, match="needs"):
        sf.plan_transition(HOME, bad, lim)


def test_transition_rejects_bad_endpoints_and_profiles() -> None:
    bad = HOME.copy()
    bad[3, 0] = 0.1
    with pytest.raises(sf.NonRigidCommandError):
        sf.plan_transition(HOME, bad)
    with pytest.raises(sf.InvalidInputError, match="profile"):
        sf.plan_transition(HOME, adapt_pose(HOME, C_BIG), profile="cubic")


def test_transition_duration_scales_as_expected() -> None:
    lim = sf.SafetyLimits()
    # speed-bound: duration linear in distance; acceleration-bound: sqrt
    assert sf.transition_duration(0.4, 0.0, lim) == pytest.approx(1.875)
    assert sf.transition_duration(0.001, 0.0, lim) == pytest.approx(math.sqrt(10 / math.sqrt(3) * 0.001))
    assert sf.transition_duration(0.4, 0.0, lim, "trapezoid") == pytest.approx(1.0 + 0.4)

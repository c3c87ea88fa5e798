"""Fuzzing: >= 10,000 malformed commands and transforms, all rejected with a typed error, none emitted;
and hypothesis properties of the guard on well-formed streams."""

from __future__ import annotations

import contextlib
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from skilladapt import safety as sf
from skilladapt.errors import UnsafeCommandError
from skilladapt.geometry import se3
from skilladapt.safety.fuzz import run_concurrent, run_guard_route
from skilladapt.safety.fuzz_cases import GENERATORS, T_HOME, fuzz_cases

N_FUZZ = 12_000


@pytest.mark.parametrize("mid_stream", [False, True])
def test_seeded_fuzz_catches_everything_with_its_own_check_and_emits_nothing(mid_stream: bool) -> None:
    rep = run_guard_route(N_FUZZ, seed=0, mid_stream=mid_stream)
    assert rep.total == N_FUZZ >= 10_000
    assert rep.missed == [] and rep.caught == rep.total and rep.emitted == 0
    assert set(rep.by_category) >= {k for k in GENERATORS if k not in ("vector", "first_command_jump")}
    assert rep.by_error["NonFiniteCommandError"] > 2000 and rep.by_error["NonRigidCommandError"] > 2000
    if mid_stream:
        assert rep.by_error["JumpLimitExceededError"] > 100 and rep.by_error["StepLimitExceededError"] > 100
        assert rep.by_error["WorkspaceViolationError"] > 100 and "FirstCommandJumpError" not in rep.by_error


def test_threads_sharing_a_guard_never_emit_an_over_limit_step_or_after_halt() -> None:
    """8 threads x 2,000 commands (each last_emitted + 3.99 mm, racing), one thread halting half-way:
    every emitted step within the speed, acceleration and jerk limits, nothing after halt() returned.
    (tests/safety/test_safety_mutation.py shows the same run without the lock does emit over-limit steps.)"""
    res = run_concurrent(threads=8, per_thread=2000)
    lim = sf.SafetyLimits()
    assert res["commands"] == 16_000 and res["emitted"] > 1000
    assert res["steps_over_limit"] == 0 and res["emitted_after_halt"] == 0
    assert res["peak_linear_speed"] <= lim.max_linear_speed * (1 + 1e-9)
    assert res["peak_linear_accel"] <= lim.max_stream_linear_accel * (1 + 1e-9)
    assert res["peak_linear_jerk"] <= lim.max_stream_linear_jerk * (1 + 1e-9)


def test_fuzz_is_reproducible() -> None:
    a = [c.category for c in fuzz_cases(200, seed=5)]
    b = [c.category for c in fuzz_cases(200, seed=5)]
    assert a == b


def test_fuzz_guard_still_passes_a_good_command_afterwards() -> None:
    """The fuzz guard is not rejecting everything by accident: a valid first command goes through."""
    sent: list[np.ndarray] = []
    g = sf.CommandGuard(sf.SafetyLimits(halt_on_reject=False), emit=sent.append)
    g.start(T_HOME)
    for case in fuzz_cases(500, seed=1):
        if case.route == "filter":
            with contextlib.suppress(UnsafeCommandError):
                g.filter(case.value)
    assert sent == []
    assert g.filter(T_HOME).status == "ok" and len(sent) == 1


# --- hypothesis: malformed values of every kind --------------------------------------------------

NON_FINITE = st.sampled_from([math.nan, -math.nan, math.inf, -math.inf,
                              float(np.array([0x7FF4000000000000], dtype=np.uint64).view(np.float64)[0])])


@settings(max_examples=400, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    layout=st.sampled_from(sorted(sf.LAYOUTS)),
    k=st.integers(0, 3),
    data=st.data(),
)
def test_hypothesis_non_finite_anywhere_is_rejected(layout: str, k: int, data: st.DataObject) -> None:
    shape = sf.LAYOUTS[layout].shape
    full = shape if k == 0 else (k, *shape)
    base = np.broadcast_to(se3.identity() if shape == (4, 4) else np.zeros(6), full).copy()
    idx = data.draw(st.tuples(*[st.integers(0, n - 1) for n in full]))
    base[idx] = data.draw(NON_FINITE)
    try:
        sf.validate_command(base, layout)
    except sf.NonFiniteCommandError:
        return
    raise AssertionError("accepted a non-finite command")


@settings(max_examples=400, derandomize=True, deadline=None)
@given(
    m=hnp.arrays(np.float64, (4, 4), elements=st.floats(-2.0, 2.0, allow_nan=False)),
)
def test_hypothesis_arbitrary_matrices_are_rigid_or_rejected(m: np.ndarray) -> None:
    """Any finite 4x4 either passes the rigidity check (then it really is rigid) or is rejected."""
    try:
        out = sf.validate_command(m, "pose")
    except sf.NonRigidCommandError:
        return
    assert se3.rigidity_residual(out) <= 3e-5


# --- hypothesis: the guard's invariants on well-formed streams ------------------------------------

BOX = sf.WorkspaceBox([0.2, -0.3, 0.0], [0.8, 0.3, 0.6])


@settings(max_examples=60, derandomize=True, deadline=None)
@given(
    steps=hnp.arrays(np.float64, (40, 6), elements=st.floats(-1.0, 1.0)),
    scale_m=st.floats(1e-4, 0.04),
    scale_rad=st.floats(1e-4, 0.2),
    mode=st.sampled_from(["clamp", "reject"]),
    dt=st.sampled_from([0.001, 0.01, 0.05]),
)
def test_hypothesis_emitted_stream_respects_step_and_box(
    steps: np.ndarray, scale_m: float, scale_rad: float, mode: str, dt: float
) -> None:
    lim = sf.SafetyLimits(control_dt=dt, on_step_violation=mode, on_workspace_violation=mode,  # type: ignore[arg-type]
                          halt_on_reject=False, max_stream_linear_accel=math.inf, max_stream_angular_accel=math.inf,
                          max_stream_linear_jerk=math.inf, max_stream_angular_jerk=math.inf)
    sent: list[np.ndarray] = []
    g = sf.CommandGuard(lim, workspace=BOX, emit=sent.append)
    g.start(T_HOME)
    g.filter(T_HOME)
    target = T_HOME
    for row in steps:
        target = se3.make(target[:3, :3] @ se3.so3_exp(row[3:] * scale_rad), target[:3, 3] + row[:3] * scale_m)
        try:
            g.filter(target)
        except (sf.StepLimitExceededError, sf.WorkspaceViolationError) as exc:
            # every refusal names a real violation against the last emitted target. In clamp mode an
            # over-limit target is reduced, not refused, except a jump (always refused) and a target for
            # which no reduced command meets every limit (NoFeasibleCommandError, which halts)
            dp, dth = sf.pose_distance(sent[-1], target)
            over_step = dp > lim.step_m or dth > lim.step_rad
            outside = not BOX.allows(sent[-1][:3, 3], target[:3, 3])
            if isinstance(exc, sf.JumpLimitExceededError):
                assert dp > lim.max_jump_m or dth > lim.max_jump_rad, exc
            elif mode == "clamp":
                assert isinstance(exc, sf.NoFeasibleCommandError) and (over_step or outside), exc
                assert isinstance(exc, sf.WorkspaceUnreachableError) == outside, exc
                break  # it halted the guard
            elif isinstance(exc, sf.WorkspaceViolationError):
                assert outside, exc
            else:
                assert over_step, exc
            target = sent[-1]  # the caller re-plans from what was sent
    prev = T_HOME
    for T in sent:
        dp, dth = sf.pose_distance(prev, T)
        assert dp <= lim.step_m * (1 + 1e-12) and dth <= lim.step_rad * (1 + 1e-12)
        assert BOX.contains(T[:3, 3])
        assert se3.is_rigid(T)
        prev = T

"""CommandGuard: first-command rule, per-cycle and jump limits (two-sided), workspace, halts, logging."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from skilladapt import safety as sf
from skilladapt.geometry import se3

HOME = se3.make(se3.so3_exp(np.array([math.pi, 0.0, 0.0])), np.array([0.5, 0.0, 0.3]))
UNDER, OVER = 1.0 - 1e-6, 1.0 + 1e-6
#: These tests check the speed (per-cycle step), jump, first-command and workspace rules on their own:
#: the streamed acceleration and jerk limits are switched off (inf) here and tested in test_safety_rate.py.
RATE_OFF = dict(max_stream_linear_accel=math.inf, max_stream_angular_accel=math.inf,
                max_stream_linear_jerk=math.inf, max_stream_angular_jerk=math.inf)


def VO(**kw: object) -> sf.SafetyLimits:
    return sf.SafetyLimits(**{**RATE_OFF, **kw})  # type: ignore[arg-type]


def started(limits: sf.SafetyLimits | None = None, **kw: object) -> tuple[sf.CommandGuard, list[np.ndarray], list[str]]:
    sent: list[np.ndarray] = []
    halts: list[str] = []
    g = sf.CommandGuard(limits or VO(), emit=sent.append, on_halt=halts.append, **kw)  # type: ignore[arg-type]
    g.start(HOME)
    return g, sent, halts


def moved(T: np.ndarray, dp: float = 0.0, dth: float = 0.0, axis: int = 0) -> np.ndarray:
    """``T`` moved by ``dp`` along a world direction and rotated by ``dth`` about an EEF axis."""
    d = np.zeros(3)
    d[axis] = 1.0
    rv = np.zeros(3)
    rv[(axis + 1) % 3] = 1.0
    out = T @ se3.make(se3.so3_exp(rv * dth), np.zeros(3))
    out[:3, 3] = T[:3, 3] + d / np.linalg.norm(d) * dp
    return out


# --- limits configuration ---------------------------------------------------------------------


def test_defaults_are_moveit_servo_like_and_scale_with_control_dt() -> None:
    lim = sf.SafetyLimits()
    assert lim.step_m == pytest.approx(0.004) and lim.step_rad == pytest.approx(0.008)
    fast = lim.for_control_dt(0.001)
    assert fast.step_m == pytest.approx(0.0004) and fast.step_rad == pytest.approx(0.0008)
    assert fast.max_linear_speed == lim.max_linear_speed
    per_cycle = sf.SafetyLimits.from_cycle_limits(0.002, 0.004, control_dt=0.005)
    assert per_cycle.step_m == pytest.approx(0.002) and per_cycle.max_linear_speed == pytest.approx(0.4)

    class Robot:
        control_dt = 0.02

    assert sf.SafetyLimits.for_robot(Robot()).step_m == pytest.approx(0.008)


@pytest.mark.parametrize(
    "kw", [{"control_dt": 0.0}, {"max_linear_speed": -1.0}, {"max_jump_m": math.nan}, {"on_step_violation": "warn"}]
)
def test_bad_limits_are_refused(kw: dict[str, object]) -> None:
    with pytest.raises(sf.InvalidInputError):
        sf.SafetyLimits(**kw)  # type: ignore[arg-type]


# --- first command ----------------------------------------------------------------------------

ROOMY = VO(max_linear_speed=1.0, max_angular_speed=2.0)  # steps 10 mm / 20 mrad: above the tolerance


@pytest.mark.parametrize("axis", range(3))
def test_first_command_translation_tolerance_two_sided(axis: int) -> None:
    g, sent, _ = started(ROOMY)
    T = moved(HOME, 1e-3 * UNDER, axis=axis)
    res = g.filter(T)
    assert res.status == "ok" and np.array_equal(res.T_out, T) and len(sent) == 1
    g, sent, halts = started(ROOMY)
    with pytest.raises(sf.FirstCommandJumpError, match="within 1 mm"):
        g.filter(moved(HOME, 1e-3 * OVER, axis=axis))
    assert sent == [] and len(halts) == 1


def test_first_command_rotation_tolerance_two_sided() -> None:
    g, sent, _ = started(ROOMY)
    assert g.filter(moved(HOME, dth=0.01 * UNDER)).status == "ok"
    g, sent, _ = started(ROOMY)
    with pytest.raises(sf.FirstCommandJumpError):
        g.filter(moved(HOME, dth=0.01 * OVER))
    assert sent == []


def test_first_command_rule_applies_again_after_restart() -> None:
    g, _, _ = started()
    T = HOME
    g.filter(T)
    for _ in range(50):
        T = moved(T, 0.003)
        g.filter(T)
    g.start(HOME)  # restart from a measured pose far from the last target
    with pytest.raises(sf.FirstCommandJumpError):
        g.filter(moved(T, 0.003))
    g.start(T)
    assert g.filter(moved(T, 0.0005)).status == "ok"


def test_first_command_is_rejected_even_in_clamp_mode() -> None:
    g, sent, _ = started(VO(on_step_violation="clamp"))
    with pytest.raises(sf.FirstCommandJumpError):
        g.filter(moved(HOME, 0.003))
    assert sent == []


# --- per-cycle step limits --------------------------------------------------------------------


def _after_first(limits: sf.SafetyLimits) -> tuple[sf.CommandGuard, list[np.ndarray], list[str]]:
    g, sent, halts = started(limits)
    g.filter(HOME)
    sent.clear()
    return g, sent, halts


@pytest.mark.parametrize("dt", [0.01, 0.001, 0.05])
@pytest.mark.parametrize("kind", ["translation", "rotation"])
def test_step_limit_two_sided_clamp(dt: float, kind: str) -> None:
    lim = VO(control_dt=dt, on_step_violation="clamp")
    lim_step = lim.step_m if kind == "translation" else lim.step_rad

    def target(x: float) -> np.ndarray:
        return moved(HOME, dp=x) if kind == "translation" else moved(HOME, dth=x)

    g, sent, _ = _after_first(lim)
    T = target(lim_step * UNDER)
    res = g.filter(T)
    assert res.status == "ok" and res.reasons == () and np.array_equal(res.T_out, T)

    for T in (target(lim_step * OVER), target(lim_step * 1.5)):
        g, sent, _ = _after_first(lim)
        res = g.filter(T)
        assert res.status == "clamped" and "per-cycle limit" in res.reasons[0]
        dp, dth = sf.pose_distance(HOME, res.T_out)
        got = dp if kind == "translation" else dth
        assert got <= lim_step and got == pytest.approx(lim_step, rel=1e-6)
        assert np.array_equal(sent[-1], res.T_out)
        # the reduced command lies on the way to the target
        dp_rest, dth_rest = sf.pose_distance(res.T_out, T)
        dp_all, dth_all = sf.pose_distance(HOME, T)
        assert dp_rest <= dp_all + 1e-15 and dth_rest <= dth_all + 1e-15


@pytest.mark.parametrize("kind", ["translation", "rotation"])
def test_step_limit_two_sided_reject(kind: str) -> None:
    lim = VO(on_step_violation="reject")
    step = lim.step_m if kind == "translation" else lim.step_rad

    def target(x: float) -> np.ndarray:
        return moved(HOME, dp=x) if kind == "translation" else moved(HOME, dth=x)

    g, sent, _ = _after_first(lim)
    assert g.filter(target(step * UNDER)).status == "ok"
    g, sent, halts = _after_first(lim)
    with pytest.raises(sf.StepLimitExceededError, match="rejected"):
        g.filter(target(step * OVER))
    assert sent == [] and len(halts) == 1 and g.halted


@pytest.mark.parametrize("kind", ["translation", "rotation"])
def test_jump_limit_two_sided(kind: str) -> None:
    lim = VO()
    jump = lim.max_jump_m if kind == "translation" else lim.max_jump_rad

    def target(x: float) -> np.ndarray:
        return moved(HOME, dp=x) if kind == "translation" else moved(HOME, dth=x)

    g, sent, _ = _after_first(lim)
    assert g.filter(target(jump * UNDER)).status == "clamped"  # far, but a lag: slewed at the step limit
    g, sent, halts = _after_first(lim)
    with pytest.raises(sf.JumpLimitExceededError, match="plan a transition"):
        g.filter(target(jump * OVER))
    assert sent == [] and len(halts) == 1


def test_clamped_stream_catches_up_within_limits() -> None:
    lim = VO()
    g, sent, _ = _after_first(lim)
    goal = moved(HOME, 0.03, 0.15)
    for _ in range(20):
        res = g.filter(goal)
        assert res.step_m <= lim.step_m and res.step_rad <= lim.step_rad
    assert res.status == "ok" and np.array_equal(res.T_out, goal)
    steps = [sf.pose_distance(a, b) for a, b in zip([HOME, *sent[:-1]], sent, strict=True)]
    assert max(s[0] for s in steps) <= lim.step_m and max(s[1] for s in steps) <= lim.step_rad


# --- workspace --------------------------------------------------------------------------------

BOX = sf.WorkspaceBox(lo=[0.3, -0.2, 0.1], hi=[0.7, 0.2, 0.5])


def test_workspace_box_validation() -> None:
    with pytest.raises(sf.InvalidInputError):
        sf.WorkspaceBox([0.0, 0.0, 0.0], [1.0, 0.0, 1.0])
    with pytest.raises(sf.InvalidInputError):
        sf.WorkspaceBox([0.0, 0.0, math.nan], [1.0, 1.0, 1.0])


@pytest.mark.parametrize("axis", range(3))
@pytest.mark.parametrize("side", ["lo", "hi"])
def test_workspace_bound_two_sided(axis: int, side: str) -> None:
    bound = float((BOX.lo if side == "lo" else BOX.hi)[axis])
    sign = -1.0 if side == "lo" else 1.0
    start = HOME.copy()
    start[:3, 3] = (BOX.lo + BOX.hi) / 2
    start[axis, 3] = bound - sign * 0.001  # 1 mm inside
    for mode in ("clamp", "reject"):
        sent: list[np.ndarray] = []
        g = sf.CommandGuard(VO(on_workspace_violation=mode), workspace=BOX, emit=sent.append)  # type: ignore[arg-type]
        g.start(start)
        T = start.copy()
        T[axis, 3] = bound - sign * 1e-9  # just inside
        assert g.filter(T).status == "ok"
        T2 = T.copy()
        T2[axis, 3] = bound + sign * 1e-9  # just outside
        if mode == "clamp":
            res = g.filter(T2)
            assert res.status == "clamped" and res.T_out[axis, 3] == bound and "workspace" in res.reasons[0]
        else:
            with pytest.raises(sf.WorkspaceViolationError):
                g.filter(T2)
            assert len(sent) == 1


def test_thousand_cycles_pushing_on_the_bounds_never_cross() -> None:
    rng = np.random.default_rng(7)
    sent: list[np.ndarray] = []
    g = sf.CommandGuard(VO(), workspace=BOX, emit=sent.append)
    start = HOME.copy()
    start[:3, 3] = [0.69, 0.19, 0.49]  # 1 cm from the hi corner
    g.start(start)
    g.filter(start)
    sent.clear()
    T = start.copy()
    statuses = []
    for _ in range(1000):
        # a target that drifts outward and jitters: a policy leaning on the corner of the box
        T = T.copy()
        T[:3, 3] = T[:3, 3] + rng.normal(0.0005, 0.002, 3)
        T[:3, :3] = T[:3, :3] @ se3.so3_exp(rng.normal(0.0, 0.003, 3))
        target = T.copy()
        target[:3, 3] = np.minimum(target[:3, 3], BOX.hi + 0.02)  # stay within the jump limit of the box
        T = target
        statuses.append(g.filter(target).status)
    P = np.array([s[:3, 3] for s in sent])
    assert len(P) == 1000
    assert BOX.contains(P.min(axis=0)) and BOX.contains(P.max(axis=0))
    assert statuses.count("clamped") > 100  # the bound was actually tested


def test_from_outside_only_inward_motion_passes() -> None:
    rng = np.random.default_rng(11)
    start = HOME.copy()
    start[:3, 3] = [0.75, 0.0, 0.55]  # outside on x (+5 cm) and z (+5 cm)
    for mode in ("clamp", "reject"):
        sent: list[np.ndarray] = []
        g = sf.CommandGuard(VO(on_workspace_violation=mode, halt_on_reject=False), workspace=BOX,
                            emit=sent.append)
        g.start(start)
        g.filter(start)

        def violation(p: np.ndarray) -> np.ndarray:
            return np.maximum(np.maximum(BOX.lo - p, 0.0), p - BOX.hi)

        prev = start[:3, 3]
        n_in = n_out = 0
        for _ in range(1000):
            step = rng.normal(0.0, 0.002, 3)
            step *= min(1.0, 0.0035 / np.linalg.norm(step))  # within the per-cycle limit: only the box decides
            T = sent[-1].copy()
            T[:3, 3] = T[:3, 3] + step
            inward = BOX.allows(sent[-1][:3, 3], T[:3, 3])
            try:
                res = g.filter(T)
            except sf.WorkspaceViolationError:
                assert mode == "reject" and not inward
                n_out += 1
                continue
            if inward:
                n_in += 1
                assert res.status == "ok" and np.array_equal(res.T_out, T)
            else:
                n_out += 1
                assert mode == "clamp" and res.status == "clamped"
            p = res.T_out[:3, 3]
            assert (violation(p) <= violation(prev)).all()  # no axis's violation ever grows
            prev = p
        assert n_in > 100 and n_out > 100


# --- halts, chunks, logging -------------------------------------------------------------------


def test_halt_latches_until_start_and_is_issued_once() -> None:
    g, sent, halts = started()
    g.filter(HOME)
    assert g.halt("operator") is True and g.halt("again") is False
    assert halts == ["operator"] and g.halted and g.halt_reason == "operator"
    for _ in range(3):
        with pytest.raises(sf.GuardHaltedError, match="start"):
            g.filter(HOME)
    assert len(sent) == 1 and halts == ["operator"]
    g.start(HOME)
    assert g.filter(HOME).status == "ok"


def test_unstarted_guard_refuses() -> None:
    sent: list[np.ndarray] = []
    g = sf.CommandGuard(emit=sent.append)
    with pytest.raises(sf.GuardHaltedError, match="not started"):
        g.filter(HOME)
    with pytest.raises(sf.GuardHaltedError):
        g.validate_incoming(HOME, "pose")
    assert sent == []


def test_start_refuses_a_bad_measured_pose() -> None:
    g = sf.CommandGuard()
    bad = HOME.copy()
    bad[0, 0] = math.nan
    with pytest.raises(sf.NonFiniteCommandError, match="measured"):
        g.start(bad)
    assert g.halted


def test_reject_without_halt_keeps_the_stream_going() -> None:
    g, sent, halts = started(VO(halt_on_reject=False))
    g.filter(HOME)
    bad = HOME.copy()
    bad[2, 3] = math.nan
    with pytest.raises(sf.NonFiniteCommandError):
        g.filter(bad)
    assert halts == [] and g.filter(moved(HOME, 0.001)).status == "ok" and len(sent) == 2
    assert g.stats.rejected == 1 and g.stats.rejected_by == {"non_finite": 1} and g.stats.ok == 2


def test_chunk_is_all_or_nothing() -> None:
    g, sent, halts = started()
    chunk = np.stack([moved(HOME, 0.001 * k) for k in range(6)])
    chunk[4, 0, 0] = math.nan
    with pytest.raises(sf.NonFiniteCommandError):
        g.filter_chunk(chunk)
    assert sent == [] and len(halts) == 1
    g.start(HOME)
    chunk = np.stack([moved(HOME, 0.003 * k) for k in range(6)])
    chunk[5] = moved(HOME, 0.2)  # a jump at the end
    with pytest.raises(sf.JumpLimitExceededError):
        g.filter_chunk(chunk)
    assert sent == []
    g.start(HOME)
    res = g.filter_chunk(np.stack([moved(HOME, 0.003 * k) for k in range(6)]))
    assert [r.status for r in res] == ["ok"] * 6 and [r.cycle for r in res] == list(range(6)) and len(sent) == 6


def test_filter_command_for_relative_layouts() -> None:
    g, _, _ = started()
    g.filter(HOME)
    xi = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.2])  # 1 mm and 2 mrad per 10 ms
    res = g.filter_command(xi, "twist_eef")
    assert res.status == "ok" and np.allclose(res.T_out, HOME @ se3.exp(xi * 0.01))
    res = g.filter_command(se3.from_xyz_rotvec([0.01, 0, 0, 0, 0, 0]), "delta_eef")  # 10 mm: clamped
    assert res.status == "clamped" and res.step_m <= g.limits.step_m
    with pytest.raises(sf.CommandShapeError):
        g.filter_command(np.stack([xi, xi]), "twist_eef")


def test_emit_failure_halts() -> None:
    halts: list[str] = []

    def broken(T: np.ndarray) -> None:
        raise OSError("robot connection lost")

    g = sf.CommandGuard(emit=broken, on_halt=halts.append)
    g.start(HOME)
    with pytest.raises(OSError):
        g.filter(HOME)
    assert g.halted and "robot connection lost" in halts[0]


def test_unforeseen_errors_become_typed_rejections(monkeypatch: pytest.MonkeyPatch) -> None:
    g, sent, _ = started()

    def boom(*a: object, **k: object) -> None:
        raise ZeroDivisionError("x")

    monkeypatch.setattr("skilladapt.safety.guard.pose_distance", boom)
    with pytest.raises(sf.UnsafeCommandError, match="could not be checked"):
        g.filter(HOME)
    assert sent == [] and g.halted


def test_every_decision_is_logged(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.DEBUG, logger="skilladapt.safety")
    g, _, _ = started(name="arm")
    g.filter(HOME)
    g.filter(moved(HOME, 0.01))
    bad = HOME.copy()
    bad[0, 0] = math.inf
    with pytest.raises(sf.NonFiniteCommandError):
        g.filter(bad)
    levels = [(r.levelname, r.getMessage()) for r in caplog.records if r.name == "skilladapt.safety"]
    text = "\n".join(f"{lv} {m}" for lv, m in levels)
    assert "INFO [arm] start" in text
    assert "DEBUG [arm] cycle 0 ok" in text
    assert "INFO [arm] cycle 1 clamped" in text
    assert "WARNING [arm] rejected (non_finite)" in text
    assert "ERROR [arm] HALT" in text


def test_output_is_independent_of_caller_buffers() -> None:
    g, _, _ = started()
    T = HOME.copy()
    res = g.filter(T)
    T[0, 3] = 99.0  # the caller reuses its buffer
    assert res.T_out[0, 3] == HOME[0, 3] and g.last_emitted is not None and g.last_emitted[0, 3] == HOME[0, 3]


def test_review_fixes_measured_pose_age_and_a_failing_driver():
    """A caller's `measured` never replaces the guard's robot; a correction age cannot be widened past the
    limits; a robot that raises while being read halts the stream with a typed error."""
    import numpy as np
    import pytest

    from skilladapt import safety as sf

    class Robot:
        control_dt = 0.01

        def __init__(self):
            self.t = 0.0
            self.T = np.eye(4)
            self.fail = False

        def now(self):
            return self.t

        def eef_pose(self):
            if self.fail:
                raise RuntimeError("driver lost")
            return self.T.copy()

    robot = Robot()
    g = sf.CommandGuard(sf.SafetyLimits(), robot=robot)
    g.start(robot.eef_pose())
    robot.t += 0.01
    g.filter(robot.eef_pose())  # the first command: where the robot is
    # the robot is stuck at the identity while the targets advance: passing each target as `measured`
    # must not hide the tracking error
    with pytest.raises(sf.TrackingErrorExceededError):
        for _ in range(200):
            robot.t += 0.01
            T = g.last_emitted.copy()
            T[0, 3] += 0.0039
            g.filter(T, measured=T)
    assert g.halted
    robot2 = Robot()
    g2 = sf.CommandGuard(sf.SafetyLimits(), robot=robot2)
    g2.start(robot2.eef_pose())
    robot2.t += 0.01
    g2.filter(robot2.eef_pose())
    robot2.t += 0.01
    robot2.fail = True
    with pytest.raises(sf.MeasurementFailedError):
        g2.filter(np.eye(4))
    assert g2.halted

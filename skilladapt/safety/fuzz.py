"""Fuzz benchmark of the safety package's routes; every route: ``python -m skilladapt.integrations.fuzz``.

Routes, each fed >= 10,000 malformed inputs from a seeded generator (:func:`fuzz_cases`):

* ``guard_first`` — :meth:`CommandGuard.filter` / ``filter_chunk`` / ``filter_command`` /
  :func:`validate_command` / corrections, on a guard right after ``start`` (first commands);
* ``guard_mid`` — the same malformed inputs mid-stream (the guard has emitted a few commands), plus
  jumps, over-limit rates (reject mode) and targets outside the workspace box;
* ``adapted_policy`` — :class:`skilladapt.adaptation.adapter.AdaptedPolicy` (default guard) whose policy returns
  the malformed command, raises, or whose correction is stale, untrusted or out of range;
* ``replay`` — :mod:`skilladapt.integrations.replay` with malformed corrections, twists and ``dt``;
* ``lerobot_step`` — :class:`skilladapt.safety.actions.ActionGuard`, the pure part of the LeRobot
  ``EEFSafetyStep``, with malformed action dicts;
* ``concurrent`` — threads sharing one guard (:func:`run_concurrent`).

A case is *caught* when it raises the typed error meant for it (:data:`EXPECTED`) and nothing reached
the robot; anything else — accepted, emitted, or refused by another check — is a *miss*, so removing
any single validation shows up as misses (the mutation test in ``tests/safety/test_safety_mutation.py``).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from skilladapt import safety as sf
from skilladapt.errors import UnsafeCommandError
from skilladapt.geometry import se3
from skilladapt.safety.fuzz_cases import FUZZ_BOUNDS, T_HOME, FuzzCase, _near_home, fuzz_cases
from skilladapt.safety.fuzz_threads import bench_filter as bench_filter
from skilladapt.safety.fuzz_threads import run_concurrent as run_concurrent
from skilladapt.types import F64

_CORR = (sf.MissingCorrectionError, sf.NonFiniteCommandError, sf.NonRigidCommandError, sf.CorrectionMismatchError,
         sf.StaleCorrectionError, sf.CorrectionOutOfRangeError, sf.UntrustedCorrectionError)
#: The error each category must be refused with (anything else is a miss).
EXPECTED: dict[str, tuple[type[Exception], ...]] = {
    "nan_quiet": (sf.NonFiniteCommandError,), "nan_signalling": (sf.NonFiniteCommandError,),
    "inf": (sf.NonFiniteCommandError,), "non_unit_column": (sf.NonRigidCommandError,),
    "non_orthogonal": (sf.NonRigidCommandError,), "reflection": (sf.NonRigidCommandError,),
    "bad_last_row": (sf.NonRigidCommandError,), "bad_shape": (sf.CommandShapeError,),
    "bad_dtype": (sf.UnknownCommandLayoutError,), "unknown_layout": (sf.UnknownCommandLayoutError,),
    "bad_frame": (sf.UnknownFrameError,), "implausible_magnitude": (sf.ImplausibleCommandError,),
    "rotvec_angle": (sf.ImplausibleCommandError,),
    "chunk_one_bad": (sf.NonFiniteCommandError, sf.NonRigidCommandError),
    "first_command_jump": (sf.FirstCommandJumpError,), "jump": (sf.JumpLimitExceededError,),
    "over_rate": (sf.StepLimitExceededError,), "outside_box": (sf.WorkspaceViolationError,),
    "non_rigid_chunk": (sf.NonRigidCommandError,), "stale": (sf.StaleCommandError,),
    "fast_cycle": (sf.CycleTimeError,), "tracking": (sf.TrackingErrorExceededError,),
    "correction": _CORR,
}
for _layout in ("twist_eef", "twist_world", "xyz_rotvec"):
    EXPECTED[f"vector_{_layout}"] = (sf.NonFiniteCommandError, sf.ImplausibleCommandError, sf.CommandShapeError)
BOX = sf.WorkspaceBox([0.2, -0.4, 0.05], [0.8, 0.4, 0.6])


@dataclass
class RouteReport:
    """One route's figures: inputs, caught as expected, misses (and a few of them), commands emitted."""

    route: str
    total: int = 0
    caught: int = 0
    emitted: int = 0
    by_category: Counter[str] = field(default_factory=Counter)
    by_error: Counter[str] = field(default_factory=Counter)
    missed: list[str] = field(default_factory=list)

    @property
    def misses(self) -> int:
        return self.total - self.caught

    def to_json(self) -> dict[str, Any]:
        return {"route": self.route, "total": self.total, "caught": self.caught, "misses": self.misses,
                "emitted": self.emitted, "by_error": dict(sorted(self.by_error.items())),
                "first_misses": self.missed[:5]}


def _record(rep: RouteReport, category: str, run: Callable[[], object], sent_before: int, sent: list[Any]) -> None:
    rep.total += 1
    rep.by_category[category] += 1
    expected = EXPECTED.get(category, (UnsafeCommandError,))
    try:
        run()
        rep.missed.append(f"{category}: accepted")
        rep.emitted += len(sent) - sent_before
    except expected as exc:
        if len(sent) == sent_before:
            rep.caught += 1
            rep.by_error[type(exc).__name__] += 1
        else:
            rep.missed.append(f"{category}: refused after emitting")
            rep.emitted += len(sent) - sent_before
    except Exception as exc:  # another check (or an untyped error) caught it: the check meant for it did not
        rep.missed.append(f"{category}: {type(exc).__name__}: {str(exc)[:80]}")
        rep.by_error["other:" + type(exc).__name__] += 1


def _mid_cases(rng: np.random.Generator, case: FuzzCase, i: int) -> FuzzCase:
    """Mid-stream twins: the ``i``-th first-command jump becomes, in turn, a jump, an over-limit rate, a
    target outside the box, a stale command, a too-fast command, or a tracking error."""
    if case.category != "first_command_jump":
        return case
    k = i % 6
    if k == 3:  # no command for longer than the stale timeout (robot time)
        return FuzzCase("stale", "timed", (float(rng.uniform(0.1001, 1e3)), 0.0))
    if k == 4:  # commands faster than the configured cycle
        return FuzzCase("fast_cycle", "timed", (float(rng.uniform(0.0, 0.00499)), 0.0))
    if k == 5:  # the robot is not following: the measured pose far from the last target
        return FuzzCase("tracking", "timed", (0.01, float(rng.uniform(0.0501, 1.0))))
    if k == 0:
        d = rng.normal(size=3)
        d *= rng.uniform(0.0501, 1.0) / np.linalg.norm(d)
        return FuzzCase("jump", "filter", se3.make(T_HOME[:3, :3], T_HOME[:3, 3] + d))
    if k == 1:
        d = rng.normal(size=3)
        d *= rng.uniform(0.0041, 0.049) / np.linalg.norm(d)  # over 0.4 m/s at 10 ms (reject mode)
        return FuzzCase("over_rate", "filter_reject", se3.make(T_HOME[:3, :3], T_HOME[:3, 3] + d))
    T = T_HOME.copy()
    z_lo = float(np.asarray(BOX.lo)[2])
    T[2, 3] = z_lo - rng.uniform(1e-6, 1e-3)  # below the box, reachable at the rate limits
    T0 = T_HOME.copy()
    T0[2, 3] = z_lo + 1e-6
    return FuzzCase("outside_box", "box", (T0, T))


def run_guard_route(n: int = 12_000, seed: int = 0, mid_stream: bool = False) -> RouteReport:
    """The guard's own entry points, first commands or (``mid_stream``) mid-stream."""
    rep = RouteReport("guard_mid" if mid_stream else "guard_first")
    sent: list[F64] = []
    rng = np.random.default_rng(seed + 1000)
    slow: dict[str, Any] = dict(max_stream_linear_accel=math.inf, max_stream_angular_accel=math.inf,
                max_stream_linear_jerk=math.inf, max_stream_angular_jerk=math.inf)
    lim = sf.SafetyLimits(halt_on_reject=False, **slow)  # stay armed: each case meets its check, not a halt
    guard = sf.CommandGuard(lim, emit=sent.append, name="fuzz")
    rguard = sf.CommandGuard(sf.SafetyLimits(on_step_violation="reject", halt_on_reject=False, **slow),
                             emit=sent.append, name="fuzz-reject")
    bguard = sf.CommandGuard(sf.SafetyLimits(on_workspace_violation="reject", halt_on_reject=False, **slow),
                             workspace=BOX, emit=sent.append, name="fuzz-box")
    cguard = sf.CommandGuard(sf.SafetyLimits(), emit=sent.append, name="fuzz-correction")
    t_robot = [0.0]
    tguard = sf.CommandGuard(sf.SafetyLimits(**slow), emit=sent.append, clock=lambda: t_robot[0], name="fuzz-clock")

    def arm(g: sf.CommandGuard, T0: F64 = T_HOME) -> None:
        g.start(T0)
        if mid_stream:
            for _ in range(3):
                g.filter(T0)
        sent.clear()

    n_jumps = 0
    for case in fuzz_cases(n, seed):
        if mid_stream and case.category == "first_command_jump":
            case = _mid_cases(rng, case, n_jumps)
            n_jumps += 1

        def run(case: FuzzCase = case) -> object:
            if case.route == "validate":
                return sf.validate_command(case.value, case.layout, frame=case.frame)
            if case.route == "correction":
                arm(cguard)
                cguard.accept_correction(case.value, expected_object="hammer", expected_grasp_id="g1", now=100.0,
                                         max_age_s=5.0, bounds=FUZZ_BOUNDS, min_confidence=0.5)
                return cguard.filter(_near_home(np.random.default_rng(rep.total)))
            if case.route == "filter_reject":
                return rguard.filter(case.value)
            if case.route == "timed":
                gap, off = case.value
                t_robot[0] += gap
                M = T_HOME.copy()
                M[0, 3] += off
                return tguard.filter(T_HOME, measured=M)
            if case.route == "box":
                T0, T = case.value
                bguard.start(T0)
                bguard.filter(T0)
                sent.clear()
                return bguard.filter(T)
            if case.route == "chunk":
                return guard.filter_chunk(case.value)
            if case.route == "command":
                return guard.filter_command(case.value, case.layout)
            return guard.filter(case.value)

        if mid_stream and case.route in ("filter", "chunk", "command"):
            arm(guard)
        elif not mid_stream and case.route in ("filter", "chunk", "command"):
            guard.start(T_HOME)
        if case.route == "filter_reject":
            arm(rguard)
        if case.route == "timed":
            tguard.start(T_HOME)
            t_robot[0] += 0.01
            tguard.filter(T_HOME)  # one command emitted: the next is mid-stream
            t_robot[0] += 0.01 if case.category != "fast_cycle" else 0.0
        sent.clear()
        _record(rep, case.category, run, 0, sent)
    return rep


def run_action_route(n: int = 10_000, seed: int = 0) -> RouteReport:
    """The LeRobot safety step's pure part (:class:`skilladapt.safety.actions.ActionGuard`)."""
    from skilladapt.safety.actions import EE_POSE_KEYS, ActionGuard

    rep = RouteReport("lerobot_step")
    rng = np.random.default_rng(seed)
    x0 = se3.to_xyz_rotvec(T_HOME)
    obs = {k: float(v) for k, v in zip(EE_POSE_KEYS, x0, strict=True)}
    EXPECTED.setdefault("action", (UnsafeCommandError,))
    sent: list[Any] = []
    for _ in range(n):
        step = ActionGuard(sf.CommandGuard(sf.SafetyLimits(), name="fuzz-lerobot"))
        step.action(dict(obs), obs)  # armed and one good action
        act: dict[str, Any] = dict(obs)
        k = int(rng.integers(0, 7))
        key = EE_POSE_KEYS[int(rng.integers(0, 6))]
        if k == 0:
            del act[key]
        elif k == 1:
            act[key] = float(rng.choice([np.nan, np.inf, -np.inf]))
        elif k == 2:
            act[key] = str(rng.choice(["0.1", "nan", ""]))
        elif k == 3:
            act[key] = float(rng.choice([-1.0, 1.0])) * 10.0 ** rng.uniform(6.01, 300)
        elif k == 4:
            act["ee.wx"], act["ee.wy"], act["ee.wz"] = (rng.normal(size=3) * 10.0).tolist()
        elif k == 5:
            act["ee.x"] = obs["ee.x"] + float(rng.uniform(0.051, 2.0))
        else:
            act["ee.gripper_pos"] = float("nan")
        before = len(sent)
        def call(a: dict[str, Any] = act, s: ActionGuard = step) -> None:
            sent.append(s.action(a, obs))

        _record(rep, "action", call, before, sent)
    return rep


#: the routes of the safety package itself; the adapter's and the replays' routes, and the command
#: that runs them all, are in :mod:`skilladapt.integrations.fuzz` (safety never imports the adapter)
CORE_ROUTES: dict[str, Callable[[int, int], RouteReport]] = {
    "guard_first": lambda n, s: run_guard_route(n, s, mid_stream=False),
    "guard_mid": lambda n, s: run_guard_route(n, s, mid_stream=True),
    "lerobot_step": run_action_route,
}

"""Fuzz benchmark of every route: ``python -m skilladapt.integrations.fuzz``.

The guard's own routes (:mod:`skilladapt.safety.fuzz`) plus the two that go through the adapter and the
replays — ``adapted_policy`` (:class:`skilladapt.adaptation.policy.AdaptedPolicy` with its default guard)
and ``replay`` (:mod:`skilladapt.integrations.replay`) — and the concurrency check. It lives here,
above both, because the safety package never imports the adapter. Cases, categories and the rule for a
*miss* are those of :mod:`skilladapt.safety.fuzz`.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from skilladapt import safety as sf
from skilladapt.adaptation.adapter import GraspAdapter
from skilladapt.adaptation.aligner import FixedAligner
from skilladapt.adaptation.skills import DomeSkill, PoseTrajectory, TwistSequence
from skilladapt.errors import SkillAdaptError, UnsafeCommandError
from skilladapt.geometry import se3
from skilladapt.integrations.replay import Expect, replay_dome, replay_pose_trajectory, replay_twists
from skilladapt.safety.fuzz import _CORR, CORE_ROUTES, EXPECTED, RouteReport, _record, bench_filter, run_concurrent
from skilladapt.safety.fuzz_cases import FUZZ_BOUNDS, GENERATORS, T_HOME
from skilladapt.types import F64


class _Robot:
    """A kinematic robot for the routes: perfect tracking, robot time advancing one cycle per command."""

    def __init__(self, T: F64, dt: float = 0.01) -> None:
        self.T, self._dt, self.t, self.sent = T.copy(), dt, 0.0, []  # type: ignore[var-annotated]

    @property
    def control_dt(self) -> float:
        return self._dt

    def now(self) -> float:
        return self.t

    def eef_pose(self) -> F64:
        return self.T.copy()

    def move_eef_to(self, T: F64, *, max_duration_s: float | None = None) -> None:  # pragma: no cover
        self.T = np.asarray(T, float).copy()
        self.t += 1.0

    def servo_eef(self, T: F64) -> None:
        self.sent.append(np.asarray(T, float).copy())
        self.T = np.asarray(T, float).copy()
        self.t += self._dt


def run_policy_route(n: int = 10_000, seed: int = 0) -> RouteReport:
    """AdaptedPolicy with its default guard: malformed commands, a raising policy, bad corrections."""
    rep = RouteReport("adapted_policy")
    rng = np.random.default_rng(seed)
    returned: list[Any] = []
    skip = ("unknown_layout", "bad_frame", "vector", "correction", "rotvec_angle")  # not a policy's pose output
    gens = [g for k, g in GENERATORS.items() if k not in skip]
    for i in range(n):
        robot = _Robot(T_HOME)
        adapter = GraspAdapter({"hammer": FixedAligner(np.eye(4))}, clock=robot.now)
        adapter.robot = robot
        k = i % 4
        conf: Any = 1.0
        category = "policy_command"
        value: Any = None
        if k == 0:  # a malformed command (a pose in the virtual frame, C = I)
            case = gens[int(rng.integers(0, len(gens)))](rng)
            value, category = case.value, case.category
            shape: tuple[int, ...]
            try:
                shape = tuple(np.shape(value))
            except ValueError:  # ragged
                shape = ()
            if category == "bad_shape" and len(shape) == 3 and shape[0] >= 1 and shape[1:] == (4, 4):
                category = "non_rigid_chunk"
        adapter.set_skill_alignment("s", "hammer", np.eye(4))
        adapter.set_deployment_alignment("hammer", se3.from_xyz_rotvec(rng.uniform(-1e-4, 1e-4, 6)), confidence=conf)
        if k == 1:
            category = "policy_raises"
        elif k == 2:
            category = "correction"
            robot.t += float(rng.uniform(600.001, 1e6))  # stale (robot time)
        elif k == 3:
            category = "correction"
            adapter.min_confidence = float(rng.uniform(0.5, 1.0))
            adapter._deployments["hammer"].confidence = float(rng.choice([math.nan, -1.0, 0.4, 0.0]))

        def policy(T_virtual: F64, k: int = k, value: Any = value) -> Any:
            if k == 1:
                raise RuntimeError("policy crashed")
            return value if k == 0 else T_virtual

        wrapped = adapter.wrap_policy(policy, "s")
        if category in ("first_command_jump",):
            EXPECTED.setdefault("first_command_jump", (sf.FirstCommandJumpError,))
        EXPECTED.setdefault("policy_raises", (sf.PolicyFailedError,))
        EXPECTED.setdefault("policy_command", (UnsafeCommandError,))
        n_before = len(returned)
        def call(w: Any = wrapped, r: _Robot = robot) -> None:
            returned.append(w(r.eef_pose()))

        _record(rep, category, call, n_before, returned)
    return rep


def run_replay_route(n: int = 10_000, seed: int = 0) -> RouteReport:
    """The replays (default guard): malformed corrections, twists and sample periods."""
    rep = RouteReport("replay")
    rng = np.random.default_rng(seed)
    EXPECTED.setdefault("replay_input", (SkillAdaptError,))
    corr_gen = GENERATORS["correction"]
    for i in range(n):
        robot = _Robot(T_HOME)
        k = i % 3
        twists = rng.uniform(-0.05, 0.05, (5, 6))
        dt = 0.01
        C: Any = None
        category = "replay_input"
        j = int(rng.integers(0, 3))
        if j == 0:
            twists[int(rng.integers(0, 5)), int(rng.integers(0, 6))] = float(rng.choice([np.nan, np.inf, 1e300, -1e7]))
        elif j == 1:
            dt = float(rng.choice([1e6, 1e-7, 50.0, 1e-5]))
        else:
            stamp = corr_gen(rng).value  # stamped at t = 100 s; the robot's clock reads 100 s too
            robot.t = 100.0
            C, category = stamp, "correction"
            EXPECTED.setdefault("correction", _CORR)
        try:
            seq = TwistSequence(twists, dt)
        except SkillAdaptError as exc:  # the skill type itself refuses it: caught before any route
            rep.total += 1
            rep.caught += 1
            rep.by_error["skills:" + type(exc).__name__] += 1
            continue

        ex = Expect("hammer", "g1", FUZZ_BOUNDS, 0.5, max_age_s=5.0) if category == "correction" else None

        def run(k: int = k, seq: TwistSequence = seq, C: Any = C, r: _Robot = robot, ex: Expect | None = ex) -> object:
            if k == 0:
                return replay_twists(r, seq, C_eef=C, expect=ex)
            if k == 1:
                return replay_dome(r, DomeSkill(T_HOME, seq), C_eef=C, expect=ex)
            poses = seq.integrate(T_HOME)
            return replay_pose_trajectory(r, PoseTrajectory.from_world_poses(poses, seq.dt), C_eef=C, expect=ex)

        _record(rep, category, run, 0, robot.sent)
    return rep


#: every route, in the order the report prints them
ROUTES: dict[str, Callable[[int, int], RouteReport]] = {
    "guard_first": CORE_ROUTES["guard_first"],
    "guard_mid": CORE_ROUTES["guard_mid"],
    "adapted_policy": run_policy_route,
    "replay": run_replay_route,
    "lerobot_step": CORE_ROUTES["lerobot_step"],
}


def run_all(n: int = 10_000, seed: int = 0, threads: int = 8, per_thread: int = 1250) -> dict[str, Any]:
    out: dict[str, Any] = {"seed": seed, "routes": {}}
    for name, fn in ROUTES.items():
        t0 = time.perf_counter()
        rep = fn(n, seed)
        out["routes"][name] = {**rep.to_json(), "seconds": round(time.perf_counter() - t0, 2)}
    out["concurrent"] = run_concurrent(threads, per_thread, seed)
    out["filter_us_per_call"] = {
        "within_limits": round(bench_filter(), 1),
        "clamped": round(bench_filter(clamped=True), 1),
    }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m skilladapt.integrations.fuzz", description=__doc__.splitlines()[0])
    ap.add_argument("--fuzz", type=int, default=10_000, help="malformed inputs per route")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=8)
    ap.add_argument("--per-thread", type=int, default=1250)
    ap.add_argument("--out", default="docs/results/safety_fuzz.json")
    args = ap.parse_args(argv)
    res = run_all(args.fuzz, args.seed, args.threads, args.per_thread)
    bad = 0
    for name, r in res["routes"].items():
        print(f"{name:15s} {r['total']:6d} inputs  caught {r['caught']:6d}  misses {r['misses']:4d}  "
              f"emitted {r['emitted']:3d}  ({r['seconds']} s)")
        for m in r["first_misses"]:
            print(f"    miss: {m}")
        bad += r["misses"] + r["emitted"]
    c = res["concurrent"]
    print(f"concurrent      {c['commands']} commands from {c['threads']} threads: emitted {c['emitted']}, steps over "
          f"the limit {c['steps_over_limit']}, emitted after halt() returned {c['emitted_after_halt']}")
    bad += c["steps_over_limit"] + (c["emitted_after_halt"] or 0)
    t = res["filter_us_per_call"]
    print(f"CommandGuard.filter: {t['within_limits']} µs/call within limits, {t['clamped']} µs/call when clamped "
          "(default limits, workspace box on, DEBUG logging off)")
    if args.out:
        p = Path(args.out)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(res, indent=2, sort_keys=True) + "\n")
        print(f"wrote {p}")
    return 0 if bad == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())

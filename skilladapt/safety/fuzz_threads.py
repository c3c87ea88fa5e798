"""The fuzz bench's concurrency check and timing (``python -m skilladapt.integrations.fuzz`` runs them with the
routes of :mod:`skilladapt.safety.fuzz`, which re-exports both)."""

from __future__ import annotations

import contextlib
import threading
import time
from typing import Any

import numpy as np

from skilladapt import safety as sf
from skilladapt.errors import UnsafeCommandError
from skilladapt.geometry import se3
from skilladapt.safety.fuzz_cases import T_HOME
from skilladapt.types import F64


def run_concurrent(threads: int = 8, per_thread: int = 1250, seed: int = 0) -> dict[str, Any]:
    """Threads sharing one guard, each sending ``last_emitted + 3.99 mm`` (and random steps); one thread
    halts it part-way. Checks every consecutive emitted pair against the limits and that nothing was
    emitted after ``halt()`` returned."""
    emitted: list[F64] = []
    lim = sf.SafetyLimits(halt_on_reject=False)

    def emit(T: F64) -> None:
        time.sleep(0)  # yield the GIL, as a robot driver's I/O would: other threads run mid-emission
        emitted.append(T)

    guard = sf.CommandGuard(lim, emit=emit, name="fuzz-threads")
    guard.start(T_HOME)
    guard.filter(T_HOME)
    halted_at: list[int] = []
    rng_seeds = np.random.SeedSequence(seed).spawn(threads)

    def worker(idx: int) -> None:
        rng = np.random.default_rng(rng_seeds[idx])
        for j in range(per_thread):
            last = guard.last_emitted
            if last is None:
                return
            d = rng.normal(size=3)
            T = last.copy()
            T[:3, 3] += 0.00399 * d / np.linalg.norm(d)
            with contextlib.suppress(UnsafeCommandError):
                guard.filter(T)
            if idx == 0 and j == per_thread // 2 and not halted_at:
                guard.halt("fuzz: halt from thread 0")
                halted_at.append(len(emitted))

    ts = [threading.Thread(target=worker, args=(i,)) for i in range(threads)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    prof = sf.measure_profile(np.concatenate([T_HOME[None], np.asarray(emitted)]), lim.control_dt)
    over = sum(
        1 for a, b in zip([T_HOME, *emitted[:-1]], emitted, strict=True)
        if sf.pose_distance(a, b)[0] > lim.step_m * (1 + 1e-9)
    )
    return {
        "route": "concurrent", "threads": threads, "commands": threads * per_thread, "emitted": len(emitted),
        "steps_over_limit": over, "emitted_after_halt": len(emitted) - halted_at[0] if halted_at else None,
        "peak_linear_speed": prof["peak_linear_speed"], "peak_linear_accel": prof["peak_linear_accel"],
        "peak_linear_jerk": prof["peak_linear_jerk"],
    }


def bench_filter(n: int = 5000, repeats: int = 3, clamped: bool = False) -> float:
    """Median over ``repeats`` of the mean time (µs) of one :meth:`CommandGuard.filter` call at the
    default limits inside a (never binding) workspace box: a stream of small steps, or (``clamped``)
    a target running 6 mm ahead of the emitted one every call."""
    box = sf.WorkspaceBox([-50.0, -50.0, -50.0], [50.0, 50.0, 50.0])
    step = se3.from_xyz_rotvec([0.0003, 0.0, 0.0, 0.0, 0.0, 0.001])
    ahead = se3.from_xyz_rotvec([0.006, 0.0, 0.0, 0.0, 0.0, 0.0])
    times = []
    for _ in range(repeats):
        guard = sf.CommandGuard(sf.SafetyLimits(), workspace=box)
        guard.start(T_HOME)
        guard.filter(T_HOME)
        targets = [T_HOME]
        for _ in range(n):
            targets.append(targets[-1] @ step)
        t0 = time.perf_counter()
        if clamped:
            for _ in range(n):
                guard.filter(guard._last @ ahead)  # type: ignore[operator]
        else:
            for T in targets[1:]:
                guard.filter(T)
        times.append((time.perf_counter() - t0) / n * 1e6)
    return float(np.median(times))

"""Rate limiting of one streamed command: speed, acceleration and jerk by finite differences.

The state of a stream is the last emitted pose and the linear / angular velocity and acceleration
of the last emitted steps (world frame). A command is feasible when the velocity it implies over one
``control_dt`` (and the acceleration and jerk that follow) are within the limits, the speed can still
be kept within its limit by braking at the jerk limit (``|v| + |a|² / 2J <= V``), and the EEF origin and
the tool point stay in the workspace's allowed range. :func:`limit_rate` reduces an infeasible command
to the feasible one nearest to it along the segment from the *brake* command (the previous velocity
with the acceleration reduced by at most ``J·dt``, which is always feasible for speed, acceleration and
jerk) to the requested one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from skilladapt.geometry import se3
from skilladapt.safety.limits import SafetyLimits, WorkspaceBox
from skilladapt.types import F64

_EPS = 1e-12  # relative slack on the limits for a requested command (rounding, never a real violation)
_ZERO3 = np.zeros(3)


@dataclass
class StreamState:
    """Where the stream is: the last emitted pose and the rates of the last emitted steps (world frame)."""

    T: F64
    v: F64  # m/s, EEF origin
    a: F64  # m/s^2
    w: F64  # rad/s
    al: F64  # rad/s^2
    vt: F64  # m/s, tool point (zero without one)
    at: F64  # m/s^2

    @classmethod
    def at_rest(cls, T: F64) -> StreamState:
        return cls(T.copy(), _ZERO3.copy(), _ZERO3.copy(), _ZERO3.copy(), _ZERO3.copy(), _ZERO3.copy(), _ZERO3.copy())


def _norm(x: F64) -> float:
    return math.sqrt(float(x @ x))


def world_rotvec(R_from: F64, R_to: F64) -> F64:
    """Rotation vector ``log(R_to R_fromᵀ)`` (world frame)."""
    return se3.so3_log_one(R_to @ R_from.T)


@dataclass(frozen=True)
class Rates:
    """What a candidate command implies: velocities, accelerations and jerks (world frame)."""

    v: F64
    a: F64
    j: F64
    w: F64
    al: F64
    jw: F64
    vt: F64
    at: F64
    jt: F64


def rates_of(state: StreamState, p: F64, R: F64, dt: float, tool: F64 | None) -> Rates:
    v = (p - state.T[:3, 3]) / dt
    a = (v - state.v) / dt
    w = world_rotvec(state.T[:3, :3], R) / dt
    al = (w - state.w) / dt
    if tool is not None:
        vt = ((p + R @ tool) - (state.T[:3, 3] + state.T[:3, :3] @ tool)) / dt
        at = (vt - state.vt) / dt
    else:
        vt = at = _ZERO3
    return Rates(v, a, (a - state.a) / dt, w, al, (al - state.al) / dt, vt, at, (at - state.at) / dt)


def violations(
    r: Rates, lim: SafetyLimits, tool: bool, *, viability: bool, slack: float = _EPS
) -> list[tuple[str, str]]:
    """``(kind, message)`` of every limit ``r`` breaks; kind is ``speed``, ``accel`` or ``jerk``."""
    out: list[tuple[str, str]] = []
    V, W = lim.max_linear_speed, lim.max_angular_speed
    A, AW = lim.max_stream_linear_accel, lim.max_stream_angular_accel
    J, JW = lim.max_stream_linear_jerk, lim.max_stream_angular_jerk

    dt = lim.control_dt

    def chk(kind: str, what: str, x: F64, bound: float, unit: str) -> float:
        n = _norm(x)
        if n > bound * (1.0 + slack):
            extra = f" (the per-cycle limit: {bound * dt:g} {unit[:-2]} per {dt:g} s cycle)" if kind == "speed" else ""
            out.append((kind, f"{what} {n:.6g} {unit} exceeds {bound:g} {unit}{extra}"))
        return n

    lin, ang = ("m/s", "m/s²", "m/s³"), ("rad/s", "rad/s²", "rad/s³")
    groups = [("linear", r.v, r.a, r.j, V, A, J, lin), ("angular", r.w, r.al, r.jw, W, AW, JW, ang)]
    if tool:
        groups.append(("tool-point", r.vt, r.at, r.jt, V, A, J, lin))
    for name, v, a, j, vb, ab, jb, u in groups:
        nv = chk("speed", f"{name} speed", v, vb, u[0])
        na = chk("accel", f"{name} acceleration", a, ab, u[1])
        chk("jerk", f"{name} jerk", j, jb, u[2])
        if viability and math.isfinite(jb) and nv + na * na / (2.0 * jb) > vb * (1.0 + slack):
            out.append(("speed", f"{name} speed {nv:.4g} {u[0]} cannot be held under {vb:g} {u[0]} at the jerk limit"))
    return out


def feasible(r: Rates, lim: SafetyLimits, tool: bool, *, viability: bool, slack: float) -> bool:
    """``not violations(...)``, without building the messages (the limiter's inner loop)."""
    k = 1.0 + slack
    groups = [
        (r.v, r.a, r.j, lim.max_linear_speed, lim.max_stream_linear_accel, lim.max_stream_linear_jerk),
        (r.w, r.al, r.jw, lim.max_angular_speed, lim.max_stream_angular_accel, lim.max_stream_angular_jerk),
    ]
    if tool:
        groups.append(
            (r.vt, r.at, r.jt, lim.max_linear_speed, lim.max_stream_linear_accel, lim.max_stream_linear_jerk)
        )
    for v, a, j, vb, ab, jb in groups:
        nv, na = _norm(v), _norm(a)
        if nv > vb * k or na > ab * k or _norm(j) > jb * k:
            return False
        if viability and math.isfinite(jb) and nv + na * na / (2.0 * jb) > vb * k:
            return False
    return True


def in_box(box: WorkspaceBox | None, p_from: F64, p: F64) -> bool:
    """``box.allows(p_from, p)`` in plain floats (``None``: no box)."""
    if box is None:
        return True
    lo, hi = box.lo.tolist(), box.hi.tolist()  # type: ignore[union-attr]
    a, b = p_from.tolist(), p.tolist()
    return all(min(lo[i], a[i]) <= b[i] <= max(hi[i], a[i]) for i in range(3))


def brake(state: StreamState, lim: SafetyLimits, dt: float) -> tuple[F64, F64]:
    """The brake command's position and rotation: each velocity kept, its acceleration reduced
    towards zero by at most ``J·dt``."""

    def reduce(a: F64, J: float) -> F64:
        n = _norm(a)
        step = J * dt * (1.0 - 1e-10)  # just inside the jerk limit, never on it by rounding
        return _ZERO3.copy() if n <= step else a * (1.0 - step / n)

    v = state.v + reduce(state.a, lim.max_stream_linear_jerk) * dt
    w = state.w + reduce(state.al, lim.max_stream_angular_jerk) * dt
    p = state.T[:3, 3] + v * dt
    R = se3.so3_exp_one(w * dt) @ state.T[:3, :3]
    return p, R


def limit_rate(
    state: StreamState,
    p_req: F64,
    R_req: F64,
    lim: SafetyLimits,
    box: WorkspaceBox | None,
    *,
    viability: bool,
    iterations: int = 24,
) -> tuple[F64, F64, float] | None:
    """The feasible command nearest the requested one on the segment brake → requested, as
    ``(p, R, s)`` (``s = 1``: unchanged), or ``None`` when not even the brake command is feasible.
    (Feasibility along the segment is an interval for translation, convex constraints; the
    bisection keeps its lower end feasible whatever the rotation does, so the result always is.)"""
    dt = lim.control_dt
    tool = None if lim.tool_point_eef is None else np.asarray(lim.tool_point_eef, dtype=np.float64)
    p0 = state.T[:3, 3]
    R0 = state.T[:3, :3]
    v0, a0 = state.v.tolist(), state.a.tolist()
    V, A, J = lim.max_linear_speed, lim.max_stream_linear_accel, lim.max_stream_linear_jerk
    viab = viability and math.isfinite(J)

    def lin_ok(p: list[float], k: float) -> bool:  # the EEF origin, in plain floats (the cheap test first)
        v = [(p[i] - p0l[i]) / dt for i in range(3)]
        a = [(v[i] - v0[i]) / dt for i in range(3)]
        j = [(a[i] - a0[i]) / dt for i in range(3)]
        nv = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        na = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
        nj = math.sqrt(j[0] * j[0] + j[1] * j[1] + j[2] * j[2])
        if nv > V * k or na > A * k or nj > J * k:
            return False
        return not (viab and nv + na * na / (2.0 * J) > V * k)

    p0l = p0.tolist()

    def ok(p: F64, R: F64, slack: float = 0.0) -> bool:
        if not lin_ok(p.tolist(), 1.0 + slack) or not in_box(box, p0, p):
            return False
        if tool is not None and not in_box(box, p0 + R0 @ tool, p + R @ tool):
            return False
        return feasible(rates_of(state, p, R, dt, tool), lim, tool is not None, viability=viability, slack=slack)

    if ok(p_req, R_req, _EPS):
        return p_req, R_req, 1.0
    p_b, R_b = brake(state, lim, dt)
    if not ok(p_b, R_b, 1e-9):
        return None
    rv = world_rotvec(R_b, R_req)
    dp = p_req - p_b
    lo, hi = 0.0, 1.0
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if ok(p_b + mid * dp, se3.so3_exp_one(mid * rv) @ R_b):
            lo = mid
        else:
            hi = mid
    return p_b + lo * dp, se3.so3_exp_one(lo * rv) @ R_b, lo

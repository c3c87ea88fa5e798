"""Malformed inputs for the fuzz benchmark of every route (``python -m skilladapt.integrations.fuzz``)..
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from skilladapt import safety as sf
from skilladapt.geometry import se3
from skilladapt.types import F64

#: The measured pose the fuzz guards are started from.
T_HOME = se3.make(se3.so3_exp(np.array([math.pi, 0.0, 0.0])), np.array([0.5, 0.0, 0.3]))
VECTOR_LAYOUTS = ("twist_eef", "twist_world", "xyz_rotvec")


@dataclass(frozen=True)
class FuzzCase:
    """One malformed input. ``route``: ``"filter"`` (a pose for :meth:`CommandGuard.filter`),
    ``"chunk"`` (:meth:`CommandGuard.filter_chunk`), ``"command"`` (:meth:`CommandGuard.filter_command`
    with ``layout``), ``"validate"`` (:func:`validate_command` with ``layout`` and ``frame``) or
    ``"correction"`` (:func:`validate_correction` through :meth:`CommandGuard.accept_correction`)."""

    category: str
    route: str
    value: Any
    layout: Any = "pose"
    frame: Any = None


def _near_home(rng: np.random.Generator) -> F64:
    """A valid target within the first-command tolerance of :data:`T_HOME`."""
    return T_HOME @ se3.from_xyz_rotvec(np.concatenate([rng.uniform(-3e-4, 3e-4, 3), rng.uniform(-3e-3, 3e-3, 3)]))


def _tol_over(rng: np.random.Generator) -> float:
    """A deviation clearly beyond the 1e-5 tolerance (log-uniform in [1.01e-5, 0.5])."""
    return float(np.exp(rng.uniform(math.log(1.01e-5), math.log(0.5))))


def _snan(rng: np.random.Generator) -> float:
    """A signalling NaN (quiet bit clear, non-zero payload), either sign."""
    payload = int(rng.integers(1, 2**51))
    bits = np.uint64(0x7FF0000000000000 | payload | (int(rng.integers(0, 2)) << 63))
    return float(np.array([bits], dtype=np.uint64).view(np.float64)[0])


def _poison(rng: np.random.Generator, arr: F64, value: float) -> F64:
    out = np.array(arr, dtype=np.float64)
    flat = out.reshape(-1)
    flat[int(rng.integers(0, flat.size))] = value
    return out


def _gen_nan_quiet(rng: np.random.Generator) -> FuzzCase:
    return FuzzCase("nan_quiet", "filter", _poison(rng, _near_home(rng), float(rng.choice([np.nan, -np.nan]))))


def _gen_nan_signalling(rng: np.random.Generator) -> FuzzCase:
    T = _poison(rng, _near_home(rng), _snan(rng))
    if rng.random() < 0.3:  # a float32 signalling NaN (0x7fa00000), as a float32 policy output would carry
        with np.errstate(invalid="ignore"):
            T32 = T.astype(np.float32)
        T32.reshape(-1)[int(rng.integers(0, 16))] = np.array([0x7FA00000], dtype=np.uint32).view(np.float32)[0]
        return FuzzCase("nan_signalling", "filter", T32)
    return FuzzCase("nan_signalling", "filter", T)


def _gen_inf(rng: np.random.Generator) -> FuzzCase:
    return FuzzCase("inf", "filter", _poison(rng, _near_home(rng), float(rng.choice([np.inf, -np.inf]))))


def _gen_non_unit(rng: np.random.Generator) -> FuzzCase:
    T = _near_home(rng)
    T[:3, int(rng.integers(0, 3))] *= 1.0 + float(rng.choice([-1.0, 1.0])) * _tol_over(rng)
    return FuzzCase("non_unit_column", "filter", T)


def _gen_non_orthogonal(rng: np.random.Generator) -> FuzzCase:
    T = _near_home(rng)
    i, j = rng.choice(3, size=2, replace=False)
    eps = min(_tol_over(rng), 0.9)
    c = T[:3, i] + eps * 1.0001 * T[:3, j]  # then renormalised: unit length, |cos| ≈ eps > 1e-5
    T[:3, i] = c / np.linalg.norm(c)
    return FuzzCase("non_orthogonal", "filter", T)


def _gen_reflection(rng: np.random.Generator) -> FuzzCase:
    T = _near_home(rng)
    if rng.random() < 0.5:
        T[:3, int(rng.integers(0, 3))] *= -1.0
    else:
        T[:3, :3] = -T[:3, :3]
    return FuzzCase("reflection", "filter", T)


def _gen_bad_last_row(rng: np.random.Generator) -> FuzzCase:
    T = _near_home(rng)
    k = int(rng.integers(0, 4))
    T[3, k] += float(rng.choice([-1.0, 1.0])) * _tol_over(rng)
    return FuzzCase("bad_last_row", "filter", T)


_BAD_SHAPES = [(3, 3), (4, 3), (3, 4), (16,), (5, 5), (1,), (), (4,), (2, 4, 4), (0, 4, 4), (1, 4, 4), (4, 4, 1), (6,)]


def _gen_bad_shape(rng: np.random.Generator) -> FuzzCase:
    shape = _BAD_SHAPES[int(rng.integers(0, len(_BAD_SHAPES)))]
    return FuzzCase("bad_shape", "filter", rng.normal(size=shape))


def _gen_bad_dtype(rng: np.random.Generator) -> FuzzCase:
    T = _near_home(rng)
    k = int(rng.integers(0, 7))
    value: Any
    if k == 0:
        value = T.astype(np.complex128) + 1e-3j * float(rng.random())
    elif k == 1:
        value = np.eye(4, dtype=bool)
    elif k == 2:
        value = T.astype(object)
        value[int(rng.integers(0, 4)), int(rng.integers(0, 4))] = None
    elif k == 3:
        value = T.astype(str)
    elif k == 4:
        value = [list(r) for r in T[:3]] + [[0.0, 0.0, 1.0]]  # ragged
    elif k == 5:
        value = {"T": T}
    else:
        value = "eye(4)"
    return FuzzCase("bad_dtype", "filter", value)


def _gen_unknown_layout(rng: np.random.Generator) -> FuzzCase:
    names: list[Any] = ["Pose", "pose ", "twist", "delta_world", "joint", "", None, 3, ("pose",), "xyz_quat"]
    return FuzzCase("unknown_layout", "validate", _near_home(rng), names[int(rng.integers(0, len(names)))])


def _gen_bad_frame(rng: np.random.Generator) -> FuzzCase:
    layout = str(rng.choice(list(sf.LAYOUTS)))
    spec = sf.LAYOUTS[layout]
    value = _near_home(rng) if spec.shape == (4, 4) else rng.uniform(-0.01, 0.01, 6)
    other = "eef" if spec.frame == "world" else "world"
    frames: list[Any] = [other, "base", "tool", "World", ""]
    return FuzzCase("bad_frame", "validate", value, layout, frames[int(rng.integers(0, len(frames)))])


def _gen_vector(rng: np.random.Generator) -> FuzzCase:
    layout = VECTOR_LAYOUTS[int(rng.integers(0, 3))]
    base = se3.to_xyz_rotvec(_near_home(rng)) if layout == "xyz_rotvec" else rng.uniform(-0.05, 0.05, 6)
    k = int(rng.integers(0, 5))
    if k == 0:
        v = _poison(rng, base, np.nan)
    elif k == 1:
        v = _poison(rng, base, _snan(rng))
    elif k == 2:
        v = _poison(rng, base, float(rng.choice([np.inf, -np.inf])))
    elif k == 3:
        v = _poison(rng, base, float(rng.choice([-1.0, 1.0])) * 10.0 ** rng.uniform(6.01, 300))
    else:
        shape = [(5,), (7,), (3,), (2, 3), (6, 1), ()][int(rng.integers(0, 6))]
        v = rng.normal(size=shape)
    if layout == "xyz_rotvec" and k == 3 and rng.random() < 0.5:  # a finite but absurd rotation vector
        v = base.copy()
        v[3:] = rng.normal(size=3)
        v[3:] *= rng.uniform(2.01 * math.pi, 1e5) / np.linalg.norm(v[3:])
    return FuzzCase(f"vector_{layout}", "command", v, layout)


def _gen_rotvec_angle(rng: np.random.Generator) -> FuzzCase:
    """An ``xyz_rotvec`` target near home whose rotation vector is longer than 2π (finite, absurd)."""
    v = se3.to_xyz_rotvec(_near_home(rng))
    axis = v[3:] / np.linalg.norm(v[3:])
    v[3:] = axis * (np.linalg.norm(v[3:]) + 2.0 * math.pi * float(rng.integers(1, 10000)))
    return FuzzCase("rotvec_angle", "command", v, "xyz_rotvec")


def _gen_huge(rng: np.random.Generator) -> FuzzCase:
    T = _near_home(rng)
    T[int(rng.integers(0, 3)), 3] = float(rng.choice([-1.0, 1.0])) * 10.0 ** rng.uniform(6.01, 307)
    return FuzzCase("implausible_magnitude", "filter", T)


def _gen_chunk(rng: np.random.Generator) -> FuzzCase:
    K = int(rng.integers(2, 9))
    chunk = np.stack([_near_home(rng) for _ in range(K)])
    chunk = chunk @ np.eye(4)  # copies
    bad = int(rng.integers(0, K))
    k = int(rng.integers(0, 3))
    if k == 0:
        chunk[bad, int(rng.integers(0, 3)), int(rng.integers(0, 4))] = np.nan
    elif k == 1:
        chunk[bad, :3, 0] *= 1.0 + _tol_over(rng)
    else:
        chunk[bad, 3, 3] = 1.0 + _tol_over(rng)
    return FuzzCase("chunk_one_bad", "chunk", chunk)


def _gen_jump(rng: np.random.Generator) -> FuzzCase:
    """Well-formed but far: beyond the first-command tolerance of the measured pose (always rejected)."""
    d = rng.normal(size=3)
    d *= rng.uniform(1.01e-3, 0.5) / np.linalg.norm(d)
    r = rng.normal(size=3)
    r *= rng.uniform(0.0, 0.009) / np.linalg.norm(r)
    if rng.random() < 0.5:  # rotation beyond the tolerance instead
        d *= 1e-4 / np.linalg.norm(d)
        r *= rng.uniform(0.0101, math.pi - 1e-3) / max(float(np.linalg.norm(r)), 1e-12)
    return FuzzCase("first_command_jump", "filter", T_HOME @ se3.from_xyz_rotvec(np.concatenate([d, r])))


def _gen_correction(rng: np.random.Generator) -> FuzzCase:
    C = se3.random_uniform_box(rng, 0.05, 0.3)
    now = 100.0
    k = int(rng.integers(0, 10))
    stamp: Any
    if k == 0:
        C_bad = _poison(rng, C, float(rng.choice([np.nan, np.inf, -np.inf])))
        stamp = sf.CorrectionStamp(C_bad, "hammer", "g1", now, 0.9)
    elif k == 1:
        Cb = C.copy()
        Cb[:3, int(rng.integers(0, 3))] *= 1.0 + _tol_over(rng)
        stamp = sf.CorrectionStamp(Cb, "hammer", "g1", now, 0.9)
    elif k == 2:
        stamp = None
    elif k == 3:
        stamp = C  # a bare matrix: no object, grasp or time
    elif k == 4:
        other = str(rng.choice(["peg", "spoon", "Hammer", ""]))
        stamp = sf.CorrectionStamp(C, other, "g1", now, 0.9)
    elif k == 5:
        stamp = sf.CorrectionStamp(C, "hammer", str(rng.choice(["g0", "g2", "G1", ""])), now, 0.9)
    elif k == 6:
        stamp = sf.CorrectionStamp(C, "hammer", "g1", now - 5.0 - float(rng.uniform(1e-6, 1e6)), 0.9)
    elif k == 7:
        stamp = sf.CorrectionStamp(C, "hammer", "g1", now + float(rng.uniform(0.0011, 1e3)), 0.9)
    elif k == 8:
        bad_conf: list[Any] = [math.nan, None, "0.9", -0.1, 1.5, math.inf, True]
        stamp = sf.CorrectionStamp(C, "hammer", "g1", now, bad_conf[int(rng.integers(0, len(bad_conf)))])
    else:
        x = rng.uniform(-0.05, 0.05, 6)
        x[int(rng.integers(0, 6))] = float(rng.choice([-1.0, 1.0])) * rng.uniform(0.3001, 1.0)
        stamp = sf.CorrectionStamp(se3.from_xyz_rotvec(x), "hammer", "g1", now, 0.9)
    return FuzzCase("correction", "correction", stamp)


GENERATORS: dict[str, Callable[[np.random.Generator], FuzzCase]] = {
    "nan_quiet": _gen_nan_quiet,
    "nan_signalling": _gen_nan_signalling,
    "inf": _gen_inf,
    "non_unit_column": _gen_non_unit,
    "non_orthogonal": _gen_non_orthogonal,
    "reflection": _gen_reflection,
    "bad_last_row": _gen_bad_last_row,
    "bad_shape": _gen_bad_shape,
    "bad_dtype": _gen_bad_dtype,
    "unknown_layout": _gen_unknown_layout,
    "bad_frame": _gen_bad_frame,
    "vector": _gen_vector,
    "implausible_magnitude": _gen_huge,
    "rotvec_angle": _gen_rotvec_angle,
    "chunk_one_bad": _gen_chunk,
    "first_command_jump": _gen_jump,
    "correction": _gen_correction,
}

#: Bounds the fuzz corrections are checked against (the fine network's ±30 cm / ±0.3 rad per axis, say).
FUZZ_BOUNDS = sf.CorrectionBounds(0.3, 0.3)


def fuzz_cases(n: int, seed: int = 0) -> Iterator[FuzzCase]:
    """``n`` malformed inputs, round-robin over :data:`GENERATORS`, from ``np.random.default_rng(seed)``."""
    rng = np.random.default_rng(seed)
    gens = list(GENERATORS.values())
    for i in range(n):
        yield gens[i % len(gens)](rng)

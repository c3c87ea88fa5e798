"""Hypothesis strategies for rigid transforms and twists."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from skilladapt.geometry import se3

finite = st.floats(min_value=-1.0, max_value=1.0, allow_nan=False, allow_infinity=False)


@st.composite
def rigid(draw, max_translation: float = 1.0, max_angle: float = np.pi) -> np.ndarray:
    """A rigid transform with translation in ±max_translation and any rotation up to max_angle."""
    t = np.array([draw(finite) for _ in range(3)]) * max_translation
    axis = np.array([draw(st.floats(-1, 1, allow_nan=False)) for _ in range(3)])
    n = np.linalg.norm(axis)
    axis = np.array([1.0, 0.0, 0.0]) if n < 1e-3 else axis / n
    angle = draw(st.floats(0.0, max_angle, allow_nan=False))
    return se3.make(se3.so3_exp(axis * angle), t)


@st.composite
def near_identity(draw) -> np.ndarray:
    """Twists with tiny angles, where the Taylor branches are exercised."""
    scale = draw(st.sampled_from([0.0, 1e-15, 1e-12, 1e-9, 1e-7, 1e-6, 3e-6]))
    xi = np.array([draw(finite) for _ in range(6)]) * scale
    return xi


@st.composite
def trajectories(draw, min_len: int = 2, max_len: int = 12) -> np.ndarray:
    """A smooth-ish random trajectory of world EEF poses (N, 4, 4)."""
    n = draw(st.integers(min_len, max_len))
    T0 = draw(rigid())
    steps = [draw(rigid(max_translation=0.05, max_angle=0.3)) for _ in range(n - 1)]
    out = [T0]
    for s in steps:
        out.append(out[-1] @ s)
    return np.array(out)

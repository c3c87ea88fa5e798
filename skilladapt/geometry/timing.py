"""Time scalings of a path parameter on [0, 1] (docs/design.md): the package's one minimum-jerk profile,
used by the planned transitions of :mod:`skilladapt.safety.transitions` and the simulator's scripted paths."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from skilladapt.types import F64

#: Peak ds/dτ of :func:`min_jerk` (at τ = 1/2).
MIN_JERK_PEAK_VELOCITY = 1.875
#: Peak |d²s/dτ²| of :func:`min_jerk`.
MIN_JERK_PEAK_ACCEL = 10.0 / math.sqrt(3.0)


def min_jerk(s: ArrayLike) -> F64:
    """Minimum-jerk time scaling ``10τ³ - 15τ⁴ + 6τ⁵`` on [0, 1] (zero velocity and acceleration at both
    ends); the argument is clipped to [0, 1]."""
    s = np.clip(np.asarray(s, float), 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s * s)

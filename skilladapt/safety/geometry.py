"""Distances between single poses, fast (plain Python floats; the guard runs this every cycle)."""

from __future__ import annotations

import math

from skilladapt.types import F64


def pose_distance(T_a: F64, T_b: F64) -> tuple[float, float]:
    """(translation in m, geodesic rotation angle in rad) between two single poses.

    The angle uses ``atan2(|vee(M - Mᵀ)|/2, (tr M - 1)/2)`` with ``M = R_aᵀ R_b``, accurate from 0 to π.
    """
    d = T_b[:3, 3] - T_a[:3, 3]
    dp = math.sqrt(float(d @ d))
    M = (T_a[:3, :3].T @ T_b[:3, :3]).tolist()
    sx, sy, sz = M[2][1] - M[1][2], M[0][2] - M[2][0], M[1][0] - M[0][1]
    s = 0.5 * math.sqrt(sx * sx + sy * sy + sz * sz)
    c = 0.5 * (M[0][0] + M[1][1] + M[2][2] - 1.0)
    return dp, math.atan2(s, c)

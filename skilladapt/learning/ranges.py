"""The box the self-supervised displacements ``N`` are drawn from (paper Algorithm 1).

:class:`Ranges` is shared by the collection (what is sampled), the dataset manifest (what was
sampled), the alignment models (their output scales) and the servo (its workspace).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skilladapt.geometry import se3
from skilladapt.types import F64


@dataclass(frozen=True)
class Ranges:
    """Per-axis sampling ranges of the displacement ``N`` (EEF frame): translation ``±t`` metres and
    rotation-vector components ``±r`` radians, as :func:`skilladapt.geometry.se3.random_uniform_box` samples."""

    translation_m: tuple[float, float, float]
    rotation_rad: tuple[float, float, float]

    def to_json(self) -> dict[str, list[float]]:
        return {
            "translation_m": list(map(float, self.translation_m)),
            "rotation_rad": list(map(float, self.rotation_rad)),
        }

    @staticmethod
    def from_json(d: dict[str, Any]) -> Ranges:
        t, r = d["translation_m"], d["rotation_rad"]
        return Ranges((float(t[0]), float(t[1]), float(t[2])), (float(r[0]), float(r[1]), float(r[2])))

    def scaled(self, s: float) -> Ranges:
        t, r = self.translation_m, self.rotation_rad
        return Ranges((t[0] * s, t[1] * s, t[2] * s), (r[0] * s, r[1] * s, r[2] * s))

    def contains(self, N: F64, margin: float = 1.0) -> NDArray[np.bool_]:
        """Which displacements ``(..., 4, 4)`` lie inside the box (times ``margin``)."""
        v = se3.to_xyz_rotvec(N)
        lim = np.concatenate([self.translation_m, self.rotation_rad]) * margin
        return np.all(np.abs(v) <= lim + 1e-12, axis=-1)

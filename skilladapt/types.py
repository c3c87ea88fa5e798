"""Array type aliases shared by every module (one definition, imported everywhere)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: a float64 array: poses ``(..., 4, 4)``, vectors, images as floats
F64 = NDArray[np.float64]

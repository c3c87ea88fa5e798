"""skilladapt.io.to_jsonable: the one converter the adapter's saved state and the trial cache share."""

from __future__ import annotations

import json
import math

import numpy as np

from skilladapt.io import to_jsonable


def test_numpy_values_become_plain_json():
    x = {"a": np.arange(3), "b": np.float64(0.5), 3: (1, np.int64(2)), "c": [np.array([[1.0]])]}
    out = to_jsonable(x)
    assert out == {"a": [0, 1, 2], "b": 0.5, "3": [1, 2], "c": [[[1.0]]]}
    assert json.loads(json.dumps(out)) == out


def test_nonfinite_floats_kept_or_nulled():
    x = {"v": [1.0, math.nan, math.inf], "arr": np.array([-np.inf])}
    kept = to_jsonable(x)
    assert math.isnan(kept["v"][1]) and kept["v"][2] == math.inf and kept["arr"] == [-math.inf]
    assert to_jsonable(x, nonfinite_as_null=True) == {"v": [1.0, None, None], "arr": [None]}


def test_anything_else_is_its_repr():
    class Thing:
        def __repr__(self) -> str:
            return "Thing()"

    plain = {"s": "x", "n": None, "b": True}
    assert to_jsonable({"t": Thing(), **plain}) == {"t": "Thing()", **plain}

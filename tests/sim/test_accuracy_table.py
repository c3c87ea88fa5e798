"""The accuracy table of saved runs: per-object rows, symmetry-aware rows for the glass, averages."""

from __future__ import annotations

import json

import numpy as np

from skilladapt.geometry import se3
from skilladapt.sim.accuracy import table_of
from skilladapt.sim.objects import get_object


def _summary(path, obj, protocol, C_err, D, deployed=None):
    recs = []
    C_true = se3.from_xyz_rotvec([0.01, 0.0, 0.0, 0.0, 0.0, 0.0])  # a pure shift: E is the error in either convention
    for E in C_err:
        recs.append(
            {
                "C_true": C_true.tolist(),
                "D": D.tolist(),
                "f->g servo": {"C": (C_true @ E).tolist()},
                "f-only servo": {"C": C_true.tolist()},  # exact
            }
        )
    summary = {"object": obj, "modality": "rgb", "protocol": protocol, "records": recs, "failures": {}}
    if deployed is not None:
        summary["deployed_variant"] = deployed
    path.write_text(json.dumps(summary))
    return path


def test_table_rows_symmetry_aware_rows_and_averages(tmp_path):
    D = se3.identity()
    err_mm = se3.from_xyz_rotvec([0.002, 0.0, 0.0, 0.0, 0.0, 0.0])  # 2 mm along x: per-DoF mean 0.67 mm
    axis = get_object("glass").symmetry_axis
    # the glass's error is a pure 30-degree spin about its axis (with D = I, the axis is the same in E)
    spin = se3.make(se3.so3_exp(np.asarray(axis) * np.radians(30.0)), np.zeros(3))
    files = [
        _summary(tmp_path / "hammer.json", "hammer", "emulated", [err_mm, err_mm], D),
        _summary(tmp_path / "glass.json", "glass", "emulated", [spin], D),
    ]
    lines = table_of(files).splitlines()
    rows = {ln.split("|")[1].strip(): ln for ln in lines[2:]}
    assert set(rows) == {"hammer", "glass", "glass (symmetry-aware)", "**average of 2 objects**"}
    cell = lambda name, i: rows[name].split("|")[i].strip().strip("*")  # noqa: E731
    pos, rot = 12, 13  # columns after object, modality, protocol, models, n and six DoFs
    assert cell("hammer", 4) == "f, g"  # no record of the choice: f then g
    assert cell("hammer", pos) == "0.67" and cell("hammer", rot) == "0.00"
    assert float(cell("glass", rot)) > 5.0  # the raw error sees the spin
    assert cell("glass (symmetry-aware)", rot) == "0.00" and cell("glass (symmetry-aware)", pos) == "0.00"
    # the average uses the symmetry-aware glass: (0.67 + 0) / 2
    assert cell("**average of 2 objects**", pos) == "0.33" and cell("**average of 2 objects**", rot) == "0.00"


def test_table_reports_the_models_each_run_deploys(tmp_path):
    err_mm = se3.from_xyz_rotvec([0.002, 0.0, 0.0, 0.0, 0.0, 0.0])
    f = _summary(tmp_path / "hammer.json", "hammer", "emulated", [err_mm], se3.identity(), deployed="f-only servo")
    row = table_of([f]).splitlines()[2].split("|")
    assert row[4].strip() == "f" and row[12].strip().strip("*") == "0.00"  # the f-only records, exact
    row = table_of([f], "f->g servo").splitlines()[2].split("|")
    assert row[4].strip() == "f, g" and row[12].strip().strip("*") == "0.67"

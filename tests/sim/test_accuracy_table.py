"""The accuracy benchmark's tables (skilladapt bench accuracy, re-read by skilladapt bench report):
per-object rows, symmetry-aware rows for the glass, averages; the report's views over a trial cache."""

from __future__ import annotations

import json

import numpy as np

from skilladapt.geometry import se3
from skilladapt.sim.experiments import accuracy as acc
from skilladapt.sim.experiments import report
from skilladapt.sim.objects import get_object


def _records(obj, label, C_err, D, protocol="emulated", **extra):
    C_true = se3.from_xyz_rotvec([0.01, 0.0, 0.0, 0.0, 0.0, 0.0])  # a pure shift: E is the error in either convention
    return [
        {
            "key": f"v/accuracy/{protocol}/{obj}/{label}/s0/{k}",
            "protocol": protocol,
            "subject": obj,
            "label": label,
            "C_true": C_true.tolist(),
            "C_est": (C_true @ E).tolist(),
            "D": D.tolist(),
            "aligned": True,
            **extra,
        }
        for k, E in enumerate(C_err)
    ]


def _cell(md, name, label):
    """The paper-table cell of an object row ('pos ± std | rot ± std') as (pos, rot)."""
    line = next(ln for ln in md.splitlines() if ln.startswith(f"| {name}"))
    cells = [c.strip() for c in line.split(" | ")]
    cell = cells[1:][label].strip("* |")
    pos, rot = cell.split("\\|")
    return float(pos.split("±")[0].strip("* ")), float(rot.split("±")[0].strip("* "))


def test_table_rows_symmetry_aware_rows_and_averages():
    D = se3.identity()
    err_mm = se3.from_xyz_rotvec([0.002, 0.0, 0.0, 0.0, 0.0, 0.0])  # 2 mm along x: per-DoF mean 0.67 mm
    axis = get_object("glass").symmetry_axis
    # the glass's error is a pure 30-degree spin about its axis (with D = I, the axis is the same in E)
    spin = se3.make(se3.so3_exp(np.asarray(axis) * np.radians(30.0)), np.zeros(3))
    recs = _records("hammer", "rgb", [err_mm, err_mm], D) + _records("glass", "rgb", [spin], D)
    summary = acc.summarise(recs)
    rows = summary["emulated"]
    assert set(rows) == {"hammer", "glass", "glass_raw"}
    np.testing.assert_allclose(rows["hammer"]["rgb"]["position_mm_mean"], 2 / 3, atol=1e-9)
    assert rows["glass_raw"]["rgb"]["orientation_deg_mean"] > 5.0  # the raw error sees the spin
    assert rows["glass"]["rgb"]["orientation_deg_mean"] < 1e-6 and rows["glass"]["rgb"]["symmetry_aware"] == 1.0
    md = acc.tables(summary, ["rgb"])
    assert _cell(md, "hammer (n=2)", 0) == (0.67, 0.0)
    assert _cell(md, "glass (symmetry-aware) (n=1)", 0) == (0.0, 0.0)
    # the average uses the symmetry-aware glass: (0.67 + 0) / 2
    assert _cell(md, "**average**", 0) == (0.33, 0.0)


def test_report_reads_the_result_store(tmp_path, capsys):
    err = se3.from_xyz_rotvec([0.0, 0.0, 0.003, 0.0, 0.0, 0.0])  # 3 mm along E z
    recs = _records("hammer", "rgb", [err, err], se3.identity(), grasp_change_deg=10.0, grasp_change_mm=5.0,
                    success=True)
    recs += _records("hammer", "none", [se3.identity()], se3.identity(), grasp_change_deg=50.0,
                     grasp_change_mm=40.0, success=False)
    stale = dict(recs[0], C_est=se3.identity().tolist())  # an older record of the same key: the latest wins
    path = tmp_path / "accuracy" / "trials.jsonl"
    path.parent.mkdir()
    path.write_text("".join(json.dumps(r) + "\n" for r in [stale, *recs]))
    from skilladapt.cli import main

    assert main(["bench", "report", "accuracy", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "3 trials" in out and "| **average** |" in out
    assert main(["bench", "report", "accuracy", "--trials", str(path), "--view", "grasp-range"]) == 0
    out = capsys.readouterr().out
    assert "| rgb | 100 % (2) | 0 % (0) | 0 % (0) |" in out and "| none | 0 % (0) | 0 % (0) | 0 % (1) |" in out
    assert main(["bench", "report", "accuracy", "--out", str(tmp_path), "--error-axes", "rgb"]) == 0
    out = capsys.readouterr().out
    assert "| 0–25° | 2 | +0.0 ± 0.0 | +0.0 ± 0.0 | +0.0 ± 0.0 | +0.0 ± 0.0 | +0.0 ± 0.0 | +3.0 ± 0.0 |" in out
    assert main(["bench", "report", "peg", "--out", str(tmp_path)]) == 2  # no cache
    assert "no trial cache" in capsys.readouterr().err
    assert report.load_records(path, labels=["none"]) == [recs[-1]]

"""The flag rates of the confidence benchmark (skilladapt.sim.confidence), on made-up rows."""

from __future__ import annotations

import json

from skilladapt.learning.confidence import ConfidenceModel
from skilladapt.sim import confidence as sc


def _row(err_mm, fg_mm):
    return {"err_mm": err_mm, "err_deg": 0.1, "signals": {"fg_mm": fg_mm}, "converged": True}


def test_as_deployed_leaves_out_the_moved_camera_scored_without_its_check(tmp_path):
    model = ConfidenceModel({"fg_mm": 2.0}, "test")
    rows = {
        "emulated": [_row(1.0, 0.5), _row(1.0, 3.0), _row(9.0, 4.0)],  # one good flagged, one bad flagged
        sc.CAMERA_CHECK: [{"refused": True, "why": "camera moved", "err_mm": 1e9, "err_deg": 1e9}],
        sc.CONFIDENCE_ALONE: [_row(9.0, 0.5)],  # bad, not flagged: the camera check's job
    }
    rates = sc._rates(rows, model)
    dep = rates[sc.AS_DEPLOYED]
    assert (dep["n_bad"], dep["bad_flagged"], dep["n_good"], dep["good_flagged"]) == (2, 1.0, 2, 0.5)
    assert rates["all"]["bad_flagged"] == 2 / 3
    path = tmp_path / "run.json"
    run = {"object": "hammer", "modality": "rgbd", "confidence_model": model.to_json(), "rows": rows}
    path.write_text(json.dumps(run))
    line = sc.table([str(path)]).splitlines()[-1]
    assert "100 % (of 2)" in line and "50 % (of 2)" in line and "50 % (of 2)" in line.split("|")[-2]

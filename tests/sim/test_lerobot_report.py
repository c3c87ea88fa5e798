"""The LeRobot experiment's report: cells gathered from eval-policy's files, counts and the table."""

from __future__ import annotations

import json
from pathlib import Path

from skilladapt.sim.experiments.lerobot_report import gather, main, table


def _cell(path: Path, task: str, episodes: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    summary = {"task": task, "episodes": len(episodes), "split": "test", "seconds": 12.34}
    path.write_text(json.dumps({"summary": summary, "episodes": episodes}))


def test_cells_are_counted_and_tabled(tmp_path: Path) -> None:
    ev = tmp_path / "eval" / "spoon"
    _cell(
        ev / "skill_none.json", "spoon", [{"success": True}, {"success": True}, {"success": False}, {"success": True}]
    )
    _cell(
        ev / "sampled_learned.json",
        "spoon",
        [
            {"success": False, "refused": "low confidence"},
            {"success": True, "C_error_mm": 1.0, "C_error_deg": 2.0},
            {"success": False, "C_error_mm": 3.0, "C_error_deg": 4.0, "rejected": "jump"},
        ],
    )
    tasks = gather(tmp_path, "depth")
    skill, learned = tasks["spoon"]["skill_none"], tasks["spoon"]["sampled_learned"]
    assert skill["success"] == 0.75 and skill["n"] == 4 and skill["refused"] == 0
    assert "--grasp skill --aligner none" in skill["command"] and "--episodes 4" in skill["command"]
    assert learned["refused"] == 1 and learned["rejected_by_guard"] == 1
    assert learned["C_error_mm_median"] == 2.0 and learned["C_error_deg_median"] == 3.0
    assert "--modality depth" in learned["command"]
    text = table(tasks)
    assert "| skill grasp, no adaptation | 75 % |" in text
    assert "33 % (1 refused; 1 stopped by the guard; C error median 2.0 mm / 3.0°)" in text
    assert "exact C" not in text  # a cell not run is not a row
    (tmp_path / "train.json").write_text(json.dumps({"seconds": 600}))
    out = tmp_path / "result.json"
    assert main([str(tmp_path), "--recorded", "spoon", "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["train_seconds"] == 600 and result["record_seconds"] is None
    assert result["tasks"]["spoon"]["skill_none"]["success"] == 0.75
    assert "inputs ?" in result["policy"]  # no trained policy here
    # the policy's inputs come from its saved config
    model = tmp_path / "train" / "checkpoints" / "last" / "pretrained_model"
    model.mkdir(parents=True)
    features = {"observation.state": {"shape": [7]}, "observation.images.external": {"shape": [3, 96, 128]}}
    (model / "config.json").write_text(json.dumps({"input_features": features}))
    args = ["--config", "act_image.json", "--image-size", "96", "128", "--out", str(out)]
    assert main([str(tmp_path), "--recorded", "spoon", *args]) == 0
    policy = json.loads(out.read_text())["policy"]
    assert "observation.state 7, observation.images.external 3x96x128 (act_image.json)" in policy
    assert "--image-size 96 128" in policy

"""The task examples (examples/<task>.py) run as documented: ``--aligner oracle`` and ``--aligner none``
end to end on the hammer (seconds), every example's command line offers the three aligners, and each
shows the GraspAdapter calls in its own body."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path
from types import ModuleType

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
TASK_EXAMPLES = sorted(p for p in EXAMPLES.glob("*.py"))


def _load(path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"_example_{path.stem}", path)
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_there_is_an_example_per_task() -> None:
    tasks = {"peg_in_hole", "hammer", "screwdriver", "bread", "spoon", "wrench", "glass"}
    assert {p.stem for p in TASK_EXAMPLES} == tasks


@pytest.mark.parametrize("path", TASK_EXAMPLES, ids=lambda p: p.stem)
def test_each_example_takes_the_three_aligners_and_calls_the_adapter_itself(path: Path) -> None:
    mod = _load(path)
    for aligner in ("learned", "oracle", "none"):
        assert mod.build_parser().parse_args(["--aligner", aligner]).aligner == aligner
    assert mod.build_parser().parse_args([]).aligner == "learned"
    with pytest.raises(SystemExit):
        mod.build_parser().parse_args(["--aligner", "icp"])
    body = path.read_text()
    for call in ("GraspAdapter(", ".record_skill_grasp(", ".deploy(", ".adapt("):
        assert call in body, f"{path.name} does not call {call} in its own body"
    assert "example_main" not in body


def _outcomes(out: str) -> dict[str, str]:
    return dict(re.findall(r"^\S+\s+(skill_grasp|new_grasp_\w+)\s+(SUCCESS|failure)", out, re.M))


def test_hammer_example_with_the_oracle_adapts_the_skill(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mod = _load(EXAMPLES / "hammer.py")
    assert mod.main(["--aligner", "oracle", "--no-gif", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert _outcomes(out) == {"skill_grasp": "SUCCESS", "new_grasp_oracle": "SUCCESS"}, out
    assert "error vs the truth 0.00 mm / 0.00 deg" in out
    assert not list(tmp_path.iterdir()), "--no-gif wrote files"


def test_hammer_example_without_adaptation_misses(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mod = _load(EXAMPLES / "hammer.py")
    assert mod.main(["--aligner", "none", "--no-gif", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert _outcomes(out) == {"skill_grasp": "SUCCESS", "new_grasp_none": "failure"}, out
    assert "C: 0.0 mm / 0.0 deg" in out


def test_learned_says_how_long_training_takes_before_it_trains(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import argparse

    import skilladapt.sim.learning as learning
    from skilladapt.sim.tasks.replay import learned_models

    calls = []
    monkeypatch.setattr(learning, "ensure_models", lambda *a, **k: calls.append((a, k)) or tmp_path / "models")
    args = argparse.Namespace(artifacts=tmp_path, modality="rgbd", preset="default")
    assert learned_models("hammer", args) == tmp_path / "models"
    out = capsys.readouterr().out
    assert "training them now" in out and "14 min" in out
    assert calls == [(("hammer", "rgbd"), {"preset": "default", "root": tmp_path})]

"""The simulator's part of the command line: its rig is the default of collect / train / align /
calibrate, with its own flags; the old module entry points are aliases of skilladapt bench."""

from __future__ import annotations

import pytest

from skilladapt import cli
from skilladapt.commands import rig as rigs


def test_the_sim_rig_is_the_default_and_adds_its_flags():
    cli.build_parser([])  # loads the plug-ins, which register their rigs
    assert rigs.default_rig() == "skilladapt.sim.rig:make_rig"
    p = cli.build_parser(["align"])
    args = p.parse_args(["align", "--object", "hammer", "--slide-mm", "5", "--pitch-deg", "10", "--seed", "3",
                         "--servo-budget", "1.5"])
    assert (args.slide_mm, args.pitch_deg, args.seed, args.servo_budget, args.scene) == (5.0, 10.0, 3, 1.5, None)
    args = p.parse_args(["collect", "--object", "wrench", "--modality", "rgbd", "--artifacts", "x"])
    assert args.modality == "rgbd" and str(args.artifacts) == "x"


def test_align_without_models_says_how_to_train(tmp_path, capsys):
    assert cli.main(["align", "--object", "hammer", "--preset", "tiny", "--models-root", str(tmp_path)]) == 2
    assert "run: skilladapt train --object hammer --modality rgb --preset tiny" in capsys.readouterr().out


@pytest.mark.parametrize("module", ["skilladapt.sim.accuracy", "skilladapt.sim.experiments.cli"])
def test_old_module_entry_points_are_aliases_of_bench(module, capsys):
    import importlib

    argv = ["--help"] if module.endswith("accuracy") else ["accuracy", "--help"]
    with pytest.raises(SystemExit) as e:
        importlib.import_module(module).main(argv)
    assert e.value.code == 0
    assert "usage: skilladapt bench accuracy" in capsys.readouterr().out

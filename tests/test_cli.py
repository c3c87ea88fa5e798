"""The core command line: plain help texts, the rig contract, the models commands (no simulator needed)."""

from __future__ import annotations

import argparse
import json
import sys
import tarfile
import textwrap

import numpy as np
import pytest

from skilladapt import cli
from skilladapt.commands import models
from skilladapt.commands import rig as rigs
from skilladapt.errors import InvalidInputError

RST = ("``", ":mod:", ":func:", ":class:", ":meth:", ":data:", ":attr:")


def _parsers(parser: argparse.ArgumentParser, name: str = "skilladapt"):
    yield name, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub_name, sub in action.choices.items():
                yield from _parsers(sub, f"{name} {sub_name}")


def test_every_help_text_is_plain_and_lists_its_choices():
    seen = []
    for name, p in _parsers(cli.build_parser()):
        text = p.format_help()
        seen.append(name)
        assert not [m for m in RST if m in text], f"{name} --help shows reStructuredText:\n{text}"
        flat = " ".join(text.split())
        for action in p._actions:
            if action.choices is not None and not isinstance(action, argparse._SubParsersAction) and action.help:
                for c in action.choices:
                    assert str(c) in flat, f"{name}: {action.dest} does not list {c!r}"
    for want in ("skilladapt collect", "skilladapt train", "skilladapt align", "skilladapt calibrate",
                 "skilladapt models list", "skilladapt models show", "skilladapt models export",
                 "skilladapt models declare", "skilladapt version"):
        assert want in seen


def test_plain_strips_roles_and_literals():
    assert cli.plain("see :mod:`skilladapt.sim.commands` and ``x = 1``, :func:`~a.b.f`") == (
        "see commands and x = 1, f"
    )


def test_rig_specs_and_options():
    with pytest.raises(InvalidInputError, match="MODULE:FACTORY"):
        rigs.resolve_spec("no_colon_here")
    assert rigs.parse_rig_options(["a=1", "b-c=x=y"]) == {"a": "1", "b_c": "x=y"}
    with pytest.raises(InvalidInputError, match="KEY=VALUE"):
        rigs.parse_rig_options(["novalue"])
    with pytest.raises(InvalidInputError, match="cannot import"):
        rigs.make_rig("no_such_module_xyz:make", {})


USER_RIG = textwrap.dedent(
    '''
    import numpy as np
    from skilladapt.commands.rig import SimpleRig
    from skilladapt.protocols import Frame

    class Robot:
        control_dt = 0.01
        def __init__(self):
            self.T, self.t = np.eye(4), 0.0
            self.T[:3, 3] = [0.5, 0.0, 0.3]
        def now(self):
            return self.t
        def eef_pose(self):
            return self.T.copy()
        def move_eef_to(self, T, *, max_duration_s=None):
            self.T, self.t = np.array(T, float), self.t + 0.1
        def servo_eef(self, T):
            self.T, self.t = np.array(T, float), self.t + self.control_dt

    class Camera:
        resolution = (8, 8)
        def __init__(self, robot):
            self.robot = robot
        def capture(self):
            v = int(abs(self.robot.T[0, 3] * 1000)) % 255
            return Frame(rgb=np.full((8, 8, 3), v, np.uint8), depth=None, timestamp=self.robot.now())

    def add_arguments(parser, command):
        parser.add_argument("--cell", default="bench-1", help="which cell")

    def make(cell="bench-1"):
        robot = Robot()
        return SimpleRig(robot, Camera(robot), description={"cell": cell, "fingerprint": cell}, prompt=None)

    def not_a_rig(**options):
        return object()
    '''
)


@pytest.fixture
def user_rig(tmp_path, monkeypatch):
    (tmp_path / "user_rig_c.py").write_text(USER_RIG)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "user_rig_c"
    sys.modules.pop("user_rig_c", None)


def test_collect_on_a_users_rig(user_rig, tmp_path, capsys):
    root = tmp_path / "models"
    argv = ["collect", "--rig", f"{user_rig}:make", "--cell", "bench-2", "--object", "box", "--preset", "tiny",
            "--models-root", str(root), "--no-progress"]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert "empty gripper: 400 samples (rgb)" in out and "box: 400 samples (rgb)" in out
    manifest = json.loads((root / "box" / "data-rgb" / "manifest.json").read_text())
    assert "bench-2" in json.dumps(manifest)  # the rig's description travels with the data
    # the rig's own flag appears in its commands' help
    sub = next(a for a in cli.build_parser(["collect", "--rig", f"{user_rig}:make"])._actions
               if isinstance(a, argparse._SubParsersAction))
    assert "--cell" in sub.choices["collect"].format_help()
    assert cli.main(["collect", "--rig", f"{user_rig}:not_a_rig", "--models-root", str(root)]) == 2
    assert "station()" in capsys.readouterr().err


def test_align_without_models_says_how_to_train(user_rig, tmp_path, capsys):
    argv = ["align", "--rig", f"{user_rig}:make", "--object", "box", "--models-root", str(tmp_path)]
    assert cli.main(argv) == 2
    assert "skilladapt train --object box" in capsys.readouterr().out


def test_the_cascade_preset_lives_beside_its_members_and_is_not_collected_as_one(user_rig, tmp_path, capsys):
    from skilladapt.commands.learn import model_dir

    rig = rigs.make_rig(f"{user_rig}:make", {})
    d = model_dir(rig, "box", "rgb", "cascade", tmp_path)
    assert d.parent.parent == model_dir(rig, "box", "rgb", "wide", tmp_path).parent.parent
    assert d.parent.name.startswith("rgb-cascade-") and d.name == "models"
    argv = ["--rig", f"{user_rig}:make", "--object", "box", "--models-root", str(tmp_path), "--preset", "cascade"]
    assert cli.main(["align", *argv]) == 2
    assert "skilladapt train --object box --modality rgb --preset cascade" in capsys.readouterr().out
    assert cli.main(["collect", *argv]) == 2
    assert "--preset wide and --preset default" in capsys.readouterr().err


def _model_set(root, obj="box", modality="rgb", folder="rgb-tiny-0123abcd", calibrated=True):
    d = root / obj / folder / "models"
    d.mkdir(parents=True)
    (d / "bundle.json").write_text(json.dumps({"object": obj, "modality": modality, "coarse": "f"}))
    (d / "f.json").write_text("{}")
    (d / "f.safetensors").write_bytes(b"\0" * 16)
    (d / "f.ckpt.json").write_text("{}")  # a checkpoint: not exported
    if calibrated:
        (d / "confidence.json").write_text(json.dumps({"source": "calibrated", "calibration": {}}))
    return d


def test_a_cascade_is_listed_shown_and_exported_as_one_model_set(tmp_path, capsys):
    from skilladapt.learning.cascade_set import cascade_models_dir, write_cascade

    root = tmp_path / "models"
    outer = _model_set(root, folder="rgb-wide-0123abcd")
    inner = _model_set(root, folder="rgb-default-4567abcd")
    dest = write_cascade(cascade_models_dir(outer, inner, "rgb"), outer, inner)
    found = models.find(root)
    assert sorted(m.preset for m in found) == ["cascade", "default", "wide"]  # members not listed twice
    c = next(m for m in found if m.preset == "cascade")
    assert c.path == dest and c.object == "box" and not c.complete and not c.calibrated  # its own: none yet
    (dest / "confidence.json").write_text(json.dumps({"source": "calibrated", "calibration": {}}))
    assert models.select(root, "box:rgb:cascade").complete
    assert cli.main(["models", "show", "box:rgb:cascade", "--models-root", str(root)]) == 0
    assert "a cascade" in capsys.readouterr().out
    out = models.export(models.select(root, "box:rgb:cascade"), tmp_path / "exported")
    assert (out / "cascade.json").is_file() and (out / "inner" / "bundle.json").is_file()
    assert not (out / "outer" / "f.ckpt.json").exists()  # checkpoints left out, members included
    with tarfile.open(models.export(models.select(root, "box:rgb:cascade"), tmp_path / "c.tar.gz")) as tar:
        assert "box-rgb-cascade/outer/f.safetensors" in tar.getnames()


def test_models_list_show_and_export(tmp_path, capsys):
    root = tmp_path / "models"
    done = _model_set(root)
    _model_set(root, obj="cup", folder="depth-default", modality="depth", calibrated=False)
    failed = _model_set(root, obj="mug", folder="rgb-wide")
    (failed / "confidence.json").write_text(json.dumps({"source": "UNCALIBRATED", "calibration": {"failed": True}}))
    assert cli.main(["models", "list", "--models-root", str(root)]) == 0
    out = capsys.readouterr().out
    rows = {ln.split()[0]: ln.split() for ln in out.splitlines()[1:]}
    assert rows["box"][:4] == ["box", "rgb", "tiny", "complete"]
    assert rows["cup"][:4] == ["cup", "depth", "default", "uncalibrated"]
    assert rows["mug"][:4] == ["mug", "rgb", "wide", "uncalibrated"]  # its calibration failed
    assert cli.main(["models", "show", "box", "--models-root", str(root)]) == 0
    assert "object box, modality rgb, preset tiny; complete: yes" in capsys.readouterr().out
    dest = tmp_path / "robot" / "box"
    assert cli.main(["models", "export", "box:rgb", "--models-root", str(root), "--to", str(dest)]) == 0
    assert sorted(p.name for p in dest.iterdir()) == ["bundle.json", "confidence.json", "f.json", "f.safetensors"]
    archive = tmp_path / "box.tar.gz"
    assert cli.main(["models", "export", str(done), "--to", str(archive)]) == 0
    with tarfile.open(archive) as tar:
        assert "box-rgb-tiny/bundle.json" in tar.getnames() and not any("ckpt" in n for n in tar.getnames())
    capsys.readouterr()
    # an uncalibrated set is not exported unless forced; an unknown one is named
    assert cli.main(["models", "export", "cup", "--models-root", str(root), "--to", str(tmp_path / "c")]) == 2
    assert "not complete" in capsys.readouterr().err
    assert cli.main(["models", "show", "nothing", "--models-root", str(root)]) == 2
    assert models.find(tmp_path / "absent") == []
    assert np.isfinite(models.describe(done).bytes)


def test_models_declare_records_a_grasp_family_with_a_model_set(tmp_path, capsys):
    from skilladapt.geometry.grasp_family import PlanarGrasps
    from skilladapt.learning.bundle import read_grasp_family
    from skilladapt.learning.confidence import ConfidenceModel

    root = tmp_path / "models"
    d = _model_set(root)
    ConfidenceModel({"fg_mm": 3.0}, "calibrated", {"n_good": 9}).save(d / "confidence.json")  # without a family
    bundle = (d / "bundle.json").read_bytes()
    assert cli.main(["models", "declare", "box", "--grasp-family", "planar", "--models-root", str(root)]) == 0
    out = capsys.readouterr().out
    assert "planar, closing axis E y" in out and "skilladapt calibrate --object box --modality rgb --preset tiny" in out
    assert read_grasp_family(d) == PlanarGrasps("y") and (d / "bundle.json").read_bytes() == bundle
    assert cli.main(["models", "show", "box", "--models-root", str(root), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["grasp_family"] == {"family": "planar", "closing_axis": "y"}
    argv = ["models", "declare", "box", "--grasp-family", "planar", "--closing-axis", "z", "--models-root", str(root)]
    assert cli.main(argv) == 0 and read_grasp_family(d) == PlanarGrasps("z")
    out = models.export(models.select(root, "box"), tmp_path / "robot")
    assert (out / "grasp_family.json").is_file()  # it travels with the models
    capsys.readouterr()
    assert cli.main(["models", "declare", "box", "--grasp-family", "none", "--models-root", str(root)]) == 0
    out = capsys.readouterr().out
    assert read_grasp_family(d) is None and "none declared" in out and "calibrate" not in out  # as calibrated
    assert cli.main(["models", "declare", "nothing", "--grasp-family", "planar", "--models-root", str(root)]) == 2


def test_the_preset_choices_are_the_pipelines_and_the_cascade_of_two_of_them():
    from skilladapt.commands.learn import PRESET_NAMES
    from skilladapt.learning.cascade_set import CASCADE_PRESET, INNER_PRESET, OUTER_PRESET
    from skilladapt.learning.presets import PRESETS

    assert sorted(PRESET_NAMES) == sorted([*PRESETS, CASCADE_PRESET])
    assert {OUTER_PRESET, INNER_PRESET} <= set(PRESETS)


def test_train_declares_the_grasp_family_before_it_trains_so_it_calibrates_once(tmp_path, monkeypatch, capsys):
    """``train --grasp-family planar`` on models not trained yet: the family is declared where the models
    will be before the training's own calibration, so that calibration is made with it and nothing is
    calibrated a second time. Models already calibrated without it are calibrated again, once."""
    from skilladapt.commands import learn
    from skilladapt.geometry.grasp_family import PlanarGrasps
    from skilladapt.learning.bundle import read_grasp_family
    from skilladapt.learning.confidence import ConfidenceModel, calibrated_grasp_family, record_grasp_family

    calibrations: list[object] = []

    def calibrate(mdir):  # what a training's calibration records: the family declared at that moment
        model = ConfidenceModel({"fg_mm": 3.0}, "calibrated")
        family = read_grasp_family(mdir)
        record_grasp_family(model, family)
        model.save(mdir / "confidence.json")
        calibrations.append(family)

    def ensure_models(rig, obj, modality, preset, root, progress, device=None):
        mdir = learn.model_dir(rig, obj, modality, preset, root)
        mdir.mkdir(parents=True, exist_ok=True)
        if not (mdir / "confidence.json").exists():
            calibrate(mdir)
        return mdir

    monkeypatch.setattr(learn, "ensure_models", ensure_models)
    monkeypatch.setattr(learn, "recalibrate", lambda rig, mdir, *a, **k: calibrate(mdir))

    def args(family, obj="box"):
        return argparse.Namespace(
            objects=None, ray_address=None, device=None, object=obj, modality="rgb", preset="default",
            artifacts=tmp_path / "models", no_progress=True, grasp_family=family, closing_axis="y",
        )

    rig = object()  # no rig hooks: the models go where learn.model_dir says
    assert learn.train(rig, args("planar")) == 0
    mdir = learn.model_dir(rig, "box", "rgb", "default", tmp_path / "models")
    assert calibrations == [PlanarGrasps("y")]  # once, with the family
    assert calibrated_grasp_family(ConfidenceModel.load(mdir / "confidence.json")) == PlanarGrasps("y").to_json()
    assert "grasp family: planar, closing axis E y" in capsys.readouterr().out

    calibrations.clear()  # trained before without a family, then declared: calibrated again, once
    assert learn.train(rig, args(None, "cup")) == 0 and calibrations == [None]
    assert learn.train(rig, args("planar", "cup")) == 0 and calibrations == [None, PlanarGrasps("y")]
    assert learn.train(rig, args("none", "jar")) == 0  # withdrawing where nothing is trained: trained without
    jar = learn.model_dir(rig, "jar", "rgb", "default", tmp_path / "models")
    assert calibrations[-1] is None and read_grasp_family(jar) is None

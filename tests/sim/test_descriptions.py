"""Tool and scene files: a user's own tool and rig as inputs, and typed errors for bad files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from skilladapt.errors import InvalidInputError, UnknownObjectError
from skilladapt.sim import descriptions
from skilladapt.sim.objects import get_object, register_object
from skilladapt.sim.scene import SceneConfig, build_world

RIGS = Path(__file__).resolve().parents[2] / "examples" / "rigs"


def test_the_example_tool_file_builds_a_world_and_is_known_by_name() -> None:
    obj = descriptions.load_object(RIGS / "mallet.toml")
    assert obj.name == "mallet" and len(obj.parts) == 3 and obj.symmetry_axis is None
    assert get_object("mallet") is obj
    assert descriptions.resolve_object(str(RIGS / "mallet.toml")) == "mallet"
    with build_world(obj=obj) as world:
        assert len(world.object_geoms) == 3
        assert np.isfinite(world.object_pose()).all()


def test_the_example_scene_file_moves_the_camera_and_keeps_the_rest() -> None:
    scene = descriptions.load_scene(RIGS / "camera_left.toml")
    assert scene.camera.pos == (0.467, 0.530, 0.955) and scene.camera.resolution == (256, 256)
    assert scene.camera != SceneConfig().camera
    assert scene.timestep == SceneConfig().timestep  # what the file leaves out keeps the default
    assert descriptions.load_scene(None) == SceneConfig()


def test_json_tool_and_symmetry(tmp_path: Path) -> None:
    tool = {
        "name": "rod",
        "surface": "specular",
        "grasp_half_width_m": 0.01,
        "grasp_slide_range_m": 0.05,
        "symmetry_axis": [2.0, 0.0, 0.0],
        "parts": [{"name": "body", "type": "cylinder", "size": [0.01, 0.1], "quat": [0.7071, 0.0, 0.7071, 0.0]}],
    }
    p = tmp_path / "rod.json"
    p.write_text(json.dumps(tool))
    obj = descriptions.load_object(p)
    np.testing.assert_allclose(obj.symmetry_axis, [1.0, 0.0, 0.0])
    assert obj.parts[0].size == (0.01, 0.1)


@pytest.mark.parametrize(
    "text,needle",
    [
        ('name = "x"\nsurface = "matte"\ngrasp_half_width_m = 0.01\ngrasp_slide_range_m = 0.01\n', "parts"),
        ('name = "x"\nsurface = "chrome"\ngrasp_half_width_m = 0.01\ngrasp_slide_range_m = 0.01\n'
         '[[parts]]\nname = "a"\ntype = "box"\nsize = [0.1, 0.01, 0.01]\n', "surface"),
        ('name = "x"\nsurface = "matte"\ngrasp_half_width_m = "wide"\ngrasp_slide_range_m = 0.01\n'
         '[[parts]]\nname = "a"\ntype = "box"\nsize = [0.1, 0.01, 0.01]\n', "grasp_half_width_m"),
        ('name = "x"\nsurface = "matte"\ngrasp_half_width_m = 0.01\ngrasp_slide_range_m = 0.01\n'
         '[[parts]]\nname = "a"\ntype = "cone"\nsize = [0.1, 0.01, 0.01]\n', "cone"),
        ('name = "x"\nsurface = "matte"\ngrasp_half_width_m = 0.01\ngrasp_slide_range_m = 0.01\n'
         '[[parts]]\nname = "a"\ntype = "box"\nsize = [0.1, 0.01, 0.01]\ncolour = "red"\n', "colour"),
        ('name = "x"\nsurface = "matte"\ngrasp_half_width_m = 0.01\ngrasp_slide_range_m = 0.01\n'
         'symmetry_axis = [0, 0, 0]\n[[parts]]\nname = "a"\ntype = "box"\nsize = [0.1, 0.01, 0.01]\n', "non-zero"),
        ('name = "hammer"\nsurface = "matte"\ngrasp_half_width_m = 0.01\ngrasp_slide_range_m = 0.01\n'
         '[[parts]]\nname = "a"\ntype = "box"\nsize = [0.1, 0.01, 0.01]\n', "built-in"),
        ("this is = not toml =", "TOML"),
    ],
)
def test_bad_tool_files_are_typed_errors_that_say_what_is_wrong(tmp_path: Path, text: str, needle: str) -> None:
    p = tmp_path / "tool.toml"
    p.write_text(text)
    with pytest.raises(InvalidInputError, match=needle):
        descriptions.load_object(p)


@pytest.mark.parametrize(
    "text,needle",
    [
        ("[camera]\nposition = [0, 0, 1]\n", "position"),
        ("[camera]\npos = [0, 0]\n", "3 values"),
        ("[camera]\npos = [0.66, 0.0, 1.16]\n", "lookat"),  # the camera would stand on its look-at point
        ("timestep = true\n", "number"),
        ("[camera]\nresolution = [256.5, 256]\n", "integer"),
    ],
)
def test_bad_scene_files_are_typed_errors(tmp_path: Path, text: str, needle: str) -> None:
    p = tmp_path / "scene.toml"
    p.write_text(text)
    with pytest.raises(descriptions.DescriptionError, match=needle):
        descriptions.load_scene(p)


def test_files_that_are_not_descriptions_are_refused(tmp_path: Path) -> None:
    with pytest.raises(descriptions.DescriptionError, match="toml"):
        descriptions.load_scene(tmp_path / "scene.yaml")
    with pytest.raises(descriptions.DescriptionError, match="regular file"):
        descriptions.load_scene(tmp_path / "missing.toml")
    (tmp_path / "dir.toml").mkdir()
    with pytest.raises(descriptions.DescriptionError, match="regular file"):
        descriptions.load_object(tmp_path / "dir.toml")


def test_registration_rules() -> None:
    obj = descriptions.load_object(RIGS / "mallet.toml", register=False)
    with pytest.raises(InvalidInputError):
        register_object("mallet")  # type: ignore[arg-type]
    register_object(obj, replace=True)
    other = descriptions.load_object(RIGS / "mallet.toml", register=False)
    with pytest.raises(InvalidInputError, match="registered already"):
        register_object(other)
    with pytest.raises(UnknownObjectError, match="mallet"):
        get_object("no_such_tool")


def test_installed_packages_provide_tools_through_an_entry_point(monkeypatch) -> None:
    """A package's `skilladapt.objects` entry point makes its tools known by name."""
    from importlib import metadata

    from skilladapt.sim import objects

    class EP:
        name, value = "acme", "acme_tools:tools"

        def load(self):
            return lambda: [descriptions.load_object(RIGS / "mallet.toml", register=False)]

    def entry_points(group):
        return [EP()] if group == objects.ENTRY_POINT_GROUP else []

    monkeypatch.setattr(metadata, "entry_points", entry_points)
    monkeypatch.setattr(objects, "_ENTRY_POINTS_LOADED", False)
    monkeypatch.setattr(objects, "_REGISTERED", {})
    assert get_object("mallet").name == "mallet"


def test_an_object_model_value_goes_through_the_name_keyed_front_doors() -> None:
    obj = descriptions.load_object(RIGS / "mallet.toml", register=False)
    assert descriptions.resolve_object(obj) == "mallet" and get_object("mallet") is obj
    from skilladapt.sim.learning import ModelPaths

    assert ModelPaths(Path("/tmp/x"), descriptions.resolve_object(obj), "rgb", "tiny").data.parent.name == "mallet"

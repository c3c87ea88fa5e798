"""Your own tool, your own rig: objects and scenes described in one file (TOML or JSON).

A **tool file** describes an object the project has never seen; a **scene file** the camera (pose,
intrinsics, resolution), the lighting, the backdrop and the rest of :class:`SceneConfig`. Both go
through every front door (``skilladapt collect | train | align --object tool.toml --scene
scene.toml``, ``skilladapt bench accuracy --objects tool.toml``), and the caches are keyed
by what they describe (:func:`skilladapt.sim.learning.scene_fingerprint`, ``object_fingerprint``),
so a changed camera or tool never reuses another's datasets or models.

A tool file (lengths in metres, frame O: origin at the nominal grasp point on the handle, x along
the handle towards the functional end, the fingers closing along y at the canonical grasp)::

    name = "mallet"
    surface = "matte"               # matte | specular | transparent (what a depth camera makes of it)
    grasp_half_width_m = 0.013      # half the handle's thickness across the fingers
    grasp_slide_range_m = 0.06      # the fingers may slide ± this much along the handle
    symmetry_axis = [1.0, 0.0, 0.0] # optional: a continuous rotational symmetry (unit vector in O)
    description = "rubber mallet"

    [points]                        # optional named functional points in O
    head = [0.15, 0.0, 0.0]

    [[parts]]                       # one table per geom; fields of skilladapt.sim.objects.Part
    name = "handle"
    type = "box"                    # box | cylinder | capsule | ellipsoid | sphere
    size = [0.12, 0.013, 0.011]     # MuJoCo half-sizes
    pos = [0.0, 0.0, 0.0]
    rgba = [0.7, 0.5, 0.3, 1.0]
    density = 650.0

A scene file sets any field of :class:`SceneConfig`, nested tables for the nested dataclasses
(``[camera]``, ``[lighting]``, ...); what it leaves out keeps the default::

    [camera]
    pos = [0.467, 0.530, 0.955]     # the default camera mirrored to the robot's left
    lookat = [0.66, 0.0, 1.16]
    fovy = 45.0
    resolution = [256, 256]

Unknown keys, wrong types and impossible values are a :class:`DescriptionError` that names the
file, the key and what was expected.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
import types
import typing
from pathlib import Path
from typing import Any

from skilladapt.errors import InvalidInputError
from skilladapt.sim.objects import ObjectModel, Part, register_object
from skilladapt.sim.scene import SceneConfig

#: the largest description file read (a tool or a scene is a few hundred bytes)
MAX_BYTES = 1 << 20
SUFFIXES = (".toml", ".json")


class DescriptionError(InvalidInputError):
    """A tool or scene file that cannot be read as one."""


def _read(path: Path) -> dict[str, Any]:
    path = Path(path)
    if path.suffix.lower() not in SUFFIXES:
        raise DescriptionError(f"{path}: a description is a .toml or .json file; got {path.suffix or 'no suffix'!r}")
    try:
        if not path.is_file():
            raise DescriptionError(f"{path}: no such regular file")
        if path.stat().st_size > MAX_BYTES:
            raise DescriptionError(f"{path}: {path.stat().st_size} bytes; a description is at most {MAX_BYTES}")
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DescriptionError(f"{path}: cannot read it ({exc})") from exc
    except UnicodeDecodeError as exc:
        raise DescriptionError(f"{path}: not UTF-8 text ({exc})") from exc
    try:
        data = tomllib.loads(text) if path.suffix.lower() == ".toml" else json.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise DescriptionError(f"{path}: not valid {path.suffix[1:].upper()} ({exc})") from exc
    if not isinstance(data, dict):
        raise DescriptionError(f"{path}: the top level must be a table of keys; got {type(data).__name__}")
    return data


def _convert(value: Any, hint: Any, where: str) -> Any:
    """``value`` (from TOML/JSON) as the annotated type ``hint``: tuples, nested dataclasses, scalars."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(value, a, where)
            except DescriptionError as exc:
                errors.append(str(exc))
        raise DescriptionError("; ".join(errors) or f"{where}: unexpected value {value!r}")
    if origin is typing.Literal:
        if value not in args:
            raise DescriptionError(f"{where}: must be one of {list(args)}; got {value!r}")
        return value
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        if isinstance(value, hint):
            return value
        if not isinstance(value, dict):
            raise DescriptionError(f"{where}: expected a table of {hint.__name__} fields; got {value!r}")
        return _build(hint, value, where)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise DescriptionError(f"{where}: expected a list; got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if args and len(args) != len(value):
            raise DescriptionError(f"{where}: expected {len(args)} values; got {len(value)}")
        kinds = args or (Any,) * len(value)
        return tuple(_convert(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, kinds, strict=True)))
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise DescriptionError(f"{where}: expected a number; got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise DescriptionError(f"{where}: expected an integer; got {value!r}")
        return int(value)
    if hint is bool:
        if not isinstance(value, bool):
            raise DescriptionError(f"{where}: expected true or false; got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise DescriptionError(f"{where}: expected a string; got {value!r}")
        return value
    return value  # Any and types the file format cannot express: passed on for the dataclass to check


def _build(cls: type, data: dict[str, Any], where: str) -> Any:
    """An instance of dataclass ``cls`` from ``data``: unknown keys refused, the rest typed."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise DescriptionError(f"{where}: unknown key(s) {unknown}; {cls.__name__} takes {sorted(fields)}")
    kwargs = {k: _convert(v, hints[k], f"{where}.{k}") for k, v in data.items()}
    try:
        return cls(**kwargs)
    except (TypeError, ValueError, InvalidInputError) as exc:
        raise DescriptionError(f"{where}: {exc}") from exc


# ---- objects ------------------------------------------------------------------------------------------


def object_from_dict(data: dict[str, Any], where: str = "tool") -> ObjectModel:
    """An :class:`ObjectModel` from a tool description (the dict form of a tool file)."""
    data = dict(data)
    parts = data.pop("parts", None)
    if not isinstance(parts, list) or not parts:
        raise DescriptionError(f"{where}: 'parts' must be a non-empty list of part tables ([[parts]])")
    built = tuple(
        _build(Part, p, f"{where}.parts[{i}]") if isinstance(p, dict) else _bad_part(where, i, p)
        for i, p in enumerate(parts)
    )
    for key in ("name", "surface", "grasp_half_width_m", "grasp_slide_range_m"):
        if key not in data:
            raise DescriptionError(f"{where}: missing required key {key!r}")
    name = data["name"]
    if not isinstance(name, str) or not name.isidentifier():
        raise DescriptionError(f"{where}.name: a tool's name is an identifier (letters, digits, _); got {name!r}")
    for key in ("grasp_half_width_m", "grasp_slide_range_m"):
        v = _convert(data[key], float, f"{where}.{key}")
        if not 0.0 <= v < 0.5:
            raise DescriptionError(f"{where}.{key}: expected metres in [0, 0.5); got {v}")
        data[key] = v
    axis = data.get("symmetry_axis")
    if axis is not None:
        axis = _convert(axis, tuple[float, float, float], f"{where}.symmetry_axis")
        if sum(a * a for a in axis) < 1e-12:
            raise DescriptionError(f"{where}.symmetry_axis: must be a non-zero vector; got {list(axis)}")
    data["symmetry_axis"] = axis
    points = data.get("points", {})
    if not isinstance(points, dict):
        raise DescriptionError(f"{where}.points: expected a table of name = [x, y, z]; got {points!r}")
    data["points"] = {k: _convert(v, tuple[float, float, float], f"{where}.points.{k}") for k, v in points.items()}
    return _build(ObjectModel, {**data, "parts": built}, where)


def _bad_part(where: str, i: int, p: Any) -> Part:
    raise DescriptionError(f"{where}.parts[{i}]: expected a table of Part fields; got {p!r}")


def load_object(path: str | Path, *, register: bool = True) -> ObjectModel:
    """Read a tool file; ``register`` (default) makes its name known to every name lookup."""
    obj = object_from_dict(_read(Path(path)), str(path))
    if register:
        register_object(obj, replace=True)
    return obj


def resolve_object(spec: str | Path | ObjectModel) -> str:
    """An object name for the name-keyed front doors: a known name as it is, a tool file (``.toml`` /
    ``.json``) or an :class:`ObjectModel` registered first."""
    if isinstance(spec, ObjectModel):
        register_object(spec, replace=True)
        return spec.name
    s = str(spec)
    if s.lower().endswith(SUFFIXES):
        return load_object(s).name
    return s


# ---- scenes -------------------------------------------------------------------------------------------


def scene_from_dict(data: dict[str, Any], where: str = "scene") -> SceneConfig:
    """A :class:`SceneConfig` from a scene description: every key a field, nested tables nested."""
    scene = _build(SceneConfig, data, where)
    try:
        scene.camera.T_world_cam_mujoco()  # a camera that cannot look anywhere is refused here
        scene.T_world_ref  # noqa: B018 (validates the reference pose)
    except InvalidInputError as exc:
        raise DescriptionError(f"{where}: {exc}") from exc
    return scene


def load_scene(path: str | Path | None) -> SceneConfig:
    """Read a scene file (``None``: the default scene)."""
    if path is None:
        return SceneConfig()
    return scene_from_dict(_read(Path(path)), str(path))


__all__ = [
    "DescriptionError",
    "load_object",
    "load_scene",
    "object_from_dict",
    "resolve_object",
    "scene_from_dict",
]

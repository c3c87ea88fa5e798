"""``skilladapt models list | show | export | declare``: the trained model sets under a models root.

A model set is a directory holding a ``bundle.json`` (:mod:`skilladapt.learning.bundle`); ``list``
finds every one under ``--models-root`` (any layout: the simulator's ``<object>/<modality>-<preset>-<hash>/models``
or the core's ``<object>/<modality>-<preset>/models``) and prints its object, modality, preset and
whether it is complete (every model trained to its planned steps, the confidence calibrated).
``show`` prints one bundle; ``export`` copies one set's files (checkpoints and temporary files
left out) into a folder or a ``.tar.gz`` archive to copy to a robot, where
:func:`skilladapt.learning.pipeline.load_aligner` reads it. ``declare`` records with one set the
grasp family of its object (``grasp_family.json``: :func:`skilladapt.learning.bundle.write_grasp_family`),
which ``load_aligner`` and the adapter then apply; nothing is retrained.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tarfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from skilladapt.errors import InvalidInputError, SkillAdaptError
from skilladapt.geometry.grasp_family import GRASP_FAMILY_NAMES, describe_grasp_family, grasp_family_named
from skilladapt.learning.bundle import (
    BUNDLE,
    CONFIDENCE,
    bundle_complete,
    calibrated_for_grasp_family,
    read_bundle,
    read_grasp_family,
    write_grasp_family,
)
from skilladapt.learning.cascade_set import CASCADE_PRESET, INNER, OUTER, cascade_ready, is_cascade, read_cascade

#: files a model set does not need on the robot (training checkpoints, superseded files, partial writes)
_LEFT_OUT = (".ckpt.", ".prev", ".tmp", ".part")


@dataclass
class ModelSet:
    path: Path
    object: str
    modality: str
    preset: str
    complete: bool
    calibrated: bool
    bytes: int
    error: str | None = None

    def selector(self) -> str:
        return f"{self.object}:{self.modality}:{self.preset}"


def _preset_of(path: Path, modality: str) -> str:
    """``<modality>-<preset>[-<hash>]`` of the folder above ``models`` (the folder itself otherwise)."""
    name = (path.parent if path.name == "models" else path).name
    rest = name.removeprefix(f"{modality}-")
    parts = rest.split("-")
    if len(parts) > 1 and len(parts[-1]) == 8 and all(c in "0123456789abcdef" for c in parts[-1]):
        parts = parts[:-1]  # the simulator's config hash
    return "-".join(parts) or "?"


def _size(path: Path) -> int:
    return sum(f.stat().st_size for f in path.iterdir() if f.is_file() and not f.is_symlink())


def _calibrated(conf: Path) -> bool:
    """A ``confidence.json`` whose calibration did not fail (a failed one leaves the models uncalibrated)."""
    if not conf.exists():
        return False
    try:
        c = json.loads(conf.read_text())
    except (OSError, ValueError):
        return False
    cal = c.get("calibration") if isinstance(c, dict) else None
    return not (isinstance(cal, dict) and cal.get("failed"))


def _describe_cascade(path: Path) -> ModelSet:
    """A cascade model set as one entry: the inner member's object and modality, preset ``cascade``;
    complete when both members are and the cascade's own confidence is calibrated."""
    try:
        read_cascade(path)
        b = read_bundle(path / INNER)
    except SkillAdaptError as exc:
        return ModelSet(path, "?", "?", CASCADE_PRESET, False, False, 0, error=str(exc))
    calibrated = _calibrated(path / CONFIDENCE)
    size = _size(path) + _size(path / OUTER) + _size(path / INNER)
    return ModelSet(path, b.object, b.modality, CASCADE_PRESET, cascade_ready(path) and calibrated, calibrated, size)


def describe(path: Path) -> ModelSet:
    path = Path(path)
    if is_cascade(path):
        return _describe_cascade(path)
    try:
        b = read_bundle(path)
    except SkillAdaptError as exc:
        return ModelSet(path, "?", "?", "?", False, False, 0, error=str(exc))
    calibrated = _calibrated(path / CONFIDENCE)
    return ModelSet(
        path,
        b.object,
        b.modality,
        _preset_of(path, b.modality),
        bundle_complete(b) and calibrated,
        calibrated,
        _size(path),
    )


def find(root: Path) -> list[ModelSet]:
    """Every model set under ``root`` (sorted by object, modality, preset, path)."""
    root = Path(root)
    if not root.is_dir():
        return []
    dirs = {b.parent for b in root.rglob(BUNDLE) if ".tmp" not in b.parent.as_posix()}
    # a cascade's members are listed as the cascade (its cascade.json is one folder up)
    dirs = {d.parent if d.name in (OUTER, INNER) and is_cascade(d.parent) else d for d in dirs}
    found = [describe(d) for d in dirs]
    return sorted(found, key=lambda m: (m.object, m.modality, m.preset, str(m.path)))


def select(root: Path, model: str) -> ModelSet:
    """A model set by path, or by ``OBJECT[:MODALITY[:PRESET]]`` (the one complete match under ``root``)."""
    p = Path(model)
    if (p / BUNDLE).exists() or is_cascade(p):
        return describe(p)
    if (p / "models" / BUNDLE).exists() or is_cascade(p / "models"):
        return describe(p / "models")
    want = model.split(":")
    if len(want) > 3:
        raise InvalidInputError(f"{model!r}: expected a model directory or OBJECT[:MODALITY[:PRESET]]")
    keys = ("object", "modality", "preset")
    hits = [m for m in find(root) if all(getattr(m, k) == v for k, v in zip(keys, want, strict=False) if v)]
    complete = [m for m in hits if m.complete]
    hits = complete or hits
    if not hits:
        raise InvalidInputError(
            f"no model set {model!r} under {root}; see: skilladapt models list --models-root {root}"
        )
    if len(hits) > 1:
        listing = "\n".join(f"  {m.selector()}  {m.path}" for m in hits)
        raise InvalidInputError(f"{model!r} matches {len(hits)} model sets under {root}; name one:\n{listing}")
    return hits[0]


def _fmt_bytes(n: int) -> str:
    return f"{n / 1e6:.1f} MB" if n >= 1e5 else f"{n / 1e3:.0f} kB" if n >= 1e3 else f"{n} B"


def cmd_list(args: argparse.Namespace) -> int:
    sets = find(args.models_root)
    if args.json:
        print(json.dumps([asdict(m) | {"path": str(m.path)} for m in sets], indent=1))
        return 0
    if not sets:
        print(f"no model sets under {args.models_root}")
        return 0
    print(f"{'object':14s} {'modality':8s} {'preset':8s} {'state':12s} {'size':>9s}  path")
    for m in sets:
        state = (
            "unreadable"
            if m.error
            else "complete"
            if m.complete
            else "uncalibrated"
            if not m.calibrated
            else "incomplete"
        )
        print(f"{m.object:14s} {m.modality:8s} {m.preset:8s} {state:12s} {_fmt_bytes(m.bytes):>9s}  {m.path}")
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    m = select(args.models_root, args.model)
    if m.error:
        print(f"{m.path}: {m.error}")
        return 2
    if is_cascade(m.path):
        man = read_cascade(m.path)
        print(f"{m.path}")
        print(f"object {m.object}, modality {m.modality}, a cascade; complete: {'yes' if m.complete else 'no'}")
        print(
            f"  servo budget {man.time_budget_s} s, of which the outer ({OUTER}/) stage at most {man.outer_budget_s} s"
        )
        conf = m.path / CONFIDENCE
        if conf.exists():
            print(f"  confidence: {json.loads(conf.read_text()).get('source')}")
        print(f"  grasp family: {describe_grasp_family(read_grasp_family(m.path))}")
        print(f"members: {m.path / OUTER}, {m.path / INNER} (skilladapt models show on each)")
        return 0
    bundle = read_bundle(m.path)
    b = bundle.to_json()
    family = read_grasp_family(m.path)
    if args.json:
        out = {"path": str(m.path), "complete": m.complete, "bundle": b}
        out["grasp_family"] = None if family is None else family.to_json()
        print(json.dumps(out, indent=1, default=str))
        return 0
    print(f"{m.path}")
    print(f"object {m.object}, modality {m.modality}, preset {m.preset}; complete: {'yes' if m.complete else 'no'}")
    print(f"  bundle version {bundle.version}; servo models: {bundle.servo_models.value}")
    for key in ("segmenter", "coarse", "fine", "use_fine", "symmetry", "servo"):
        if b.get(key) is not None:
            print(f"  {key}: {json.dumps(b[key], default=str)}")
    conf = m.path / CONFIDENCE
    if conf.exists():
        c = json.loads(conf.read_text())
        cal = c.get("calibration", {})
        print(f"  confidence: {c.get('source')}; servo models {cal.get('servo_models', 'f->g')}")
    print(f"  grasp family: {describe_grasp_family(family)}")
    print("files:")
    for f in sorted(m.path.iterdir()):
        if f.is_file():
            print(f"  {f.name:40s} {_fmt_bytes(f.stat().st_size):>9s}")
    return 0


def _files(path: Path) -> list[Path]:
    """The files to ship, relative to ``path`` (a cascade's members' too, under ``outer/``, ``inner/``)."""
    folders = [Path(".")] + ([Path(OUTER), Path(INNER)] if is_cascade(path) else [])
    return [
        rel / f.name
        for rel in folders
        for f in sorted((path / rel).iterdir())
        if f.is_file() and not f.is_symlink() and not any(s in f.name for s in _LEFT_OUT)
    ]


def export(m: ModelSet, dest: Path, *, force: bool = False) -> Path:
    """Copy a model set to ``dest``: a folder, or an archive when ``dest`` ends in ``.tar.gz`` / ``.tgz``."""
    if m.error:
        raise InvalidInputError(f"{m.path}: {m.error}")
    if not m.complete and not force:
        raise InvalidInputError(
            f"{m.path} is not complete (a model cut short, or the confidence not calibrated); --force exports it"
        )
    dest = Path(dest)
    if dest.exists() and not force:
        raise InvalidInputError(f"{dest} exists; remove it or pass --force")
    files = _files(m.path)
    name = f"{m.object}-{m.modality}-{m.preset}"
    if dest.name.endswith((".tar.gz", ".tgz")):
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = dest.with_name(dest.name + ".part")
        with tarfile.open(tmp, "w:gz") as tar:
            for f in files:
                tar.add(m.path / f, arcname=f"{name}/{f.as_posix()}", recursive=False)
        tmp.replace(dest)
        return dest
    if dest.exists():
        shutil.rmtree(dest)
    tmp = dest.with_name(dest.name + ".part")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for f in files:
        (tmp / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(m.path / f, tmp / f)
    tmp.rename(dest)
    return dest


def cmd_export(args: argparse.Namespace) -> int:
    m = select(args.models_root, args.model)
    out = export(m, args.to, force=args.force)
    print(f"exported {m.selector()} ({m.path}) to {out}: load it with skilladapt.learning.pipeline.load_aligner")
    return 0


def cmd_declare(args: argparse.Namespace) -> int:
    m = select(args.models_root, args.model)
    if m.error:
        print(f"{m.path}: {m.error}")
        return 2
    write_grasp_family(m.path, grasp_family_named(args.grasp_family, args.closing_axis))
    print(f"{m.selector()} ({m.path}): grasp family {describe_grasp_family(read_grasp_family(m.path))}")
    try:
        stale = m.calibrated and not calibrated_for_grasp_family(m.path)
    except SkillAdaptError as e:  # a confidence file this code cannot read: say so, the declaration stands
        print(f"its confidence cannot be read ({e}); calibrate it again with skilladapt calibrate")
        return 0
    if stale:
        print(
            "its confidence was calibrated with another grasp family: calibrate it for this one with "
            f"skilladapt calibrate --object {m.object} --modality {m.modality} --preset {m.preset} "
            "(or skilladapt train, which does it)"
        )
    return 0


def register(sub: Any, default_root: Path) -> None:
    p = sub.add_parser("models", help="list, show or export trained model sets", description=__doc__.splitlines()[0])
    ms = p.add_subparsers(dest="models_cmd", metavar="ACTION", required=True)

    def root(q: argparse.ArgumentParser) -> None:
        q.add_argument(
            "--models-root",
            "--artifacts",
            dest="models_root",
            metavar="DIR",
            type=Path,
            default=default_root,
            help=f"where the model sets are (default {default_root})",
        )

    q = ms.add_parser("list", help="every model set under the models root: object, modality, preset, state")
    root(q)
    q.add_argument("--json", action="store_true", help="print JSON instead of a table")
    q.set_defaults(func=cmd_list)
    model_help = "a model directory, or OBJECT[:MODALITY[:PRESET]] of one listed by: skilladapt models list"
    q = ms.add_parser("show", help="one model set: its bundle, calibration and files")
    q.add_argument("model", help=model_help)
    root(q)
    q.add_argument("--json", action="store_true", help="print the bundle as JSON")
    q.set_defaults(func=cmd_show)
    q = ms.add_parser("export", help="copy one model set to a folder or a .tar.gz archive (for a robot)")
    q.add_argument("model", help=model_help)
    q.add_argument("--to", type=Path, required=True, help="destination folder, or an archive path ending in .tar.gz")
    root(q)
    q.add_argument("--force", action="store_true", help="overwrite the destination; export an incomplete set")
    q.set_defaults(func=cmd_export)
    q = ms.add_parser(
        "declare",
        help="declare with one model set what the gripper lets differ between two grasps (nothing retrained)",
    )
    q.add_argument("model", help=model_help)
    q.add_argument(
        "--grasp-family",
        required=True,
        choices=GRASP_FAMILY_NAMES,
        help="planar: parallel jaws on a handle that does not roll (alignments projected onto it); none: withdraw",
    )
    q.add_argument(
        "--closing-axis",
        default="y",
        choices=("x", "y", "z"),
        help="the EEF axis the fingers close along: x, y or z (default y)",
    )
    root(q)
    q.set_defaults(func=cmd_declare)

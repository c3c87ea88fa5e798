"""The rig contract of ``skilladapt collect | train | align | calibrate`` (docs/cli.md, "Rigs").

A rig is whatever a robot cell needs to run the learning pipeline: the :class:`~skilladapt.protocols.Robot`
and :class:`~skilladapt.protocols.Camera` the method talks to, the reference pose the collection
moves around, and a way to get the object into (or out of) the gripper. ``--rig MODULE:FACTORY``
names a function ``FACTORY(**options) -> Rig``; the options are the rig's own command-line flags
(``add_arguments(parser, command)`` in the same module, optional) and any ``--rig-option KEY=VALUE``.

Required of a rig: :meth:`Rig.station`. Optional, each taking over one step of the core pipeline
(:mod:`skilladapt.commands.learn`) where a rig does it its own way -- the simulator does, because it
caches datasets and models by content hash and scores every alignment against its ground truth:

``resolve_object(name) -> str``
    the object's name from the ``--object`` argument (e.g. a tool file registered by the rig);
``model_dir(object_name, modality, preset, root) -> Path``
    where the models live (default ``<root>/<object>/<modality>-<preset>/models``);
``models_ready(model_dir) -> bool``
    whether trained models are there and finished (default: a complete ``bundle.json``);
``ensure_datasets(object_name, modality, preset, root, progress) -> (eef_dir, object_dir)``
    both collections, resumable (default: :func:`skilladapt.learning.pipeline.collect_eef` and
    ``collect_object`` through :meth:`Rig.station`);
``ensure_models(object_name, modality, preset, root, progress) -> Path``
    collect what is missing, train and calibrate (default: the pipeline's functions);
``recalibrate(model_dir, object_name, modality, preset, root) -> None``
    the confidence calibration again (default: ``calibrate_confidence`` through a station);
With ``--device`` other than the CPU, ``ensure_models`` and ``recalibrate`` are called with a
``device=`` keyword too (a torch device name, :func:`skilladapt.learning.device.resolve_device`).

``train_objects(objects, modality, preset, root, *, progress, address, workers, threads_per_task) -> dict``
    several objects' ``ensure_models`` at once, one task each on :mod:`skilladapt.fanout` (Ray; local, or
    the cluster at ``address``); ``skilladapt train --objects A B ...`` needs it (the simulator has it);
``train_report(model_dir) -> list[str]``
    extra lines ``skilladapt train`` prints (the simulator's segmentation score, for instance).

Rigs are found by name too: a plug-in of the ``skilladapt.commands`` entry-point group may call
:func:`register_rig` (the simulator registers ``sim`` as the default when it is installed).
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from skilladapt.errors import InvalidInputError
from skilladapt.protocols import Camera, Robot
from skilladapt.types import F64

#: why a station is opened (a rig may prepare differently: a new grasp to align, the reference to collect)
PURPOSES = ("collect", "calibrate", "align")


@dataclass
class Station:
    """A rig made ready for one step: the robot and camera with ``held`` in the gripper (None: empty).

    ``reference_pose``: ``T_world_eef`` the collection displaces around (None: where the robot is
    when the collection starts). ``move``: how the collection moves the arm between samples (None:
    ``robot.move_eef_to``). ``description``: a JSON-able description of the rig (camera, scene,
    object; ``"fingerprint"`` identifies it), written into the datasets; a resume under another rig
    is refused. ``truth_X``: evaluation only (a simulator's true alignment ``X``): ``skilladapt align``
    prints its error when it is given; the aligner never sees it.
    """

    robot: Robot
    camera: Camera
    reference_pose: F64 | None = None
    move: Callable[[F64], Any] | None = None
    description: dict[str, Any] | None = None
    truth_X: F64 | None = None
    info: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class Rig(Protocol):
    """What ``skilladapt collect | train | align | calibrate`` need of a robot cell."""

    def station(self, held: str | None, modality: str, purpose: str) -> AbstractContextManager[Station]:
        """Make the cell ready and yield its :class:`Station`; leaving the context releases it.

        ``held``: the object that must be in the gripper (None: nothing). ``modality``: the camera
        stream (``rgb``, ``depth``, ``rgbd``). ``purpose``: one of :data:`PURPOSES`: ``collect`` and
        ``calibrate`` want the object at its reference grasp (the one the models are trained on),
        ``align`` at the grasp to align (a real rig asks the operator; a simulator draws one).
        """
        ...


class SimpleRig:
    """A :class:`Rig` from one robot and one camera (the object is placed by hand, so each station
    asks the operator through ``prompt`` and waits for Enter; pass ``prompt=None`` not to ask)."""

    def __init__(
        self,
        robot: Robot,
        camera: Camera,
        *,
        reference_pose: F64 | None = None,
        description: dict[str, Any] | None = None,
        prompt: Callable[[str], Any] | None = input,
    ) -> None:
        self.robot, self.camera = robot, camera
        self.reference_pose, self.description, self.prompt = reference_pose, description, prompt

    @contextmanager
    def _station(self, held: str | None, modality: str, purpose: str) -> Iterator[Station]:
        if self.prompt is not None:
            what = "empty the gripper" if held is None else f"put the {held} in the gripper"
            grasp = " at its reference grasp" if held is not None and purpose != "align" else ""
            self.prompt(f"[{purpose}] {what}{grasp}, then press Enter ")
        yield Station(self.robot, self.camera, self.reference_pose, description=self.description)

    def station(self, held: str | None, modality: str, purpose: str) -> AbstractContextManager[Station]:
        return self._station(held, modality, purpose)


# --------------------------------------------------------------------------------------------
# finding a rig
# --------------------------------------------------------------------------------------------

_REGISTERED: dict[str, str] = {}
_DEFAULT: list[str] = []


def register_rig(name: str, spec: str, *, default: bool = False) -> None:
    """Make ``--rig NAME`` mean ``--rig MODULE:FACTORY`` (``spec``); ``default``: used without ``--rig``."""
    _REGISTERED[name] = spec
    if default and name not in _DEFAULT:
        _DEFAULT.append(name)


def registered_rigs() -> dict[str, str]:
    return dict(_REGISTERED)


def default_rig() -> str | None:
    """The spec used when ``--rig`` is not given (the first registered default), or None."""
    return _REGISTERED[_DEFAULT[0]] if _DEFAULT else None


def resolve_spec(spec: str | None) -> str:
    """``MODULE:FACTORY`` of a ``--rig`` value (a registered name or a spec), the default when None."""
    if spec is None:
        d = default_rig()
        if d is None:
            raise InvalidInputError(
                "no rig: pass --rig MODULE:FACTORY (a function returning a Rig; see docs/cli.md), "
                "or install the simulator (skilladapt[sim]) for its default rig"
            )
        return d
    spec = _REGISTERED.get(spec, spec)
    if ":" not in spec:
        raise InvalidInputError(f"--rig {spec!r}: expected MODULE:FACTORY or one of {sorted(_REGISTERED) or '(none)'}")
    return spec


def _module_of(spec: str) -> Any:
    mod, _, _fn = spec.partition(":")
    try:
        return importlib.import_module(mod)
    except ImportError as exc:
        raise InvalidInputError(f"--rig {spec!r}: cannot import {mod!r} ({exc})") from exc


def add_rig_arguments(spec: str, parser: argparse.ArgumentParser, command: str) -> list[str]:
    """Add the rig module's own flags (its ``add_arguments(parser, command)``, if any) in a group;
    returns their destination names (what :func:`make_rig` passes to the factory)."""
    module = _module_of(spec)
    add = getattr(module, "add_arguments", None)
    if add is None:
        return []
    group = parser.add_argument_group(f"rig options ({spec})")
    before = {a.dest for a in group._group_actions}
    add(group, command)
    return [a.dest for a in group._group_actions if a.dest not in before]


def parse_rig_options(pairs: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for kv in pairs:
        key, sep, val = kv.partition("=")
        if not sep or not key.strip():
            raise InvalidInputError(f"--rig-option {kv!r}: expected KEY=VALUE")
        out[key.strip().replace("-", "_")] = val
    return out


def make_rig(spec: str, options: dict[str, Any]) -> Rig:
    """Call the factory ``spec`` names with ``options``; it must return a :class:`Rig`."""
    mod, _, fn = spec.partition(":")
    factory = getattr(_module_of(spec), fn, None)
    if not callable(factory):
        raise InvalidInputError(f"--rig {spec!r}: {mod!r} has no function {fn!r}")
    try:
        rig = factory(**options)
    except TypeError as exc:  # options the factory does not take
        raise InvalidInputError(f"--rig {spec!r}: {fn}({', '.join(options)}) failed: {exc}") from exc
    if not isinstance(rig, Rig):
        raise InvalidInputError(
            f"--rig {spec!r} returned {type(rig).__name__}, which has no station() (see docs/cli.md)"
        )
    return rig

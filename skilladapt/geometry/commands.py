"""The command algebra: one registry of end-effector command kinds (docs/design.md §2).

A *command kind* (the one name for what was also called a layout, a mode or a pose layout) says what
one EEF command is: its shape, the frame it is expressed in, and three maps, all exact:

* :meth:`CommandSpec.rewrite` — the command the skill meant for the *virtual* EEF, rewritten by the
  corrective transform ``C`` for the real EEF (:mod:`skilladapt.geometry.correction`'s algebra:
  pose ``T -> T·C``, delta ``Δ -> C⁻¹ΔC``, body twist ``ξ -> Ad_{C⁻¹}ξ``, world twist
  :func:`~skilladapt.geometry.correction.adapt_world_twist`, ``xyz_rotvec`` through the pose);
* :meth:`CommandSpec.to_pose` — the absolute targets ``T_world_eef`` it commands from a reference
  pose (relative kinds) and a cycle time (velocity kinds);
* :meth:`CommandSpec.from_pose` — the inverse: absolute targets re-expressed as commands of the kind.

The core kinds are :data:`COMMAND_KINDS` (``pose``, ``xyz_rotvec``, ``delta_eef``, ``twist_eef``,
``twist_world``); an integration registers its own with :func:`register` (the LeRobot mapping
registers ``delta_lerobot``). :func:`command_kind` looks one up by name. The adapter
(:class:`skilladapt.adaptation.policy.AdaptedPolicy`), the guard (:mod:`skilladapt.safety.validation`),
the replays and the LeRobot steps all use this registry. The public keyword is ``command=`` (the
LeRobot steps keep ``mode=`` / ``action_mode=`` for their saved configurations, resolved here too).

:func:`resolve_correction` is the one resolver of a correction given as an adapter ``Correction``, a
bare 4x4 or a zero-argument callable returning either.

Pure numpy; imports nothing of the package but :mod:`skilladapt.errors`, :mod:`.se3` and :mod:`.correction`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, cast, get_args

import numpy as np
from numpy.typing import ArrayLike

from skilladapt.errors import InvalidInputError, NoSkillGraspError
from skilladapt.geometry import se3
from skilladapt.geometry.correction import adapt_delta, adapt_pose, adapt_twist, adapt_world_twist
from skilladapt.types import F64

#: The names of the core command kinds (the type of the public ``command=`` keyword).
CommandKind = Literal["pose", "delta_eef", "twist_eef", "twist_world", "xyz_rotvec"]
#: The core command kinds, in :data:`CommandKind`'s order.
COMMAND_KINDS: tuple[str, ...] = get_args(CommandKind)

Frame = Literal["world", "eef"]


@dataclass(frozen=True)
class CommandSpec:
    """One command kind: ``name``, the ``shape`` of one command (a chunk is ``(K, *shape)``), the
    ``frame`` it is expressed in, a ``description``; ``relative``: its targets are relative to a
    reference pose; ``velocity``: it is a rate, held for ``dt``; ``needs_reference``: :meth:`rewrite`
    needs the measured real EEF pose. Subclasses implement the three maps."""

    name: str
    shape: tuple[int, ...]
    frame: Frame
    description: str
    relative: bool = False
    velocity: bool = False
    needs_reference: bool = False

    def check(self, command: ArrayLike, what: str) -> F64:
        """``command`` (one or a chunk) as float64, finite and of this kind's shape (4x4 kinds: rigid),
        by :func:`skilladapt.geometry.se3.check_rigid` / :func:`~skilladapt.geometry.se3.check_vector`."""
        if self.shape == (4, 4):
            return se3.check_rigid(command, what, batch=True)
        return se3.check_vector(command, self.shape[-1], what, batch=True)

    def rewrite(self, command: F64, C: F64, T_ref: F64 | None = None, **options: Any) -> F64:
        """The command for the virtual EEF, rewritten for the real EEF by ``C`` (one or a chunk)."""
        raise NotImplementedError

    def to_pose(self, command: F64, T_ref: F64 | None = None, dt: float | None = None) -> F64:
        """Absolute targets ``(4, 4)`` (one command) or ``(K, 4, 4)`` (a chunk ``(K, *shape)``; relative
        kinds are applied one after the other from ``T_ref``). Inputs are taken as already checked."""
        raise NotImplementedError

    def from_pose(self, T_targets: F64, T_ref: F64 | None = None, dt: float | None = None) -> F64:
        """Absolute targets ``(K, 4, 4)`` re-expressed as ``K`` commands of this kind (the inverse of
        :meth:`to_pose`: relative kinds each from the target before, the first from ``T_ref``)."""
        raise NotImplementedError

    def rewrite_xyz_rotvec(self, values: F64, C: F64, T_ref: F64 | None = None, **options: Any) -> F64:
        """:meth:`rewrite` of 6-vector commands ``(..., 6)``: a 4x4 kind travels as ``[x, y, z, rx, ry,
        rz]`` (:func:`~skilladapt.geometry.se3.from_xyz_rotvec`), as in LeRobot's ``ee.*`` actions."""
        if self.shape == (4, 4):
            return se3.to_xyz_rotvec(self.rewrite(se3.from_xyz_rotvec(values), C, T_ref, **options))
        return self.rewrite(values, C, T_ref, **options)

    def _chunk(self, command: F64) -> tuple[F64, bool]:
        single = command.shape == self.shape
        return (command[None] if single else command), single


def _need(x: Any, what: str, kind: str) -> Any:
    if x is None:
        raise InvalidInputError(f"a {kind} command needs {what}")
    return x


class _Pose(CommandSpec):
    def rewrite(self, command: F64, C: F64, T_ref: F64 | None = None, **options: Any) -> F64:
        return adapt_pose(command, C)

    def to_pose(self, command: F64, T_ref: F64 | None = None, dt: float | None = None) -> F64:
        return command

    def from_pose(self, T_targets: F64, T_ref: F64 | None = None, dt: float | None = None) -> F64:
        return T_targets


class _XyzRotvec(CommandSpec):
    def rewrite(self, command: F64, C: F64, T_ref: F64 | None = None, **options: Any) -> F64:
        return se3.to_xyz_rotvec(adapt_pose(se3.from_xyz_rotvec(command), C))

    def to_pose(self, command: F64, T_ref: F64 | None = None, dt: float | None = None) -> F64:
        return se3.from_xyz_rotvec(command)

    def from_pose(self, T_targets: F64, T_ref: F64 | None = None, dt: float | None = None) -> F64:
        return se3.to_xyz_rotvec(T_targets)


def _relative_steps(T_targets: F64, T_ref: F64) -> tuple[F64, F64]:
    """(the pose before each target, the EEF-frame step to it)."""
    prev = np.concatenate([T_ref[None], T_targets[:-1]])
    return prev, se3.inverse(prev) @ T_targets


def _chain(T_ref: F64, steps: F64) -> F64:
    out = np.empty((len(steps), 4, 4))
    cur = T_ref
    for k in range(len(steps)):
        cur = cur @ steps[k]
        out[k] = cur
    return out


class _DeltaEEF(CommandSpec):
    def rewrite(self, command: F64, C: F64, T_ref: F64 | None = None, **options: Any) -> F64:
        return adapt_delta(command, C)

    def to_pose(self, command: F64, T_ref: F64 | None = None, dt: float | None = None) -> F64:
        chunk, single = self._chunk(command)
        out = _chain(_need(T_ref, "T_ref, the pose it is relative to", self.name), chunk)
        return out[0] if single else out

    def from_pose(self, T_targets: F64, T_ref: F64 | None = None, dt: float | None = None) -> F64:
        return _relative_steps(T_targets, _need(T_ref, "T_ref", self.name))[1]


class _TwistEEF(CommandSpec):
    def rewrite(self, command: F64, C: F64, T_ref: F64 | None = None, **options: Any) -> F64:
        return adapt_twist(command, C)

    def to_pose(self, command: F64, T_ref: F64 | None = None, dt: float | None = None) -> F64:
        chunk, single = self._chunk(command)
        T = _need(T_ref, "T_ref, the pose it is relative to", self.name)
        out = _chain(T, se3.exp(chunk * float(_need(dt, "a cycle time dt", self.name))))
        return out[0] if single else out

    def from_pose(self, T_targets: F64, T_ref: F64 | None = None, dt: float | None = None) -> F64:
        rel = _relative_steps(T_targets, _need(T_ref, "T_ref", self.name))[1]
        return se3.log(rel) / float(_need(dt, "dt", self.name))


class _TwistWorld(CommandSpec):
    def rewrite(self, command: F64, C: F64, T_ref: F64 | None = None, **options: Any) -> F64:
        return adapt_world_twist(command, _need(T_ref, "the measured real EEF pose T_world_eef", self.name), C)

    def to_pose(self, command: F64, T_ref: F64 | None = None, dt: float | None = None) -> F64:
        chunk, single = self._chunk(command)
        dt_s = float(_need(dt, "a cycle time dt", self.name))
        out = np.empty((len(chunk), 4, 4))
        cur = _need(T_ref, "T_ref, the pose it is relative to", self.name)
        for k in range(len(chunk)):
            v, w = chunk[k, :3] * dt_s, chunk[k, 3:] * dt_s
            cur = se3.make(se3.so3_exp(w) @ cur[:3, :3], cur[:3, 3] + v)
            out[k] = cur
        return out[0] if single else out

    def from_pose(self, T_targets: F64, T_ref: F64 | None = None, dt: float | None = None) -> F64:
        # linear velocity of the EEF origin, world angular velocity
        prev = np.concatenate([_need(T_ref, "T_ref", self.name)[None], T_targets[:-1]])
        dt_s = float(_need(dt, "dt", self.name))
        v = (T_targets[:, :3, 3] - prev[:, :3, 3]) / dt_s
        w = se3.so3_log(T_targets[:, :3, :3] @ np.swapaxes(prev[:, :3, :3], -1, -2)) / dt_s
        return np.concatenate([v, w], axis=-1)


_REGISTRY: dict[str, CommandSpec] = {}


def register(spec: CommandSpec, *, replace: bool = False) -> CommandSpec:
    """Add a command kind to the registry (``replace=True`` to re-register one of the same name, e.g.
    when its module is reloaded). Returns ``spec``."""
    if not isinstance(spec, CommandSpec):
        raise InvalidInputError(f"register() takes a CommandSpec; got {type(spec).__name__}")
    old = _REGISTRY.get(spec.name)
    if old is not None and not replace and type(old) is not type(spec):
        raise InvalidInputError(f"command kind {spec.name!r} is already registered ({type(old).__name__})")
    _REGISTRY[spec.name] = spec
    return spec


def registered() -> tuple[str, ...]:
    """Every registered command kind's name (the core kinds first)."""
    return tuple(_REGISTRY)


def command_kind(name: object, *, allowed: tuple[str, ...] | None = None) -> CommandSpec:
    """The registered kind called ``name`` (only one of ``allowed``, if given), else
    :class:`~skilladapt.errors.InvalidInputError` naming the known ones."""
    spec = _REGISTRY.get(name) if isinstance(name, str) else None
    if spec is None or (allowed is not None and name not in allowed):
        names = registered() if allowed is None else allowed
        raise InvalidInputError(f"unknown command kind {name!r}; expected one of {', '.join(names)}")
    return spec


for _spec in (
    _Pose("pose", (4, 4), "world", "absolute EEF target T_world_eef"),
    _DeltaEEF("delta_eef", (4, 4), "eef", "EEF-frame displacement from the current target", relative=True),
    _TwistEEF("twist_eef", (6,), "eef", "EEF-frame (body) twist (v [m/s], w [rad/s])", relative=True, velocity=True),
    _TwistWorld(
        "twist_world", (6,), "world", "world-frame twist at the EEF origin (v [m/s], w [rad/s])",
        relative=True, velocity=True, needs_reference=True,
    ),
    _XyzRotvec("xyz_rotvec", (6,), "world", "absolute EEF target [x, y, z, rx, ry, rz] (m, rad)"),
):
    register(_spec)
del _spec


# --------------------------------------------------------------------------------------------
# the one correction resolver
# --------------------------------------------------------------------------------------------

#: A correction as the integrations take it: an adapter ``Correction`` (anything with ``C_eef``), a
#: 4x4 ``C_eef``, a zero-argument callable returning either, or ``None`` (none yet).
CorrectionSource = Any | Callable[[], Any] | None


def untorch(x: object) -> object:
    """A torch tensor (found by duck typing: torch is not a dependency) as a detached CPU numpy array
    (floating tensors as float64: bfloat16 / float16 have no numpy twin); anything else unchanged."""
    if type(x).__module__.startswith("torch") and hasattr(x, "detach") and hasattr(x, "cpu"):
        t: Any = x.detach().cpu()
        if getattr(t, "is_complex", lambda: False)():
            return t.numpy()
        if getattr(t, "is_floating_point", lambda: False)():
            t = t.double()
        return t.numpy()
    return x


def resolve_correction(
    source: CorrectionSource,
    *,
    check: Callable[[Any], F64 | None] | None = None,
    validate: Callable[[Any], F64] | None = None,
    call: bool = True,
) -> F64:
    """The current ``C_eef`` (a checked rigid 4x4 float64) from a correction source: the one resolver of
    the replays and the LeRobot steps.

    ``source``: a 4x4 (numpy, list or torch tensor), an object with ``C_eef`` (an adapter
    :class:`~skilladapt.adaptation.adapter.Correction`, a :class:`~skilladapt.safety.CorrectionStamp`),
    or — with ``call`` — a zero-argument callable returning either. An object with ``C_eef`` is checked
    before use: by ``check(obj)`` when given (which may return the validated ``C`` itself), else by its
    own ``check()`` (confidence, age, trained range). The matrix is then validated by ``validate``
    (default :func:`skilladapt.geometry.se3.check_rigid`). Raises :class:`~skilladapt.errors.NoSkillGraspError`
    when there is none (``None``, or a callable returning ``None``) and, by default,
    :class:`~skilladapt.errors.InvalidTransformError` / :class:`~skilladapt.errors.ShapeError` if it is
    not a rigid 4x4 transform.
    """
    if source is None:
        raise NoSkillGraspError(
            "no corrective transform C: record the skill grasp and the deployment grasp first, or pass "
            "correction=<4x4 C_eef or a zero-argument callable returning it>"
        )
    C = source() if call and callable(source) else source
    if hasattr(C, "C_eef"):  # a Correction: checked (confidence, age, range) before use
        if check is not None:
            checked = check(C)
            if checked is not None:
                return checked
        else:
            own = getattr(C, "check", None)
            if not callable(own):
                raise InvalidInputError(
                    f"a correction with C_eef must be checkable (a Correction has check()); got {type(C).__name__}"
                )
            own()
        C = C.C_eef
    if C is None:
        raise NoSkillGraspError(
            "the correction source returned None: the skill grasp or the deployment grasp has not been "
            "recorded yet, so there is no corrective transform C to adapt commands with"
        )
    C = untorch(C)
    if validate is not None:
        return validate(C)
    return se3.check_rigid(cast(ArrayLike, C), "C_eef (corrective transform)")

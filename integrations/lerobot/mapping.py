"""The LeRobot mapping, pure numpy: importable and tested without LeRobot (docs/design.md §2).

What the LeRobot steps do to numbers, with no LeRobot or torch import: the action kinds (``mode``) and
the command kinds of :mod:`skilladapt.geometry.commands` behind them, the ``delta_lerobot`` kind (it
registers itself there), the EEF action / state mapping, the key names and :func:`layout_indices`.

``mode`` is the LeRobot steps' name for a command kind, kept because it is saved with a pipeline's
configuration; the canonical name of the concept is the *command kind*. The modes and their kinds:
``"absolute"`` -> ``xyz_rotvec`` (``"pose"`` and ``"xyz_rotvec"`` are accepted as aliases),
``"delta_eef"`` -> ``delta_eef`` carried as ``[x, y, z, rx, ry, rz]``, ``"twist_eef"``, ``"twist_world"``,
``"delta_lerobot"`` (LeRobot's ``EEReferenceAndDelta`` convention, :class:`DeltaLeRobot`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import commands as _commands
from skilladapt.geometry import se3
from skilladapt.geometry.commands import CommandSpec, CorrectionSource, command_kind, register
from skilladapt.geometry.correction import adapt_pose, virtual_eef

# LeRobot's absolute end-effector pose keys (position + rotation vector), as written by its
# ``ForwardKinematicsJointsToEE*`` and ``EEReferenceAndDelta`` steps: defined once, by the safety step's check
from skilladapt.safety.actions import EE_POSE_KEYS as EE_POSE_KEYS
from skilladapt.safety.validation import check_confidence

# the safety package's one finiteness check (NaN / ±inf in numpy, numbers or torch tensors)
from skilladapt.safety.validation import check_finite as check_finite
from skilladapt.types import F64

__all__ = [
    "ACTION_MODES",
    "EE_POSE_KEYS",
    "EE_TARGET_KEYS",
    "MODE_KINDS",
    "DeltaLeRobot",
    "check_finite",
    "check_mode",
    "layout_indices",
    "map_eef_actions",
    "map_eef_state",
    "resolve_correction",
]

#: The delta keys ``EEReferenceAndDelta`` consumes.
EE_TARGET_KEYS: tuple[str, ...] = ("target_x", "target_y", "target_z", "target_wx", "target_wy", "target_wz")
#: The action kinds the steps understand (the package docstring describes them).
ACTION_MODES: tuple[str, ...] = ("absolute", "delta_eef", "delta_lerobot", "twist_eef", "twist_world")
#: Each mode's command kind in :mod:`skilladapt.geometry.commands` (6-vector actions; a 4x4 kind is
#: carried as ``[x, y, z, rx, ry, rz]``, :meth:`~skilladapt.geometry.commands.CommandSpec.rewrite_xyz_rotvec`).
MODE_KINDS: dict[str, str] = {
    "absolute": "xyz_rotvec",
    "delta_eef": "delta_eef",
    "delta_lerobot": "delta_lerobot",
    "twist_eef": "twist_eef",
    "twist_world": "twist_world",
}
#: Names of :data:`skilladapt.geometry.commands.COMMAND_KINDS` accepted as aliases of a mode.
_MODE_ALIASES = {"pose": "absolute", "xyz_rotvec": "absolute"}


class DeltaLeRobot(CommandSpec):
    """LeRobot's EE delta (``EEReferenceAndDelta``, ``lerobot.robots.so_follower.robot_kinematic_processor``):
    ``[x, y, z]`` (times the step sizes) a translation **in the base frame** added to the reference
    position, ``[wx, wy, wz]`` a rotation vector applied **in the EEF frame** (``R = R_ref · exp(w)``);
    every command of a chunk is relative to the same reference (latched, not chained).

    The rewrite: the command meant "move the *virtual* EEF from its reference like this"; it becomes the
    real-EEF target ``V_target · C``, re-expressed as a delta of the same convention from the real
    reference ``T_ref`` (so ``EEReferenceAndDelta`` after it outputs exactly ``V_target · C``).
    ``step_scale``: the ``x, y, z`` step sizes as an array (default ones)."""

    def rewrite(self, command: F64, C: F64, T_ref: F64 | None = None, **options: Any) -> F64:
        if T_ref is None:
            raise InvalidInputError("a delta_lerobot command needs the measured real EEF pose T_world_eef")
        s = options.get("step_scale")
        s = np.ones(3) if s is None else s
        V_target = self.to_pose(command, virtual_eef(T_ref, C), step_scale=s)
        return self.from_pose(adapt_pose(V_target, C), T_ref, step_scale=s)

    def to_pose(
        self, command: F64, T_ref: F64 | None = None, dt: float | None = None, *, step_scale: F64 | None = None
    ) -> F64:
        if T_ref is None:
            raise InvalidInputError("a delta_lerobot command needs T_ref, the reference pose")
        s = np.ones(3) if step_scale is None else step_scale
        R_target = se3.rotation(T_ref) @ se3.so3_exp(command[..., 3:])
        return se3.make(R_target, se3.translation(T_ref) + command[..., :3] * s)

    def from_pose(
        self, T_targets: F64, T_ref: F64 | None = None, dt: float | None = None, *, step_scale: F64 | None = None
    ) -> F64:
        if T_ref is None:
            raise InvalidInputError("a delta_lerobot command needs T_ref, the reference pose")
        s = np.ones(3) if step_scale is None else step_scale
        dR = np.swapaxes(se3.rotation(T_ref), -1, -2) @ se3.rotation(T_targets)
        dp = se3.translation(T_targets) - se3.translation(T_ref)
        rv = se3.so3_log(dR)
        batch = np.broadcast_shapes(dp.shape[:-1], rv.shape[:-1])  # one reference against a batch of actions
        return np.concatenate([np.broadcast_to(dp / s, (*batch, 3)), np.broadcast_to(rv, (*batch, 3))], axis=-1)


register(
    DeltaLeRobot(
        "delta_lerobot", (6,), "world",
        "LeRobot EE delta: base-frame translation (times the step sizes), EEF-frame rotation vector, from a "
        "latched reference",
        relative=True, needs_reference=True,
    ),
    replace=True,
)  # fmt: skip


def check_mode(mode: str) -> str:
    """A mode name (or an alias) as one of :data:`ACTION_MODES`, else :class:`InvalidInputError`."""
    mode = _MODE_ALIASES.get(mode, mode)
    if mode not in ACTION_MODES:
        raise InvalidInputError(f"unknown action mode {mode!r}; expected one of {list(ACTION_MODES)}")
    return mode


def _check_correction(c: Any) -> F64 | None:
    """A Correction's own check (confidence, age, range), or at least its confidence."""
    check = getattr(c, "check", None)
    if callable(check):
        check()
    else:
        check_confidence(getattr(c, "confidence", None), what="correction")
    return None  # then its C_eef, validated as a rigid 4x4


#: Current ``C_eef`` (validated 4x4 float64) from a fixed array (numpy or torch) or a zero-argument
#: callable returning it or an adapter ``Correction``: the package's one resolver,
#: :func:`skilladapt.geometry.commands.resolve_correction`, with a Correction's own check (or, for an
#: object without one, its confidence). Raises :class:`~skilladapt.errors.NoSkillGraspError` if there is
#: none yet and :class:`~skilladapt.errors.InvalidTransformError` / :class:`~skilladapt.errors.ShapeError`
#: if it is not a rigid 4x4 transform.
resolve_correction: Callable[[CorrectionSource], F64] = functools.partial(
    _commands.resolve_correction, check=_check_correction
)


def step_scale(ee_step_sizes: Mapping[str, float] | None) -> F64:
    """``EEReferenceAndDelta``'s ``end_effector_step_sizes`` as an array ``[x, y, z]`` (default ones)."""
    if ee_step_sizes is None:
        return np.ones(3)
    try:
        s = np.array([float(ee_step_sizes[a]) for a in ("x", "y", "z")])
    except (KeyError, TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"ee_step_sizes must map 'x', 'y', 'z' to numbers (EEReferenceAndDelta's end_effector_step_sizes); "
            f"got {ee_step_sizes!r}"
        ) from exc
    if not (np.isfinite(s).all() and (s != 0).all()):
        raise InvalidInputError(f"ee_step_sizes must be finite and non-zero; got {ee_step_sizes!r}")
    return s


def _broadcast_reference(T_ref: F64, batch_shape: tuple[int, ...]) -> F64:
    """Reshape a reference pose ``(4, 4)`` or ``(*lead, 4, 4)`` to broadcast against ``batch_shape``
    when ``lead`` is a prefix of it (e.g. one pose per batch element for a ``(B, n)`` action chunk)."""
    lead = T_ref.shape[:-2]
    if lead == () or lead == batch_shape:
        return T_ref
    if batch_shape[: len(lead)] == lead:
        return T_ref.reshape(*lead, *([1] * (len(batch_shape) - len(lead))), 4, 4)
    raise InvalidInputError(
        f"the reference EEF pose has batch shape {lead}, which does not match the actions' batch shape "
        f"{batch_shape}; expected one pose, or one per leading action dimension"
    )


def map_eef_actions(
    values: ArrayLike,
    C_eef: ArrayLike,
    mode: str = "absolute",
    T_world_eef: ArrayLike | None = None,
    ee_step_sizes: Mapping[str, float] | None = None,
) -> F64:
    """Map EEF actions ``(..., 6)`` commanded for the skill grasp to the real EEF (float64), by the
    mode's command kind (:data:`MODE_KINDS`).

    ``T_world_eef`` is the *measured real* EEF pose — for ``"delta_lerobot"`` the reference pose the
    delta is taken from — required by the modes that depend on it (``"delta_lerobot"``,
    ``"twist_world"``), ignored by the others.
    """
    mode = check_mode(mode)
    kind = command_kind(MODE_KINDS[mode])
    v = se3.check_vector(values, 6, "EEF action", batch=True)
    C = se3.check_rigid(C_eef, "C_eef (corrective transform)")
    if not kind.needs_reference:
        return kind.rewrite_xyz_rotvec(v, C)
    if T_world_eef is None:
        raise InvalidInputError(
            f"action mode {mode!r} needs the measured real EEF pose T_world_eef (pass eef_pose=..., or put "
            f"the pose under {list(EE_POSE_KEYS)} in the observation)"
        )
    T = _broadcast_reference(se3.check_rigid(T_world_eef, "T_world_eef (measured EEF pose)", batch=True), v.shape[:-1])
    if mode == "delta_lerobot":
        return kind.rewrite(v, C, T, step_scale=step_scale(ee_step_sizes))
    return kind.rewrite(v, C, T)


def map_eef_state(values: ArrayLike, C_eef: ArrayLike) -> F64:
    """Measured EEF poses ``(..., 6)`` ``[x, y, z, wx, wy, wz]`` -> the virtual EEF ``T · C⁻¹`` (float64)."""
    v = se3.check_vector(values, 6, "EEF state", batch=True)
    C = se3.check_rigid(C_eef, "C_eef (corrective transform)")
    return se3.to_xyz_rotvec(virtual_eef(se3.from_xyz_rotvec(v), C))


def layout_indices(names: Sequence[str], keys: Sequence[str] = EE_POSE_KEYS) -> list[int]:
    """Positions of ``keys`` (six names, translation then rotation vector) in a feature's ``names``
    list, e.g. a LeRobot dataset's ``features["action"]["names"]``."""
    names = list(names)
    missing = [k for k in keys if k not in names]
    if missing:
        raise InvalidInputError(f"EEF layout: names {names} lack {missing}; expected all of {list(keys)}")
    return [names.index(k) for k in keys]


def check_indices(indices: Sequence[int] | None, what: str) -> list[int] | None:
    """Six distinct integer positions of ``x, y, z, wx, wy, wz`` (``None`` passes)."""
    if indices is None:
        return None
    try:
        idx = [int(i) for i in indices]
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{what} must be six integers; got {indices!r}") from exc
    if len(idx) != 6 or len(set(idx)) != 6:
        raise InvalidInputError(
            f"{what} must be six distinct integers (positions of x, y, z, wx, wy, wz); got {indices!r}"
        )
    return idx

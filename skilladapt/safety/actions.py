"""The motion-safety check of one dict action (LeRobot ``RobotAction`` style), numpy only.

:class:`ActionGuard` is the pure part of :class:`skilladapt.integrations.lerobot.EEFSafetyStep`:
six keys name an absolute EEF target ``[x, y, z, wx, wy, wz]`` (m, rotation vector rad); every other
numeric entry must be finite; the first action after :meth:`reset` arms the guard from the measured
pose; every refusal (a missing key, a non-numeric or non-finite value, a limit) is counted by the
guard and latches its halt.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from skilladapt.errors import InvalidInputError, UnsafeCommandError
from skilladapt.geometry import se3
from skilladapt.geometry.commands import command_kind
from skilladapt.safety.errors import MissingActionKeyError, NonFiniteCommandError, UnknownCommandLayoutError
from skilladapt.safety.guard import CommandGuard
from skilladapt.safety.validation import _real_array, validate_pose
from skilladapt.types import F64

EE_POSE_KEYS: tuple[str, ...] = ("ee.x", "ee.y", "ee.z", "ee.wx", "ee.wy", "ee.wz")
#: The command kind of the six entries (:mod:`skilladapt.geometry.commands`): an absolute target.
_ABSOLUTE = command_kind("xyz_rotvec")


def _finite_entry(key: str, value: Any) -> None:
    if isinstance(value, bool | str | bytes) or value is None:
        return
    try:
        arr = _real_array(value, f"action[{key!r}]")
    except UnknownCommandLayoutError:
        return  # non-numeric pass-through entries (names, flags) are not the guard's business
    if not np.isfinite(arr).all():
        raise NonFiniteCommandError(f"action[{key!r}] contains NaN or inf; expected finite values")


class ActionGuard:
    """Check-and-filter of dict actions through a :class:`CommandGuard` (see the module docstring).

    ``eef_pose(observation) -> T_world_eef`` gives the measured pose at arming, else the
    observation's ``ee.*`` keys (or the guard's robot, when it has one)."""

    def __init__(
        self,
        guard: CommandGuard,
        keys: Sequence[str] | None = None,
        eef_pose: Callable[[Any], Any] | None = None,
    ) -> None:
        if not isinstance(guard, CommandGuard):
            raise InvalidInputError(f"guard must be a skilladapt.safety.CommandGuard; got {type(guard).__name__}")
        if guard.emit is not None:
            raise InvalidInputError("the action guard returns the action; give it a CommandGuard without emit=")
        self.guard = guard
        self.keys = [str(k) for k in (keys or EE_POSE_KEYS)]
        if len(self.keys) != 6 or len(set(self.keys)) != 6:
            raise InvalidInputError(f"keys must name six distinct entries (x, y, z, wx, wy, wz); got {self.keys}")
        if eef_pose is not None and not callable(eef_pose):
            raise InvalidInputError(f"eef_pose must be a callable observation -> T_world_eef; got {eef_pose!r}")
        self.eef_pose = eef_pose
        self._armed = False

    def _measured(self, observation: Any) -> F64:
        if self.eef_pose is not None:
            return validate_pose(self.eef_pose(observation), "eef_pose() (measured EEF pose)")
        if isinstance(observation, Mapping) and all(k in observation for k in EE_POSE_KEYS):
            vec = _real_array([observation[k] for k in EE_POSE_KEYS], "observation EEF pose")
            if vec.shape != (6,) or not np.isfinite(vec).all():
                raise NonFiniteCommandError(f"observation EEF pose {list(EE_POSE_KEYS)} is not six finite numbers")
            return validate_pose(se3.from_xyz_rotvec(vec), "observation EEF pose")
        raise MissingActionKeyError(
            "the safety step starts from the measured EEF pose: pass eef_pose=<callable observation -> "
            f"T_world_eef>, or provide {list(EE_POSE_KEYS)} in the transition's observation"
        )

    def action(self, action: Any, observation: Any = None) -> dict[str, Any]:
        """The action with its six EEF entries replaced by the guard's output (floats), or a typed refusal."""
        g = self.guard
        try:
            if not isinstance(action, Mapping):
                raise MissingActionKeyError(f"an action must be a mapping; got {type(action).__name__}")
            missing = [k for k in self.keys if k not in action]
            if missing:
                raise MissingActionKeyError(
                    f"action has no {missing} entries; expected absolute EEF targets {self.keys}"
                )
            for k, val in action.items():
                if k not in self.keys:
                    _finite_entry(str(k), val)
            if not self._armed:  # first action after reset(): arm from the measured pose
                if g.robot is not None:
                    g.reset()
                else:
                    g.start(self._measured(observation))
                self._armed = True
        except UnsafeCommandError as exc:
            raise g.refuse(exc) from None
        target = g.validate_incoming([_scalar(action[k]) for k in self.keys], _ABSOLUTE.name)
        result = g.filter(_ABSOLUTE.to_pose(target))
        out = dict(action)
        for k, v in zip(self.keys, _ABSOLUTE.from_pose(np.asarray(result.T_out)), strict=True):
            out[k] = float(v)
        return out

    def reset(self) -> None:
        """The next action re-arms the guard from the measured pose."""
        self._armed = False


def _scalar(value: Any) -> Any:
    """A 0-d or 1-element value as itself (a torch scalar detached); anything else as given, for the
    guard's validation to refuse with a typed error."""
    from skilladapt.geometry.commands import untorch as _untorch

    v = _untorch(value)
    if isinstance(v, np.ndarray) and v.size == 1:
        return v.reshape(())
    return v

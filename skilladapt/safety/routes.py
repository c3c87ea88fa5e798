"""Safe by default: every route (adapter, replays, policies, LeRobot steps) builds a guard unless the
caller passes ``guard=None`` explicitly, and is then warned once."""

from __future__ import annotations

import warnings
from typing import Any

from skilladapt.errors import InvalidInputError
from skilladapt.safety.guard import CommandGuard


class _DefaultGuard:
    """Sentinel: "build the route's default guard" (the default of every route's ``guard=``)."""

    def __repr__(self) -> str:
        return "DEFAULT_GUARD"


DEFAULT_GUARD: Any = _DefaultGuard()


class GuardDisabledWarning(UserWarning):
    """A route runs without a CommandGuard because the caller passed ``guard=None``."""


_WARNED: set[str] = set()


def resolve_guard(guard: Any, *, route: str, robot: Any = None, **kw: Any) -> CommandGuard | None:
    """The guard a route uses: :data:`DEFAULT_GUARD` -> a new :class:`CommandGuard` (``robot=`` and
    ``kw``); ``None`` -> no guard, with one :class:`GuardDisabledWarning` per route and process; a
    :class:`CommandGuard` -> itself; anything else -> :class:`InvalidInputError`."""
    if guard is DEFAULT_GUARD:
        return CommandGuard(robot=robot, name=route, **kw)
    if guard is None:
        if route not in _WARNED:
            _WARNED.add(route)
            warnings.warn(
                f"{route}: guard=None disables the motion-safety guard (no validation, speed, acceleration, jerk or "
                "workspace limits on the commands sent); leave guard at its default to keep it",
                GuardDisabledWarning,
                stacklevel=3,
            )
        return None
    if not isinstance(guard, CommandGuard):
        raise InvalidInputError(f"guard must be a skilladapt.safety.CommandGuard or None; got {type(guard).__name__}")
    return guard

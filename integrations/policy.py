"""Decorators for policies whose observations and actions are dictionaries.

:meth:`skilladapt.adaptation.adapter.GraspAdapter.wrap_policy` wraps ``policy(T_world_eef, ...)``. Most
real policies instead take an observation dict and return an action dict or array; this module
maps the EEF pose inside the observation to the virtual EEF and the EEF part of the action back::

    @grasp_adapted(adapter, "pour", pose_key="eef_pose", action_key="eef_target", command="pose")
    def policy(obs):
        return {"eef_target": ..., "gripper": 0.0}

Keys that are not named are passed through untouched.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from skilladapt.adaptation.adapter import AdaptedPolicy, GraspAdapter
from skilladapt.errors import InvalidInputError, SkillAdaptError, UnsafeCommandError
from skilladapt.geometry import se3
from skilladapt.geometry.commands import COMMAND_KINDS, CommandKind, command_kind
from skilladapt.safety import DEFAULT_GUARD, MissingActionKeyError

Policy = Callable[[Mapping[str, Any]], Any]


#: ``pose_layout`` names: the observation's pose as a command kind of :mod:`skilladapt.geometry.commands`
#: (``"matrix"`` is this decorator's older name for ``"pose"``).
_POSE_KINDS = {"matrix": "pose", "pose": "pose", "xyz_rotvec": "xyz_rotvec"}


def _pose_from_obs(value: Any, layout: str, key: str) -> np.ndarray:
    kind = command_kind(_POSE_KINDS[layout])
    if kind.shape == (4, 4):
        return se3.check_rigid(value, f"observation[{key!r}]")
    return kind.to_pose(se3.check_vector(value, 6, f"observation[{key!r}]"))


def _pose_to_obs(T: np.ndarray, layout: str) -> np.ndarray:
    return command_kind(_POSE_KINDS[layout]).from_pose(T)


def grasp_adapted(
    adapter: GraspAdapter,
    skill: str,
    *,
    pose_key: str = "T_world_eef",
    pose_layout: str = "matrix",
    action_key: str | None = None,
    command: CommandKind = "pose",
    guard: Any = DEFAULT_GUARD,
) -> Callable[[Policy], Policy]:
    """Decorator: adapt a dict-observation policy to the grasp held now.

    ``pose_key``: where the measured EEF pose is in the observation; ``pose_layout``: its command
    kind, ``"matrix"`` (4x4, the kind ``"pose"``) or ``"xyz_rotvec"`` (6-vector). ``action_key``: the EEF
    command inside an action dict (``None``: the policy returns the command itself). ``command``: the
    command's kind (:mod:`skilladapt.geometry.commands`, :data:`~skilladapt.geometry.commands.COMMAND_KINDS`);
    chunks with a leading dimension are mapped whole.
    ``guard``: as :class:`skilladapt.adaptation.adapter.AdaptedPolicy` (a guard by default; ``None`` disables it, with
    a warning). A missing observation or action key is a refusal: it raises and latches the guard.
    """
    if pose_layout not in _POSE_KINDS:
        raise InvalidInputError(f"pose_layout must be 'matrix' or 'xyz_rotvec'; got {pose_layout!r}")
    command_kind(command, allowed=COMMAND_KINDS)  # an unknown kind is refused here

    def deco(policy: Policy) -> Policy:
        rest: dict[str, Any] = {}  # the non-EEF part of the last action, passed through

        def on_virtual(T_virtual: np.ndarray, obs: Mapping[str, Any], *args: Any, **kwargs: Any) -> Any:
            seen = dict(obs)
            seen[pose_key] = _pose_to_obs(T_virtual, pose_layout)
            action = policy(seen, *args, **kwargs)
            rest.clear()
            if action_key is None:
                return action
            if not isinstance(action, Mapping) or action_key not in action:
                raise MissingActionKeyError(
                    f"policy action must be a mapping with key {action_key!r}; got {type(action).__name__}"
                )
            rest.update(action)
            return action[action_key]

        adapted = AdaptedPolicy(on_virtual, adapter, skill, command=command, guard=guard)

        @functools.wraps(policy)
        def wrapped(obs: Mapping[str, Any], *args: Any, **kwargs: Any) -> Any:
            g = adapted._the_guard()
            if not isinstance(obs, Mapping) or pose_key not in obs:
                exc = MissingActionKeyError(
                    f"observation has no {pose_key!r} entry "
                    f"(keys: {sorted(obs) if isinstance(obs, Mapping) else obs!r}); expected the measured EEF pose"
                )
                raise exc if g is None else g.refuse(exc)
            try:
                T = _pose_from_obs(obs[pose_key], pose_layout, pose_key)
            except InvalidInputError as exc:
                raise exc if g is None else g.refuse(MissingActionKeyError(str(exc))) from None
            except SkillAdaptError as exc:
                if g is None:
                    raise
                raise g.refuse(UnsafeCommandError(f"observation[{pose_key!r}]: {exc}")) from None
            cmd = adapted(T, obs, *args, **kwargs)
            if action_key is None:
                return cmd
            return {**rest, action_key: cmd}

        def reset() -> None:
            adapted.reset()
            inner = getattr(policy, "reset", None)
            if callable(inner):
                inner()

        wrapped.reset = reset  # type: ignore[attr-defined]
        return wrapped

    return deco

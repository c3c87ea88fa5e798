"""AdaptedPolicy: a closed-loop policy whose EEF commands are rewritten for the grasp held now, and
checked by the motion-safety guard on every call
(see :meth:`skilladapt.adaptation.adapter.GraspAdapter.wrap_policy`)."""

from __future__ import annotations

import functools
import inspect
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from skilladapt.errors import InvalidInputError, SkillAdaptError
from skilladapt.geometry import se3
from skilladapt.geometry.commands import COMMAND_KINDS as COMMAND_KINDS  # re-exported (adapter.py, callers)
from skilladapt.geometry.commands import CommandKind as CommandKind
from skilladapt.geometry.commands import command_kind
from skilladapt.geometry.correction import virtual_eef
from skilladapt.safety import DEFAULT_GUARD, PolicyFailedError, UnsafeCommandError, command_to_pose, resolve_guard
from skilladapt.types import F64

if TYPE_CHECKING:
    from collections.abc import Callable

    from skilladapt.adaptation.adapter import GraspAdapter


class AdaptedPolicy:
    """A closed-loop policy whose EEF commands are rewritten on the fly (see :meth:`GraspAdapter.wrap_policy`).

    Calls ``policy(virtual_T_world_eef, *args, **kwargs)``; attributes (``config`` …) are forwarded
    to the wrapped policy and :meth:`reset` resets both the policy and the guard.

    ``guard`` (default :data:`skilladapt.safety.DEFAULT_GUARD`: a :class:`skilladapt.safety.CommandGuard`
    built for the adapter's aligning robot, with its cycle time, clock and measured pose; ``None``
    disables it, with a warning): every call is checked end to end before anything is returned: the
    measured pose and the policy's raw command are validated at the boundary, the correction must be
    fresh (robot time), for this skill's object and for the grasp the stream started with (a regrasp
    needs :meth:`reset`), with a finite confidence at least the adapter's ``min_confidence``, and inside
    the aligner's trained range (``aligner.correction_bounds``); the rewritten command — any command kind
    (:mod:`skilladapt.geometry.commands`), one or a chunk — passes the guard's limits as absolute targets
    and comes back as a command of the policy's kind. Any refusal — a policy that raises included — raises a
    :class:`skilladapt.errors.UnsafeCommandError` and latches the guard: nothing is returned.
    """

    def __init__(
        self,
        policy: Callable[..., Any],
        adapter: GraspAdapter,
        skill: str,
        *,
        command: CommandKind = "pose",
        guard: Any = DEFAULT_GUARD,
    ) -> None:
        command_kind(command, allowed=COMMAND_KINDS)  # an unknown kind is refused here
        if not callable(policy):
            raise InvalidInputError(f"policy must be callable; got {type(policy).__name__}")
        self.policy = policy
        self.adapter = adapter
        self.skill = skill
        self.command = command
        self._guard_arg = guard
        self.guard = None if guard is DEFAULT_GUARD else resolve_guard(guard, route="AdaptedPolicy")
        self._grasp_id: int | None = None  # the deployment grasp the guarded stream started with
        if inspect.isfunction(policy) or inspect.ismethod(policy):
            # name and docstring of a plain function; never copy an object's __dict__
            functools.update_wrapper(self, policy, updated=())

    def __getattr__(self, name: str) -> Any:
        # only reached for attributes not found on the wrapper: forward config, select_action, …
        if name in {"policy", "__wrapped__", "_guard_arg", "guard"}:
            raise AttributeError(name)
        return getattr(self.policy, name)

    def _the_guard(self) -> Any:
        """The default guard is built at the first call, for the robot the adapter aligned with."""
        if self.guard is None and self._guard_arg is DEFAULT_GUARD:
            self.guard = resolve_guard(DEFAULT_GUARD, route="AdaptedPolicy", robot=self.adapter.robot)
        return self.guard

    def reset(self) -> None:
        """Reset the wrapped policy (if it has ``reset``) and re-arm the guard at the next call."""
        self._grasp_id = None
        inner = getattr(self.policy, "reset", None)
        if callable(inner):
            inner()

    def __call__(self, T_world_eef: ArrayLike, *args: Any, **kwargs: Any) -> Any:
        guard = self._the_guard()
        if guard is None:
            T = se3.check_rigid(T_world_eef, "T_world_eef (measured EEF pose)")
            C = self.adapter.correction(self.skill).C_eef
            return self.map_command(self.policy(virtual_eef(T, C), *args, **kwargs), T, C)
        try:
            corr = self.adapter.correction(self.skill)
        except UnsafeCommandError as exc:
            raise guard.refuse(exc) from None
        if self._grasp_id is None:  # (re)start the stream from the measured pose
            if guard.robot is not None:
                guard.reset()
            else:
                guard.start(T_world_eef)
            self._grasp_id = corr.grasp_id
        T = guard.validate_incoming(T_world_eef, "pose")
        C = guard.accept_correction(
            corr.stamp(),
            expected_object=corr.object,
            expected_grasp_id=str(self._grasp_id),
            now=self.adapter.clock(),
            max_age_s=min(corr.max_age_s, guard.limits.max_correction_age_s),
            bounds=corr.bounds,
            min_confidence=corr.min_confidence,
        )
        try:
            out = self.policy(virtual_eef(T, C), *args, **kwargs)
        except Exception as exc:
            raise guard.refuse(
                PolicyFailedError(f"the policy raised {type(exc).__name__}: {exc}; nothing was sent")
            ) from exc
        raw = guard.validate_incoming(out, self.command)
        try:
            mapped = self.map_command(raw, T, C)
            targets = command_to_pose(mapped, self.command, T, float(guard.limits.control_dt))
        except UnsafeCommandError as exc:
            raise guard.refuse(exc) from None
        except SkillAdaptError as exc:
            raise guard.refuse(UnsafeCommandError(f"rewritten command refused: {exc}")) from exc
        return self._guarded(targets, T)

    @property
    def _kind(self) -> Any:
        return command_kind(self.command, allowed=COMMAND_KINDS)

    def map_command(self, command: Any, T_world_eef: F64, C: F64) -> F64:
        """Map one command or a chunk ``(K, …)`` from the virtual EEF to the real EEF
        (:meth:`skilladapt.geometry.commands.CommandSpec.rewrite`)."""
        kind = self._kind
        return kind.rewrite(kind.check(command, f"policy command ({kind.name})"), C, T_world_eef)

    def _guarded(self, targets: F64, T_world_eef: F64) -> F64:
        """Pass absolute targets through the guard; return them in the policy's command kind (relative
        commands re-expressed from the targets the guard let through,
        :meth:`~skilladapt.geometry.commands.CommandSpec.from_pose`)."""
        guard: Any = self.guard
        chunk = targets.ndim == 3
        results = guard.filter_chunk(targets if chunk else targets[None])
        T_out = np.stack([np.asarray(r.T_out) for r in results])
        out = self._kind.from_pose(T_out, T_world_eef, float(guard.limits.control_dt))
        return out if chunk else out[0]

"""The LeRobot-bound processor steps (see :mod:`skilladapt.integrations.lerobot`): the observation
step that shows a policy the virtual EEF, the action steps that map its EEF actions back through
``C`` (by :mod:`.mapping`, the pure numpy part) and the motion-safety step. Imports lerobot and torch."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from skilladapt.errors import InvalidInputError, InvalidTransformError, ShapeError
from skilladapt.geometry import se3
from skilladapt.geometry.commands import CorrectionSource, command_kind
from skilladapt.integrations.lerobot._lerobot import (
    ObservationProcessorStep,
    PipelineFeatureType,
    PolicyActionProcessorStep,
    PolicyFeature,
    ProcessorStepRegistry,
    RobotAction,
    RobotActionProcessorStep,
    RobotObservation,
    TransitionKey,
    torch,
)
from skilladapt.integrations.lerobot.mapping import (
    EE_POSE_KEYS,
    EE_TARGET_KEYS,
    MODE_KINDS,
    check_finite,
    check_indices,
    check_mode,
    map_eef_actions,
    map_eef_state,
    resolve_correction,
    step_scale,
)
from skilladapt.types import F64

__all__ = [
    "EEFActionCorrectionStep",
    "EEFPolicyActionCorrectionStep",
    "EEFSafetyStep",
    "VirtualEEFObservationStep",
]

#: ``eef_pose(observation) -> T_world_eef`` of the *real, measured* EEF; ``observation`` is the
#: transition's observation (may be ``None``).
EEFPoseSource = Callable[[Any], ArrayLike]


# --------------------------------------------------------------------------------------------
# helpers for dict / tensor values
# --------------------------------------------------------------------------------------------


def _to_f64(x: Any, what: str) -> F64:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().to(torch.float64).numpy()
    try:
        return np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{what} must be numeric; got {type(x).__name__}") from exc


def _like(template: Any, values: F64) -> Any:
    """``values`` in the type, dtype and device of ``template`` (float, numpy or torch)."""
    if isinstance(template, torch.Tensor):
        t_dtype = template.dtype if template.is_floating_point() else torch.float64
        return torch.as_tensor(values, dtype=t_dtype, device=template.device)
    if isinstance(template, np.ndarray | np.generic):
        n_dtype: Any = template.dtype if np.issubdtype(template.dtype, np.floating) else np.dtype(np.float64)
        return np.asarray(values, dtype=n_dtype) if isinstance(template, np.ndarray) else n_dtype.type(values)
    return float(values)




def _read_keys(d: Mapping[str, Any], keys: Sequence[str], what: str) -> F64:
    missing = [k for k in keys if k not in d]
    if missing:
        raise InvalidInputError(f"{what} lacks the keys {missing}; expected {list(keys)} (got keys {sorted(d)})")
    cols = [_to_f64(d[k], f"{what}[{k!r}]") for k in keys]
    try:
        return np.stack(np.broadcast_arrays(*cols), axis=-1)
    except ValueError as exc:
        raise InvalidInputError(f"{what}: the values of {list(keys)} have mismatched shapes") from exc


def _write_keys(d: dict[str, Any], keys: Sequence[str], values: F64) -> None:
    for i, k in enumerate(keys):
        d[k] = _like(d[k], values[..., i])




def _read_indices(x: Any, indices: list[int], what: str) -> F64:
    arr = _to_f64(x, what)
    if arr.ndim < 1:
        raise ShapeError(f"{what} must have a feature dimension; got a scalar")
    width = arr.shape[-1]
    if max(indices) >= width or min(indices) < -width:
        raise InvalidInputError(
            f"{what} has {width} entries along its last dimension but the EEF layout uses indices {indices}"
        )
    return arr[..., indices]


def _write_indices(x: Any, indices: list[int], values: F64) -> Any:
    if isinstance(x, torch.Tensor):
        out = x.clone()
        out[..., indices] = torch.as_tensor(values, dtype=out.dtype, device=out.device)
        return out
    out_np = np.array(x, copy=True)
    out_np[..., indices] = values
    return out_np


def _copy_correction(source: CorrectionSource) -> CorrectionSource:
    if isinstance(source, Mapping) and "type" in source:  # a saved source's configuration
        from skilladapt.adaptation.saved_correction import correction_source_from_config

        return correction_source_from_config(source)
    if source is None or callable(source):
        return source
    if isinstance(source, torch.Tensor):
        return source.detach().cpu().double().numpy().copy()
    return np.array(source, dtype=np.float64, copy=True)


def _correction_state(source: CorrectionSource) -> dict[str, torch.Tensor]:
    if source is None or callable(source):
        return {}
    return {"C_eef": torch.as_tensor(np.asarray(_copy_correction(source)), dtype=torch.float64)}


def _register(name: str) -> Callable[[type], type]:
    """``ProcessorStepRegistry.register`` that tolerates re-importing this module (reload)."""

    def deco(cls: type) -> type:
        try:
            existing = ProcessorStepRegistry.get(name)
        except KeyError:
            existing = None
        if existing is not None and f"{existing.__module__}.{existing.__qualname__}" == (
            f"{cls.__module__}.{cls.__qualname__}"
        ):
            ProcessorStepRegistry.unregister(name)
        return ProcessorStepRegistry.register(name)(cls)

    return deco


class _CorrectionMixin:
    """Shared handling of the correction source, its serialisation and the reference pose."""

    correction: CorrectionSource

    def set_correction(self, correction: CorrectionSource) -> None:
        """Replace the correction source (a 4x4 ``C_eef``, a zero-argument callable, a
        :class:`~skilladapt.adaptation.saved_correction.SavedCorrection` or its configuration, or ``None``)."""
        self.correction = _copy_correction(correction)

    def _source_config(self) -> dict[str, Any]:
        """``{"correction": <its configuration>}`` for a source that can be restored (a
        :class:`~skilladapt.adaptation.saved_correction.SavedCorrection`); a fixed ``C`` is saved as state,
        any other callable not at all."""
        to_config = getattr(self.correction, "to_config", None)
        return {"correction": to_config()} if callable(to_config) else {}

    def current_correction(self) -> F64:
        return resolve_correction(self.correction)

    def state_dict(self) -> dict[str, torch.Tensor]:
        return _correction_state(self.correction)

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        # A correction given to the constructor (e.g. through from_pretrained overrides) wins over the saved one.
        if "C_eef" in state and self.correction is None:
            self.correction = se3.check_rigid(_to_f64(state["C_eef"], "saved C_eef"), "saved C_eef")

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        return features  # same keys, shapes and types




# --------------------------------------------------------------------------------------------
# processor steps
# --------------------------------------------------------------------------------------------


@_register("skilladapt_virtual_eef_observation")
@dataclass
class VirtualEEFObservationStep(_CorrectionMixin, ObservationProcessorStep):
    """Replace the measured EEF pose in an observation by the virtual EEF ``T_world_eef · C⁻¹``.

    Either a state vector — ``observation[state_key][..., state_indices]`` (six positions of
    ``x, y, z, wx, wy, wz``; any leading batch dimensions; torch or numpy, dtype kept) — or, when
    ``state_indices`` is ``None``, scalar entries ``observation[k] for k in keys`` (LeRobot robot
    observations, default ``ee.x … ee.wz``). Put it before the ``NormalizerProcessorStep``.

    The last measured real pose (``(..., 4, 4)`` float64) is kept as :attr:`last_real_eef_pose` for
    action steps whose mode needs it (``twist_world``, ``delta_lerobot``).
    """

    correction: Any = field(default=None, repr=False)
    keys: list[str] = field(default_factory=lambda: list(EE_POSE_KEYS))
    state_key: str = "observation.state"
    state_indices: list[int] | None = None

    last_real_eef_pose: Any = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        self.correction = _copy_correction(self.correction)
        self.state_indices = check_indices(self.state_indices, "state_indices")
        self.keys = list(self.keys)
        if len(self.keys) != 6:
            raise InvalidInputError(f"keys must name six entries (x, y, z, wx, wy, wz); got {self.keys}")

    def observation(self, observation: RobotObservation) -> RobotObservation:
        C = self.current_correction()
        if self.state_indices is not None:
            if self.state_key not in observation:
                raise InvalidInputError(
                    f"observation lacks {self.state_key!r} (the EEF state vector); got keys {sorted(observation)}"
                )
            x = observation[self.state_key]
            check_finite(x, f"observation[{self.state_key!r}]")
            real = _read_indices(x, self.state_indices, f"observation[{self.state_key!r}]")
            observation[self.state_key] = _write_indices(x, self.state_indices, map_eef_state(real, C))
        else:
            real = _read_keys(observation, self.keys, "observation")
            if not np.isfinite(real).all():
                raise InvalidTransformError(f"observation EEF pose {list(self.keys)} contains NaN or inf")
            _write_keys(observation, self.keys, map_eef_state(real, C))
        self.last_real_eef_pose = se3.from_xyz_rotvec(real)
        return observation

    def measured_eef_pose(self, _observation: Any = None) -> F64:
        """The real EEF pose of the last observation processed (an ``eef_pose`` source for action steps)."""
        if self.last_real_eef_pose is None:
            raise InvalidInputError(
                "no observation has been processed yet, so the measured EEF pose is unknown; run the "
                "pre-processor on an observation before mapping world-frame actions"
            )
        return self.last_real_eef_pose

    def get_config(self) -> dict[str, Any]:
        return {
            "keys": list(self.keys),
            "state_key": self.state_key,
            "state_indices": self.state_indices,
            **self._source_config(),
        }

    def reset(self) -> None:
        self.last_real_eef_pose = None


@dataclass
class _ActionMappingBase(_CorrectionMixin):
    correction: Any = field(default=None, repr=False)
    mode: str = "absolute"
    ee_step_sizes: dict[str, float] | None = None
    eef_pose: Any = field(default=None, repr=False)  # EEFPoseSource | None; not serialised
    use_latched_reference: bool = True  # delta_lerobot only, as EEReferenceAndDelta
    enabled_key: str = "enabled"  # delta_lerobot only

    _prev_enabled: bool = field(default=False, init=False, repr=False)
    _latched_reference: Any = field(default=None, init=False, repr=False)

    def _post_init_common(self) -> None:
        self.correction = _copy_correction(self.correction)
        self.mode = check_mode(self.mode)
        step_scale(self.ee_step_sizes)
        if self.ee_step_sizes is not None:
            self.ee_step_sizes = {a: float(self.ee_step_sizes[a]) for a in ("x", "y", "z")}
        if self.eef_pose is not None and not callable(self.eef_pose):
            raise InvalidInputError(
                f"eef_pose must be a callable observation -> T_world_eef (4x4); got {type(self.eef_pose).__name__}"
            )

    def _reference(self, observation: Any, enabled: bool = True) -> F64 | None:
        if not command_kind(MODE_KINDS[self.mode]).needs_reference:
            return None
        if self.eef_pose is not None:
            T = self.eef_pose(observation)
            T = se3.check_rigid(_to_f64(T, "eef_pose()"), "eef_pose() (measured EEF pose)", batch=True)
        elif isinstance(observation, Mapping) and all(k in observation for k in EE_POSE_KEYS):
            T = se3.from_xyz_rotvec(_read_keys(observation, EE_POSE_KEYS, "observation"))
            se3.check_rigid(T, "observation EEF pose", batch=True)
        else:
            raise InvalidInputError(
                f"action mode {self.mode!r} needs the measured real EEF pose: pass eef_pose=<callable "
                f"observation -> T_world_eef>, or provide {list(EE_POSE_KEYS)} in the transition's observation"
            )
        if self.mode == "delta_lerobot" and self.use_latched_reference:
            # Mirror EEReferenceAndDelta: the reference is latched on the rising edge of `enabled`.
            if enabled and (not self._prev_enabled or self._latched_reference is None):
                self._latched_reference = T.copy()
            if enabled:
                T = self._latched_reference
        return T

    def _map(self, values: F64, C: F64, T_ref: F64 | None) -> F64:
        return map_eef_actions(values, C, self.mode, T_ref, self.ee_step_sizes)

    def _config_common(self) -> dict[str, Any]:
        return {
            "mode": self.mode,
            "ee_step_sizes": None if self.ee_step_sizes is None else dict(self.ee_step_sizes),
            "use_latched_reference": self.use_latched_reference,
            "enabled_key": self.enabled_key,
            **self._source_config(),
        }

    def reset(self) -> None:
        self._prev_enabled = False
        self._latched_reference = None


@_register("skilladapt_eef_action_correction")
@dataclass
class EEFActionCorrectionStep(_ActionMappingBase, RobotActionProcessorStep):
    """Map the EEF entries of a LeRobot ``RobotAction`` dict through ``C`` (see the module docstring).

    ``keys`` names the six entries (default: ``ee.x … ee.wz``; ``target_x … target_wz`` for
    ``"delta_lerobot"``, to be placed before ``EEReferenceAndDelta`` with the same
    ``ee_step_sizes``/``use_latched_reference``). Other entries (gripper, ``enabled``) pass through.
    Every numeric value must be finite. For ``"delta_lerobot"`` / ``"twist_world"`` the real EEF pose
    comes from ``eef_pose(observation)`` or from ``ee.*`` keys of the transition's observation.
    """

    keys: Any = None  # list[str] | None; None -> the mode's default

    def __post_init__(self) -> None:
        self._post_init_common()
        if self.keys is None:
            self.keys = list(EE_TARGET_KEYS if self.mode == "delta_lerobot" else EE_POSE_KEYS)
        self.keys = [str(k) for k in self.keys]
        if len(self.keys) != 6 or len(set(self.keys)) != 6:
            raise InvalidInputError(f"keys must name six distinct entries (x, y, z, wx, wy, wz); got {self.keys}")

    def action(self, action: RobotAction) -> RobotAction:
        for k, val in action.items():
            check_finite(val, f"action[{k!r}]")
        values = _read_keys(action, self.keys, "action")
        C = self.current_correction()
        enabled = True
        if self.mode == "delta_lerobot" and self.enabled_key in action:
            enabled = bool(action[self.enabled_key])
        observation = self.transition.get(TransitionKey.OBSERVATION)
        T_ref = self._reference(observation, enabled)
        if self.mode == "delta_lerobot":
            self._prev_enabled = enabled
            if not enabled:  # EEReferenceAndDelta ignores the targets while disabled
                return action
        _write_keys(action, self.keys, self._map(values, C, T_ref))
        return action

    def get_config(self) -> dict[str, Any]:
        return {"keys": list(self.keys or []), **self._config_common()}


@_register("skilladapt_eef_policy_action_correction")
@dataclass
class EEFPolicyActionCorrectionStep(_ActionMappingBase, PolicyActionProcessorStep):
    """Map the EEF entries of a policy action tensor through ``C`` (see the module docstring).

    ``indices`` are the positions of ``x, y, z, wx, wy, wz`` along the last dimension (default
    ``0…5``; :func:`layout_indices` builds them from feature names). Any leading dimensions map, so
    a single action ``(A,)``, a batch ``(B, A)`` and an ACT chunk ``(B, n, A)`` all work; dtype and
    device are kept (the maths runs in float64). Put it after the ``UnnormalizerProcessorStep``.
    For ``"delta_lerobot"`` / ``"twist_world"`` pass ``eef_pose`` (:func:`adapt_policy` wires the
    observation step's measured pose in).
    """

    indices: list[int] = field(default_factory=lambda: list(range(6)))

    def __post_init__(self) -> None:
        self._post_init_common()
        self.indices = check_indices(self.indices, "indices") or list(range(6))

    def action(self, action: Any) -> Any:
        check_finite(action, "policy action")
        values = _read_indices(action, self.indices, "policy action")
        C = self.current_correction()
        T_ref = self._reference(self.transition.get(TransitionKey.OBSERVATION))
        self._prev_enabled = True  # a policy tensor has no `enabled`: a latched reference holds until reset()
        return _write_indices(action, self.indices, self._map(values, C, T_ref))

    def get_config(self) -> dict[str, Any]:
        return {"indices": list(self.indices), **self._config_common()}


@_register("skilladapt_eef_safety")
@dataclass
class EEFSafetyStep(RobotActionProcessorStep):
    """The motion-safety guard (:class:`skilladapt.safety.CommandGuard`) as a LeRobot step.

    Place it after the last step that produces absolute EEF targets (after
    :class:`EEFActionCorrectionStep` in ``absolute`` mode, or after ``EEReferenceAndDelta``). Every
    action is validated before anything else (NaN, inf, a rotation vector beyond 2π, a missing key),
    the first action after :meth:`reset` must be within the guard's first-command tolerance of the
    measured pose (``eef_pose(observation)`` or the observation's ``ee.*`` keys), and every target
    passes the step, jump and workspace limits (clamped or rejected as the guard's limits say). A
    rejection raises a :class:`skilladapt.errors.UnsafeCommandError` and the action goes nowhere;
    the guard latches until :meth:`reset`. Unlike LeRobot's ``EEBoundsAndSafety`` it lets no NaN through.
    """

    guard: Any = field(default=None, repr=False)  # CommandGuard (without emit); not serialised
    keys: Any = None  # six ee.* keys; None -> ee.x … ee.wz
    eef_pose: Any = field(default=None, repr=False)
    control_dt: Any = None  # the robot's cycle time (s), for a default guard; never assumed

    _core: Any = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        from skilladapt.safety import CommandGuard, SafetyLimits
        from skilladapt.safety.actions import ActionGuard

        if self.guard is None:
            if self.control_dt is None:
                raise InvalidInputError(
                    "EEFSafetyStep needs the robot's cycle time: pass "
                    "guard=CommandGuard(SafetyLimits.for_robot(robot)) or control_dt=<seconds> "
                    "(the limits are per second; a guessed cycle time would scale them)"
                )
            self.guard = CommandGuard(SafetyLimits(control_dt=self.control_dt), name="lerobot")
        if not isinstance(self.guard, CommandGuard):
            raise InvalidInputError(f"guard must be a skilladapt.safety.CommandGuard; got {type(self.guard).__name__}")
        self._core = ActionGuard(self.guard, self.keys, self.eef_pose)
        self.keys = list(self._core.keys)

    def action(self, action: RobotAction) -> RobotAction:
        # every refusal (a missing key, a non-finite value, a limit) is counted by the guard and latches its halt
        return self._core.action(action, self.transition.get(TransitionKey.OBSERVATION))

    def reset(self) -> None:
        self._core.reset()  # the next action restarts the guard from the measured pose

    def get_config(self) -> dict[str, Any]:
        return {"keys": list(self.keys)}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        return features

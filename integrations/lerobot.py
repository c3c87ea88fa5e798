"""LeRobot (0.4.x) integration: rewrite a policy's end-effector actions for a novel grasp.

Given the corrective transform ``C_eef`` (docs/design.md §2, :mod:`skilladapt.geometry.correction`), a LeRobot
policy trained under the skill grasp keeps moving the tool along the skill's path:

* the policy is shown the **virtual EEF** ``T_world_eef · C⁻¹`` (where the EEF would be, for the
  current tool pose, under the skill grasp) instead of the measured one —
  :class:`VirtualEEFObservationStep`, in the pre-processor, before normalisation;
* every EEF action it outputs is mapped back to the real EEF —
  :class:`EEFPolicyActionCorrectionStep` (policy tensors, post-processor, after unnormalisation; any
  leading dimensions, so whole ACT action chunks ``(B, n, A)`` map too) or
  :class:`EEFActionCorrectionStep` (LeRobot ``RobotAction`` dicts, in a robot action pipeline).

Action kinds (``mode``), each a 6-vector ``[x, y, z, wx, wy, wz]`` (translation, rotation vector):

``"absolute"``
    An absolute EEF target pose ``T`` in the robot base/world frame, LeRobot's ``ee.x … ee.wz``
    keys -> ``T · C``.
``"delta_eef"``
    A displacement ``Δ`` in the EEF frame (target = current · Δ) -> ``C⁻¹ · Δ · C``.
``"delta_lerobot"``
    LeRobot's EE delta convention, as ``EEReferenceAndDelta`` (``lerobot.robots.so_follower.
    robot_kinematic_processor``) applies it: ``target_x/y/z`` (times ``end_effector_step_sizes``) is a
    translation **in the base frame** added to the reference position, ``target_wx/wy/wz`` a rotation
    vector applied **in the EEF frame** (``R_target = R_ref · exp(w)``); the reference is the measured
    EEF pose, latched when ``enabled`` rises (``use_latched_reference=True``) or the current one. The
    command meant "move the *virtual* EEF from its reference like this"; the step turns that into the
    real-EEF target ``V_target · C`` and re-expresses it as a delta of the same convention from the real
    reference, so ``EEReferenceAndDelta`` placed after it outputs exactly ``V_target · C``. That needs the
    real reference pose (``eef_pose``, or ``ee.*`` keys in the observation).
``"twist_eef"``
    An EEF-frame (body) twist ``(v, w)`` -> ``Ad_{C⁻¹} ξ``.
``"twist_world"``
    A twist in the world frame at the EEF origin -> :func:`skilladapt.geometry.correction.adapt_world_twist`
    (needs the measured real EEF pose).

The correction source is a fixed 4x4 ``C_eef`` or a zero-argument callable returning the current
``C_eef`` or a :class:`skilladapt.adaptation.adapter.Correction` (``lambda: adapter.correction("pour")``);
``None`` — or a callable returning ``None`` — raises :class:`~skilladapt.errors.NoSkillGraspError`
when the step runs (so does ``GraspAdapter.correction`` before both grasps are recorded). A fixed
``C`` is saved with the pipeline (``state_dict``); a callable is not (pass it again through
``overrides`` of ``DataProcessorPipeline.from_pretrained``, keyed by the step's registry name).

:class:`AdaptedLeRobotPolicy` composes a policy with its pre/post-processors (it does not subclass
``PreTrainedPolicy``) and forwards ``reset()``; :func:`adapt_policy` inserts the steps into a policy's
pipelines and returns one.

Example::

    from lerobot.policies.factory import make_pre_post_processors
    from skilladapt.integrations.lerobot import adapt_policy, layout_indices

    pre, post = make_pre_post_processors(policy.config, dataset_stats=stats)
    names = ["ee.x", "ee.y", "ee.z", "ee.wx", "ee.wy", "ee.wz", "ee.gripper_pos"]
    adapted = adapt_policy(policy, pre, post, correction=lambda: adapter.correction("pour"),
                           state_indices=layout_indices(names), action_indices=layout_indices(names))
    adapted.reset()
    action = adapted.select_action(observation)   # real-EEF target, gripper untouched
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from skilladapt.errors import InvalidInputError, InvalidTransformError, NoSkillGraspError, ShapeError
from skilladapt.geometry import se3
from skilladapt.geometry.correction import adapt_delta, adapt_pose, adapt_twist, adapt_world_twist, virtual_eef
from skilladapt.types import F64

try:
    import torch
    from lerobot.configs.types import PipelineFeatureType, PolicyFeature
    from lerobot.processor import (
        DataProcessorPipeline,
        NormalizerProcessorStep,
        ObservationProcessorStep,
        PolicyActionProcessorStep,
        ProcessorStepRegistry,
        RobotAction,
        RobotActionProcessorStep,
        RobotObservation,
        TransitionKey,
        UnnormalizerProcessorStep,
    )
except ImportError as exc:  # pragma: no cover - exercised only where lerobot is absent
    raise ImportError(
        "skilladapt.integrations.lerobot needs lerobot 0.4.x (which pins torch<2.11, so it lives in its own "
        "virtual environment): run scripts/lerobot_env.sh and use the python it prints, or "
        "`pip install 'skilladapt[lerobot]'`. Original error: " + str(exc)
    ) from exc


__all__ = [
    "ACTION_MODES",
    "EE_POSE_KEYS",
    "EE_TARGET_KEYS",
    "AdaptedLeRobotPolicy",
    "EEFActionCorrectionStep",
    "EEFPolicyActionCorrectionStep",
    "EEFSafetyStep",
    "VirtualEEFObservationStep",
    "adapt_policy",
    "layout_indices",
    "map_eef_actions",
    "map_eef_state",
    "resolve_correction",
]

#: LeRobot's absolute end-effector pose keys (position + rotation vector), as written by its
#: ``ForwardKinematicsJointsToEE*`` and ``EEReferenceAndDelta`` steps.
EE_POSE_KEYS: tuple[str, ...] = ("ee.x", "ee.y", "ee.z", "ee.wx", "ee.wy", "ee.wz")
#: The delta keys ``EEReferenceAndDelta`` consumes.
EE_TARGET_KEYS: tuple[str, ...] = ("target_x", "target_y", "target_z", "target_wx", "target_wy", "target_wz")
#: The action kinds the steps understand (see the module docstring).
ACTION_MODES: tuple[str, ...] = ("absolute", "delta_eef", "delta_lerobot", "twist_eef", "twist_world")
_NEEDS_REFERENCE = ("delta_lerobot", "twist_world")

CorrectionSource = ArrayLike | Callable[[], ArrayLike | None] | None
#: ``eef_pose(observation) -> T_world_eef`` of the *real, measured* EEF; ``observation`` is the
#: transition's observation (may be ``None``).
EEFPoseSource = Callable[[Any], ArrayLike]


# --------------------------------------------------------------------------------------------
# pure numpy mapping (the algebra is skilladapt.geometry.correction's; this only applies it to 6-vectors)
# --------------------------------------------------------------------------------------------


def resolve_correction(source: CorrectionSource) -> F64:
    """Current ``C_eef`` (validated 4x4 float64) from a fixed array or a zero-argument callable.

    Raises :class:`NoSkillGraspError` if there is none yet and :class:`InvalidTransformError` /
    :class:`ShapeError` if it is not a rigid 4x4 transform.
    """
    if source is None:
        raise NoSkillGraspError(
            "no corrective transform C: record the skill grasp and the deployment grasp first, or pass "
            "correction=<4x4 C_eef or a zero-argument callable returning it> to the skilladapt LeRobot step"
        )
    C = source() if callable(source) else source
    if hasattr(C, "C_eef"):  # a skilladapt.adaptation.adapter.Correction: checked (confidence, age, range) before use
        check = getattr(C, "check", None)
        if callable(check):
            check()
        else:
            from skilladapt.safety import check_confidence

            check_confidence(getattr(C, "confidence", None), what="correction")
        C = C.C_eef
    if C is None:
        raise NoSkillGraspError(
            "the correction source returned None: the skill grasp or the deployment grasp has not been "
            "recorded yet, so there is no corrective transform C to adapt actions with"
        )
    if isinstance(C, torch.Tensor):
        C = C.detach().cpu().double().numpy()
    return se3.check_rigid(C, "C_eef (corrective transform)")


#: Names of :data:`skilladapt.adaptation.adapter.COMMAND_KINDS` accepted as aliases.
_MODE_ALIASES = {"pose": "absolute", "xyz_rotvec": "absolute"}


def _check_mode(mode: str) -> str:
    mode = _MODE_ALIASES.get(mode, mode)
    if mode not in ACTION_MODES:
        raise InvalidInputError(f"unknown action mode {mode!r}; expected one of {list(ACTION_MODES)}")
    return mode


def _step_scale(ee_step_sizes: Mapping[str, float] | None) -> F64:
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
    """Map EEF actions ``(..., 6)`` commanded for the skill grasp to the real EEF (float64).

    ``T_world_eef`` is the *measured real* EEF pose — for ``"delta_lerobot"`` the reference pose the
    delta is taken from — required by the modes that depend on it (``"delta_lerobot"``,
    ``"twist_world"``), ignored by the others.
    """
    mode = _check_mode(mode)
    v = se3.check_vector(values, 6, "EEF action", batch=True)
    C = se3.check_rigid(C_eef, "C_eef (corrective transform)")
    if mode == "absolute":
        return se3.to_xyz_rotvec(adapt_pose(se3.from_xyz_rotvec(v), C))
    if mode == "delta_eef":
        return se3.to_xyz_rotvec(adapt_delta(se3.from_xyz_rotvec(v), C))
    if mode == "twist_eef":
        return adapt_twist(v, C)
    if T_world_eef is None:
        raise InvalidInputError(
            f"action mode {mode!r} needs the measured real EEF pose T_world_eef (pass eef_pose=..., or put "
            f"the pose under {list(EE_POSE_KEYS)} in the observation)"
        )
    T = _broadcast_reference(se3.check_rigid(T_world_eef, "T_world_eef (measured EEF pose)", batch=True), v.shape[:-1])
    if mode == "twist_world":
        return adapt_world_twist(v, T, C)
    # delta_lerobot: V_target = LeRobot-delta applied to the virtual reference; real target = V_target · C;
    # re-express it as a LeRobot delta from the real reference.
    s = _step_scale(ee_step_sizes)
    V_ref = virtual_eef(T, C)
    R_target = se3.rotation(V_ref) @ se3.so3_exp(v[..., 3:])
    V_target = se3.make(R_target, se3.translation(V_ref) + v[..., :3] * s)
    T_target = adapt_pose(V_target, C)
    dR = np.swapaxes(se3.rotation(T), -1, -2) @ se3.rotation(T_target)
    dp = se3.translation(T_target) - se3.translation(T)
    rv = se3.so3_log(dR)
    batch = np.broadcast_shapes(dp.shape[:-1], rv.shape[:-1])  # one reference against a batch of actions
    return np.concatenate([np.broadcast_to(dp / s, (*batch, 3)), np.broadcast_to(rv, (*batch, 3))], axis=-1)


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


def _check_finite(x: Any, what: str) -> None:
    if isinstance(x, torch.Tensor):
        if x.is_floating_point() or x.is_complex():
            bad = ~torch.isfinite(x)
            if bool(bad.any()):
                raise InvalidTransformError(
                    f"{what} contains NaN or inf ({int(bad.sum())} of {x.numel()} entries); expected finite values"
                )
        return
    if isinstance(x, bool | str | bytes) or x is None:
        return
    try:
        arr = np.asarray(x)
    except Exception:  # pragma: no cover - exotic objects are left to later steps
        return
    inexact = np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.complexfloating)
    if inexact and not np.isfinite(arr).all():
        raise InvalidTransformError(f"{what} contains NaN or inf; expected finite values")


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


def _check_indices(indices: Sequence[int] | None, what: str) -> list[int] | None:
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
        """Replace the correction source (a 4x4 ``C_eef``, a zero-argument callable, or ``None``)."""
        self.correction = _copy_correction(correction)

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
        self.state_indices = _check_indices(self.state_indices, "state_indices")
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
            _check_finite(x, f"observation[{self.state_key!r}]")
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
        return {"keys": list(self.keys), "state_key": self.state_key, "state_indices": self.state_indices}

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
        self.mode = _check_mode(self.mode)
        _step_scale(self.ee_step_sizes)
        if self.ee_step_sizes is not None:
            self.ee_step_sizes = {a: float(self.ee_step_sizes[a]) for a in ("x", "y", "z")}
        if self.eef_pose is not None and not callable(self.eef_pose):
            raise InvalidInputError(
                f"eef_pose must be a callable observation -> T_world_eef (4x4); got {type(self.eef_pose).__name__}"
            )

    def _reference(self, observation: Any, enabled: bool = True) -> F64 | None:
        if self.mode not in _NEEDS_REFERENCE:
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
            _check_finite(val, f"action[{k!r}]")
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
        self.indices = _check_indices(self.indices, "indices") or list(range(6))

    def action(self, action: Any) -> Any:
        _check_finite(action, "policy action")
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


# --------------------------------------------------------------------------------------------
# policy wrapper
# --------------------------------------------------------------------------------------------


class AdaptedLeRobotPolicy:
    """A LeRobot policy composed with its pre- and post-processor pipelines.

    ``select_action`` / ``predict_action_chunk`` run ``observation -> preprocessor -> policy ->
    postprocessor``; ``reset()`` resets the policy (its action queue) and both pipelines. It is not a
    ``PreTrainedPolicy``: training, saving and loading stay with the wrapped policy and pipelines.
    """

    def __init__(self, policy: Any, preprocessor: Any, postprocessor: Any) -> None:
        for name, obj in (("preprocessor", preprocessor), ("postprocessor", postprocessor)):
            if not callable(obj):
                raise InvalidInputError(
                    f"{name} must be a callable LeRobot processor pipeline; got {type(obj).__name__}"
                )
        if not hasattr(policy, "select_action"):
            raise InvalidInputError(f"policy must have select_action(); got {type(policy).__name__}")
        self.policy = policy
        self.preprocessor = preprocessor
        self.postprocessor = postprocessor

    @property
    def config(self) -> Any:
        return self.policy.config

    def select_action(self, observation: dict[str, Any]) -> Any:
        """One action for the current observation, adapted (the policy may serve it from its chunk queue)."""
        with torch.no_grad():
            batch = self.preprocessor(observation)
            action = self.policy.select_action(batch)
            return self.postprocessor(action)

    def predict_action_chunk(self, observation: dict[str, Any]) -> Any:
        """A whole action chunk ``(B, n, A)``, every action of it adapted."""
        if not hasattr(self.policy, "predict_action_chunk"):
            raise InvalidInputError(f"{type(self.policy).__name__} does not predict action chunks")
        with torch.no_grad():
            batch = self.preprocessor(observation)
            chunk = self.policy.predict_action_chunk(batch)
            return self.postprocessor(chunk)

    def reset(self) -> None:
        """Forward ``reset()`` to the policy and to both pipelines (call it at every episode start)."""
        self.policy.reset()
        for pipeline in (self.preprocessor, self.postprocessor):
            reset = getattr(pipeline, "reset", None)
            if callable(reset):
                reset()

    def __call__(self, observation: dict[str, Any]) -> Any:
        return self.select_action(observation)

    def __repr__(self) -> str:
        name = type(self.policy).__name__
        return f"AdaptedLeRobotPolicy({name}, pre={self.preprocessor!r}, post={self.postprocessor!r})"


def _with_step(pipeline: Any, step: Any, *, before: type | None = None, after: type | None = None) -> Any:
    steps = list(pipeline.steps)
    pos = None
    for i, s in enumerate(steps):
        if before is not None and isinstance(s, before):
            pos = i
            break
        if after is not None and isinstance(s, after):
            pos = i + 1
            break
    if pos is None:
        pos = len(steps) if before is not None else 0
    steps.insert(pos, step)
    return type(pipeline)(
        steps=steps,
        name=pipeline.name,
        to_transition=pipeline.to_transition,
        to_output=pipeline.to_output,
        before_step_hooks=list(pipeline.before_step_hooks),
        after_step_hooks=list(pipeline.after_step_hooks),
    )


def adapt_policy(
    policy: Any,
    preprocessor: DataProcessorPipeline,
    postprocessor: DataProcessorPipeline,
    correction: CorrectionSource,
    *,
    action_indices: Sequence[int] = tuple(range(6)),
    state_indices: Sequence[int] | None = tuple(range(6)),
    state_key: str = "observation.state",
    action_mode: str = "absolute",
    ee_step_sizes: Mapping[str, float] | None = None,
) -> AdaptedLeRobotPolicy:
    """Insert the skilladapt steps into a policy's pipelines and wrap them with the policy.

    The virtual-EEF observation step goes before the pre-processor's ``NormalizerProcessorStep`` (or
    last), the action step right after the post-processor's ``UnnormalizerProcessorStep`` (or first).
    ``state_indices=None`` leaves the observation alone (a policy that does not see the EEF pose).
    The given pipelines are not modified; new ones are built.
    """
    action_mode = _check_mode(action_mode)
    pre = preprocessor
    obs_step = None
    if state_indices is not None:
        obs_step = VirtualEEFObservationStep(
            correction=correction, state_key=state_key, state_indices=list(state_indices)
        )
        pre = _with_step(preprocessor, obs_step, before=NormalizerProcessorStep)
    eef_pose = None
    if action_mode in _NEEDS_REFERENCE:
        if obs_step is None:
            raise InvalidInputError(
                f"action mode {action_mode!r} needs the measured EEF pose from the observation; give state_indices"
            )
        eef_pose = obs_step.measured_eef_pose
    act_step = EEFPolicyActionCorrectionStep(
        correction=correction,
        mode=action_mode,
        indices=list(action_indices),
        ee_step_sizes=None if ee_step_sizes is None else dict(ee_step_sizes),
        eef_pose=eef_pose,
        use_latched_reference=False,
    )
    post = _with_step(postprocessor, act_step, after=UnnormalizerProcessorStep)
    return AdaptedLeRobotPolicy(policy, pre, post)

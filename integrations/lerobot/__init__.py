"""LeRobot (0.6; the steps also 0.4.4) integration: rewrite a policy's end-effector actions for a novel grasp.

Given the corrective transform ``C_eef`` (docs/design.md §2, :mod:`skilladapt.geometry.correction`), a LeRobot
policy trained under the skill grasp keeps moving the tool along the skill's path:

* the policy is shown the **virtual EEF** ``T_world_eef · C⁻¹`` (where the EEF would be, for the
  current tool pose, under the skill grasp) instead of the measured one —
  :class:`VirtualEEFObservationStep`, in the pre-processor, before normalisation;
* every EEF action it outputs is mapped back to the real EEF —
  :class:`EEFPolicyActionCorrectionStep` (policy tensors, post-processor, after unnormalisation; any
  leading dimensions, so whole ACT action chunks ``(B, n, A)`` map too) or
  :class:`EEFActionCorrectionStep` (LeRobot ``RobotAction`` dicts, in a robot action pipeline).

Action kinds (``mode``: the steps' name, saved with a pipeline, for a command kind of
:mod:`skilladapt.geometry.commands`, the canonical name of the concept; :data:`.mapping.MODE_KINDS`),
each a 6-vector ``[x, y, z, wx, wy, wz]`` (translation, rotation vector):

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
``C_eef`` or a :class:`skilladapt.adaptation.adapter.Correction` (``lambda: adapter.correction("pour")``),
resolved by :func:`skilladapt.geometry.commands.resolve_correction`;
``None`` — or a callable returning ``None`` — raises :class:`~skilladapt.errors.NoSkillGraspError`
when the step runs (so does ``GraspAdapter.correction`` before both grasps are recorded). A fixed
``C`` is saved with the pipeline (``state_dict``); a
:class:`~skilladapt.adaptation.saved_correction.SavedCorrection` (the ``C`` of a skill in an adapter
state file that the aligning process writes) is saved in the step's config and restored by
``from_pretrained``; any other callable is not saved (pass it again through ``overrides`` of
``DataProcessorPipeline.from_pretrained``, keyed by the step's registry name).

:class:`AdaptedLeRobotPolicy` composes a policy with its pre/post-processors (it does not subclass
``PreTrainedPolicy``) and forwards ``reset()``; :func:`adapt_policy` inserts the steps into a policy's
pipelines and returns one.

The package: :mod:`.mapping` (pure numpy, importable and tested without LeRobot: the action and state
mapping, :func:`layout_indices`, the key names, the ``delta_lerobot`` command kind), and the
LeRobot-bound :mod:`.steps` (the processor steps), :mod:`.wrapper` (:class:`AdaptedLeRobotPolicy`,
:func:`adapt_policy`), :mod:`.joints` (:func:`joint_space_pipelines`: the steps between LeRobot's
forward and inverse kinematics, for joint-space robots) and :mod:`.robot` (:class:`LeRobotArm`: a
LeRobot robot as skilladapt's ``Robot``, for the aligner), imported on first use: without lerobot,
using one of their names raises an :class:`ImportError` that says how to get it.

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

import importlib
from typing import Any

from skilladapt.integrations.lerobot.mapping import (
    ACTION_MODES,
    EE_POSE_KEYS,
    EE_TARGET_KEYS,
    MODE_KINDS,
    layout_indices,
    map_eef_actions,
    map_eef_state,
    resolve_correction,
)

#: The LeRobot-bound names and the module each lives in (imported on first use).
_LEROBOT_BOUND = {
    "AdaptedLeRobotPolicy": "wrapper",
    "adapt_policy": "wrapper",
    "EEFActionCorrectionStep": "steps",
    "EEFPolicyActionCorrectionStep": "steps",
    "EEFSafetyStep": "steps",
    "VirtualEEFObservationStep": "steps",
    "joint_space_pipelines": "joints",
    "LeRobotArm": "robot",
}

__all__ = [
    "ACTION_MODES",
    "EE_POSE_KEYS",
    "EE_TARGET_KEYS",
    "MODE_KINDS",
    "AdaptedLeRobotPolicy",
    "EEFActionCorrectionStep",
    "EEFPolicyActionCorrectionStep",
    "EEFSafetyStep",
    "LeRobotArm",
    "VirtualEEFObservationStep",
    "adapt_policy",
    "joint_space_pipelines",
    "layout_indices",
    "map_eef_actions",
    "map_eef_state",
    "resolve_correction",
]


def __getattr__(name: str) -> Any:
    module = _LEROBOT_BOUND.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)  # ImportError without lerobot
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LEROBOT_BOUND))

"""The LeRobot-bound policy wrapper (see :mod:`skilladapt.integrations.lerobot`): a policy composed
with its pipelines, and :func:`adapt_policy`, which inserts the skilladapt steps. Imports lerobot and torch."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from skilladapt.errors import InvalidInputError
from skilladapt.geometry.commands import CorrectionSource, command_kind
from skilladapt.integrations.lerobot._lerobot import (
    DataProcessorPipeline,
    NormalizerProcessorStep,
    UnnormalizerProcessorStep,
    torch,
)
from skilladapt.integrations.lerobot.mapping import MODE_KINDS, check_mode
from skilladapt.integrations.lerobot.steps import EEFPolicyActionCorrectionStep, VirtualEEFObservationStep

__all__ = ["AdaptedLeRobotPolicy", "adapt_policy"]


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
    action_mode = check_mode(action_mode)
    pre = preprocessor
    obs_step = None
    if state_indices is not None:
        obs_step = VirtualEEFObservationStep(
            correction=correction, state_key=state_key, state_indices=list(state_indices)
        )
        pre = _with_step(preprocessor, obs_step, before=NormalizerProcessorStep)
    eef_pose = None
    if command_kind(MODE_KINDS[action_mode]).needs_reference:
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

"""AdaptedLeRobotPolicy / adapt_policy with a real, small, randomly initialised lerobot ACT policy and the
pre/post-processor pipelines lerobot's factory makes for it."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy
from lerobot.policies.factory import make_pre_post_processors
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.processor import DataProcessorPipeline, NormalizerProcessorStep, UnnormalizerProcessorStep
from lerobot.processor.converters import policy_action_to_transition, transition_to_policy_action

from skilladapt.errors import InvalidInputError, InvalidTransformError, NoSkillGraspError
from skilladapt.geometry import se3
from skilladapt.geometry.correction import adapt_pose, corrective_from_grasps, virtual_eef
from skilladapt.integrations.lerobot import (
    AdaptedLeRobotPolicy,
    EEFPolicyActionCorrectionStep,
    VirtualEEFObservationStep,
    adapt_policy,
    layout_indices,
)

ATOL32 = 1e-5
CHUNK = 4
# state and action: the EEF pose (x, y, z, wx, wy, wz) then the gripper, as a LeRobot EE dataset names them
NAMES = ["ee.x", "ee.y", "ee.z", "ee.wx", "ee.wy", "ee.wz", "ee.gripper_pos"]
IDX = layout_indices(NAMES)


def small_act(seed: int = 0) -> tuple[ACTPolicy, DataProcessorPipeline, DataProcessorPipeline]:
    cfg = ACTConfig(
        input_features={
            "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(7,)),
            "observation.environment_state": PolicyFeature(type=FeatureType.ENV, shape=(3,)),
        },
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(7,))},
        chunk_size=CHUNK,
        n_action_steps=CHUNK,
        dim_model=32,
        n_heads=2,
        dim_feedforward=64,
        n_encoder_layers=1,
        n_decoder_layers=1,
        use_vae=False,
        pretrained_backbone_weights=None,
        device="cpu",
    )
    torch.manual_seed(seed)
    policy = ACTPolicy(cfg)
    # stats so that the random net's normalised outputs become plausible poses (metres, radians)
    stats = {
        "observation.state": {"mean": torch.tensor([0.4, 0.0, 0.3, 0.0, 0.0, 0.0, 0.5]), "std": torch.full((7,), 0.2)},
        "observation.environment_state": {"mean": torch.zeros(3), "std": torch.ones(3)},
        "action": {"mean": torch.tensor([0.4, 0.0, 0.3, 0.5, -0.3, 0.2, 0.5]), "std": torch.full((7,), 0.1)},
    }
    pre, post = make_pre_post_processors(cfg, dataset_stats=stats)
    return policy, pre, post


def observation(T_world_eef: np.ndarray, gripper: float = 0.5) -> dict[str, torch.Tensor]:
    state = np.concatenate([se3.to_xyz_rotvec(T_world_eef), [gripper]])
    return {
        "observation.state": torch.tensor(state, dtype=torch.float32),
        "observation.environment_state": torch.tensor([0.1, -0.2, 0.3]),
    }


def action_pose(a: torch.Tensor) -> np.ndarray:
    return se3.from_xyz_rotvec(a.double().numpy()[..., IDX[:6]])


@pytest.fixture
def grasps(rng):
    S = se3.random_uniform_box(rng, 0.05, 0.5)
    D = S @ se3.random_uniform_box(rng, 0.08, 1.2)
    return S, D, corrective_from_grasps(S, D)


@pytest.fixture
def T_real(rng):
    return se3.make(se3.so3_exp(rng.uniform(-0.5, 0.5, 3)), [0.4, 0.05, 0.3])


def test_wrapper_is_not_a_pretrained_policy_and_steps_sit_around_normalisation(grasps) -> None:
    policy, pre, post = small_act()
    adapted = adapt_policy(policy, pre, post, correction=grasps[2], state_indices=IDX[:6], action_indices=IDX[:6])
    assert isinstance(adapted, AdaptedLeRobotPolicy)
    assert not isinstance(adapted, PreTrainedPolicy)
    assert adapted.config is policy.config
    pre_types = [type(s) for s in adapted.preprocessor.steps]
    post_types = [type(s) for s in adapted.postprocessor.steps]
    assert pre_types.index(VirtualEEFObservationStep) + 1 == pre_types.index(NormalizerProcessorStep)
    assert post_types.index(UnnormalizerProcessorStep) + 1 == post_types.index(EEFPolicyActionCorrectionStep)
    # the given pipelines are left alone
    assert VirtualEEFObservationStep not in [type(s) for s in pre.steps]
    assert EEFPolicyActionCorrectionStep not in [type(s) for s in post.steps]


def test_select_action_sees_the_virtual_eef_and_returns_T_C(grasps, T_real) -> None:
    _, _, C = grasps
    policy, pre, post = small_act()
    adapted = adapt_policy(policy, pre, post, correction=C, state_indices=IDX[:6], action_indices=IDX[:6])
    adapted.reset()
    got = adapted.select_action(observation(T_real))
    assert got.shape == (1, 7) and got.dtype == torch.float32

    # reference: the plain pipelines fed the virtual EEF by hand, the action's pose then times C
    policy.reset()
    ref = post(policy.select_action(pre(observation(virtual_eef(T_real, C)))))
    np.testing.assert_allclose(action_pose(got), adapt_pose(action_pose(ref), C), atol=ATOL32)
    assert torch.allclose(got[..., 6], ref[..., 6], atol=1e-6)  # gripper untouched


def test_every_action_of_a_chunk_is_mapped(grasps, T_real) -> None:
    _, _, C = grasps
    policy, pre, post = small_act()
    adapted = adapt_policy(policy, pre, post, correction=C, state_indices=IDX[:6], action_indices=IDX[:6])
    adapted.reset()
    chunk = adapted.predict_action_chunk(observation(T_real))
    assert chunk.shape == (1, CHUNK, 7)
    raw = post(policy.predict_action_chunk(pre(observation(virtual_eef(T_real, C)))))
    np.testing.assert_allclose(action_pose(chunk), adapt_pose(action_pose(raw), C), atol=ATOL32)
    # select_action serves the same chunk from ACT's queue, one adapted action per call
    served = [adapted.select_action(observation(T_real)) for _ in range(CHUNK)]
    assert len(policy._action_queue) == 0
    np.testing.assert_allclose(np.stack([action_pose(a[0]) for a in served]), action_pose(chunk[0]), atol=ATOL32)


def test_reset_is_forwarded(grasps, T_real) -> None:
    _, _, C = grasps
    policy, pre, post = small_act()
    adapted = adapt_policy(policy, pre, post, correction=C, state_indices=IDX[:6], action_indices=IDX[:6])
    adapted.reset()
    adapted.select_action(observation(T_real))
    assert len(policy._action_queue) == CHUNK - 1
    obs_step = next(s for s in adapted.preprocessor.steps if isinstance(s, VirtualEEFObservationStep))
    assert obs_step.last_real_eef_pose is not None
    calls = []
    original = policy.reset
    policy.reset = lambda: (calls.append("policy"), original())[1]
    adapted.reset()
    assert calls == ["policy"]
    assert len(policy._action_queue) == 0
    assert obs_step.last_real_eef_pose is None  # the pipelines were reset too


def test_closed_loop_rollout_with_act_tool_follows_the_skill(grasps, T_real) -> None:
    """The ACT policy drives a mock robot that executes absolute EEF targets. Under the skill grasp S
    without adaptation, and under the deployment grasp D with it, the tool takes the same poses."""
    S, D, C = grasps

    def rollout(policy_like, grasp: np.ndarray, T0: np.ndarray, steps: int = 2 * CHUNK + 1) -> list[np.ndarray]:
        policy_like.reset()
        T = T0
        tool = []
        for _ in range(steps):
            a = policy_like.select_action(observation(T))
            T = action_pose(a[0])  # the robot reaches the commanded target
            tool.append(T @ grasp)
        return tool

    policy, pre, post = small_act(seed=1)
    plain = AdaptedLeRobotPolicy(policy, pre, post)  # the wrapper with LeRobot's own pipelines only
    skill = rollout(plain, S, T_real)
    adapted = adapt_policy(policy, pre, post, correction=C, state_indices=IDX[:6], action_indices=IDX[:6])
    # deployment: the EEF starts where it holds the tool as the skill's EEF did
    deployed = rollout(adapted, D, T_real @ S @ se3.inverse(D))
    for a, b in zip(skill, deployed, strict=True):
        np.testing.assert_allclose(b, a, atol=1e-4)  # float32 through the network, re-planned twice
    unadapted = rollout(plain, D, T_real @ S @ se3.inverse(D))
    assert np.abs(unadapted[-1] - skill[-1]).max() > 1e-3


def test_nan_action_is_rejected_before_anything_is_returned(grasps, T_real) -> None:
    _, _, C = grasps
    policy, pre, post = small_act()
    with torch.no_grad():
        policy.model.action_head.bias[2] = float("nan")
    adapted = adapt_policy(policy, pre, post, correction=C, state_indices=IDX[:6], action_indices=IDX[:6])
    adapted.reset()
    with pytest.raises(InvalidTransformError, match="NaN or inf"):
        adapted.select_action(observation(T_real))
    with pytest.raises(InvalidTransformError, match="NaN or inf"):
        adapted.predict_action_chunk(observation(T_real))


def test_nan_state_is_rejected(grasps, T_real) -> None:
    policy, pre, post = small_act()
    adapted = adapt_policy(policy, pre, post, correction=grasps[2], state_indices=IDX[:6], action_indices=IDX[:6])
    obs = observation(T_real)
    obs["observation.state"][3] = float("nan")
    with pytest.raises(InvalidTransformError):
        adapted.select_action(obs)


def test_missing_correction_raises_no_skill_grasp(T_real) -> None:
    policy, pre, post = small_act()
    adapted = adapt_policy(policy, pre, post, correction=lambda: None, state_indices=IDX[:6], action_indices=IDX[:6])
    with pytest.raises(NoSkillGraspError):
        adapted.select_action(observation(T_real))
    with pytest.raises(NoSkillGraspError):
        adapt_policy(policy, pre, post, correction=None).predict_action_chunk(observation(T_real))


def test_world_twist_policy_gets_the_measured_pose(grasps, T_real) -> None:
    """In a world-frame mode the action step maps with the real EEF pose of the observation just seen."""
    from skilladapt.geometry.correction import adapt_world_twist

    _, _, C = grasps
    policy, pre, post = small_act()
    adapted = adapt_policy(
        policy, pre, post, correction=C, state_indices=IDX[:6], action_indices=IDX[:6], action_mode="twist_world"
    )
    adapted.reset()
    got = adapted.predict_action_chunk(observation(T_real))
    raw = post(policy.predict_action_chunk(pre(observation(virtual_eef(T_real, C)))))
    T32 = se3.from_xyz_rotvec(observation(T_real)["observation.state"].double().numpy()[:6])
    np.testing.assert_allclose(
        got.double().numpy()[..., :6], adapt_world_twist(raw.double().numpy()[..., :6], T32, C), atol=1e-4
    )
    with pytest.raises(InvalidInputError, match="state_indices"):
        adapt_policy(policy, pre, post, correction=C, state_indices=None, action_mode="twist_world")


def test_adapted_pipelines_save_and_load(tmp_path, grasps, T_real) -> None:
    _, _, C = grasps
    policy, pre, post = small_act()
    adapted = adapt_policy(policy, pre, post, correction=C, state_indices=IDX[:6], action_indices=IDX[:6])
    adapted.preprocessor.save_pretrained(tmp_path)
    adapted.postprocessor.save_pretrained(tmp_path)
    pre2 = DataProcessorPipeline.from_pretrained(tmp_path, config_filename="policy_preprocessor.json")
    post2 = DataProcessorPipeline.from_pretrained(
        tmp_path,
        config_filename="policy_postprocessor.json",
        to_transition=policy_action_to_transition,
        to_output=transition_to_policy_action,
    )
    reloaded = AdaptedLeRobotPolicy(policy, pre2, post2)
    adapted.reset()
    a = adapted.predict_action_chunk(observation(T_real))
    reloaded.reset()
    b = reloaded.predict_action_chunk(observation(T_real))
    torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_wrapper_validates_its_parts() -> None:
    policy, pre, post = small_act()
    with pytest.raises(InvalidInputError, match="preprocessor"):
        AdaptedLeRobotPolicy(policy, object(), post)
    with pytest.raises(InvalidInputError, match="select_action"):
        AdaptedLeRobotPolicy(object(), pre, post)
    with pytest.raises(InvalidInputError, match="expected one of"):
        adapt_policy(policy, pre, post, correction=np.eye(4), action_mode="joint")


def test_correction_from_a_grasp_adapter(grasps, T_real) -> None:
    """The lead's GraspAdapter as the correction source: NoSkillGraspError until both grasps are
    known, then its current C (a Correction object) is used, and a new deployment grasp is picked up."""
    from skilladapt.adaptation.adapter import GraspAdapter

    class NoAligner:
        def align(self, robot, camera):  # pragma: no cover - alignments are set by hand here
            raise AssertionError("not used")

    _, _, C = grasps
    adapter = GraspAdapter({"hammer": NoAligner()})
    policy, pre, post = small_act()
    adapted = adapt_policy(
        policy,
        pre,
        post,
        correction=lambda: adapter.correction("hammer_nail"),
        state_indices=IDX[:6],
        action_indices=IDX[:6],
        action_mode="pose",  # the adapter's name for absolute targets
    )
    with pytest.raises(NoSkillGraspError):
        adapted.select_action(observation(T_real))
    S_X = se3.random_uniform_box(np.random.default_rng(5), 0.05, 0.5)
    adapter.set_skill_alignment("hammer_nail", "hammer", S_X)
    with pytest.raises(NoSkillGraspError):
        adapted.select_action(observation(T_real))
    adapter.set_deployment_alignment("hammer", S_X @ C)  # C = S_X⁻¹ D_X
    np.testing.assert_allclose(adapter.correction("hammer_nail").C_eef, C, atol=1e-12)
    adapted.reset()
    got = adapted.predict_action_chunk(observation(T_real))
    raw = post(policy.predict_action_chunk(pre(observation(virtual_eef(T_real, C)))))
    np.testing.assert_allclose(action_pose(got), adapt_pose(action_pose(raw), C), atol=ATOL32)

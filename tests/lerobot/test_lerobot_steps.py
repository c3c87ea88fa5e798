"""The skilladapt processor steps in real lerobot pipelines: registry, save/load, the algebra of each
action kind, LeRobot's EE delta convention (with the real EEReferenceAndDelta), closed-loop rollouts on a
mock kinematic robot, and input validation."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from lerobot.processor import (
    DataProcessorPipeline,
    PolicyProcessorPipeline,
    ProcessorStepRegistry,
    RobotProcessorPipeline,
)
from lerobot.processor.converters import (
    observation_to_transition,
    policy_action_to_transition,
    robot_action_observation_to_transition,
    transition_to_observation,
    transition_to_policy_action,
    transition_to_robot_action,
)
from lerobot.robots.so_follower.robot_kinematic_processor import EEReferenceAndDelta

from skilladapt.errors import InvalidInputError, InvalidTransformError, NoSkillGraspError, ShapeError
from skilladapt.geometry import se3
from skilladapt.geometry.correction import (
    adapt_delta,
    adapt_pose,
    adapt_twist,
    adapt_world_twist,
    corrective_from_grasps,
    virtual_eef,
)
from skilladapt.integrations.lerobot import (
    EE_POSE_KEYS,
    EE_TARGET_KEYS,
    EEFActionCorrectionStep,
    EEFPolicyActionCorrectionStep,
    VirtualEEFObservationStep,
    layout_indices,
    map_eef_actions,
    map_eef_state,
)

ATOL64 = 1e-9
ATOL32 = 1e-5
MOTORS = ["j1", "j2", "j3", "j4", "j5", "j6"]


# ------------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------------


def random_grasps(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Skill grasp S, deployment grasp D (up to ~10 cm / ~90° apart) and C = S D⁻¹."""
    S = se3.random_uniform_box(rng, 0.05, 0.6)
    D = S @ se3.random_uniform_box(rng, 0.1, np.pi / 2)
    return S, D, corrective_from_grasps(S, D)


def random_pose(rng: np.random.Generator, size: int | None = None) -> np.ndarray:
    T = se3.random_uniform_box(rng, 0.4, np.pi, size)
    T[..., :3, :3] = se3.random_rotation(rng, size)
    return T


def pose_dict(T: np.ndarray, keys=EE_POSE_KEYS) -> dict[str, float]:
    return {k: float(v) for k, v in zip(keys, se3.to_xyz_rotvec(T), strict=True)}


def dict_pose(d: dict[str, Any], keys=EE_POSE_KEYS) -> np.ndarray:
    return se3.from_xyz_rotvec([float(d[k]) for k in keys])


def action_pipeline(*steps) -> RobotProcessorPipeline:
    return RobotProcessorPipeline[tuple[dict, dict], dict](
        steps=list(steps),
        name="robot_action_processor",
        to_transition=robot_action_observation_to_transition,
        to_output=transition_to_robot_action,
    )


def observation_pipeline(*steps) -> RobotProcessorPipeline:
    return RobotProcessorPipeline[dict, dict](
        steps=list(steps),
        name="robot_observation_processor",
        to_transition=observation_to_transition,
        to_output=transition_to_observation,
    )


def policy_action_pipeline(*steps) -> PolicyProcessorPipeline:
    return PolicyProcessorPipeline[torch.Tensor, torch.Tensor](
        steps=list(steps),
        name="policy_postprocessor",
        to_transition=policy_action_to_transition,
        to_output=transition_to_policy_action,
    )


class PoseKinematics:
    """Stand-in for lerobot's RobotKinematics: six 'joints' that are the pose's [x, y, z, wx, wy, wz]."""

    def forward_kinematics(self, q: np.ndarray) -> np.ndarray:
        return se3.from_xyz_rotvec(np.asarray(q, dtype=float)[:6])


def joint_observation(T: np.ndarray) -> dict[str, float]:
    """A raw robot observation: joint positions (here: the pose itself) plus the FK'd ee.* keys."""
    obs = {f"{m}.pos": float(v) for m, v in zip(MOTORS, se3.to_xyz_rotvec(T), strict=True)}
    obs.update(pose_dict(T))
    return obs


# ------------------------------------------------------------------------------------------------
# registry and serialisation
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "cls"),
    [
        ("skilladapt_eef_action_correction", EEFActionCorrectionStep),
        ("skilladapt_eef_policy_action_correction", EEFPolicyActionCorrectionStep),
        ("skilladapt_virtual_eef_observation", VirtualEEFObservationStep),
    ],
)
def test_steps_are_registered_by_name(name: str, cls: type) -> None:
    assert name in ProcessorStepRegistry.list()
    assert ProcessorStepRegistry.get(name) is cls
    from lerobot.processor import ObservationProcessorStep, PolicyActionProcessorStep, RobotActionProcessorStep

    base = {
        EEFActionCorrectionStep: RobotActionProcessorStep,
        EEFPolicyActionCorrectionStep: PolicyActionProcessorStep,
        VirtualEEFObservationStep: ObservationProcessorStep,
    }[cls]
    assert issubclass(cls, base)


def test_reimporting_the_module_keeps_one_registration() -> None:
    import importlib

    import skilladapt.integrations.lerobot.steps as mod

    names_before = sorted(n for n in ProcessorStepRegistry.list() if n.startswith("skilladapt_"))
    importlib.reload(mod)
    names_after = sorted(n for n in ProcessorStepRegistry.list() if n.startswith("skilladapt_"))
    assert names_before == names_after
    # the registry now points at the reloaded classes; restore the originals for the other tests
    for name, cls in (
        ("skilladapt_eef_action_correction", EEFActionCorrectionStep),
        ("skilladapt_eef_policy_action_correction", EEFPolicyActionCorrectionStep),
        ("skilladapt_virtual_eef_observation", VirtualEEFObservationStep),
    ):
        ProcessorStepRegistry.unregister(name)
        ProcessorStepRegistry.register(name)(cls)


def test_pipeline_save_and_load_round_trip(tmp_path, rng) -> None:
    _, _, C = random_grasps(rng)
    steps = [
        EEFActionCorrectionStep(correction=C, mode="delta_lerobot", ee_step_sizes={"x": 0.5, "y": 0.25, "z": 2.0}),
        EEFActionCorrectionStep(correction=C, mode="twist_eef", keys=["vx", "vy", "vz", "wx", "wy", "wz"]),
    ]
    pipe = action_pipeline(*steps)
    pipe.save_pretrained(tmp_path)
    config_text = (tmp_path / "robot_action_processor.json").read_text()
    assert "skilladapt_eef_action_correction" in config_text
    loaded = DataProcessorPipeline.from_pretrained(
        tmp_path,
        config_filename="robot_action_processor.json",
        to_transition=robot_action_observation_to_transition,
        to_output=transition_to_robot_action,
    )
    assert [type(s) for s in loaded.steps] == [EEFActionCorrectionStep, EEFActionCorrectionStep]
    for orig, new in zip(steps, loaded.steps, strict=True):
        assert new.get_config() == orig.get_config()
        np.testing.assert_array_equal(new.correction, C)  # a fixed C travels in the step's state file

    obs_pipe = observation_pipeline(VirtualEEFObservationStep(correction=C))
    obs_pipe.save_pretrained(tmp_path)
    obs_loaded = DataProcessorPipeline.from_pretrained(
        tmp_path,
        config_filename="robot_observation_processor.json",
        to_transition=observation_to_transition,
        to_output=transition_to_observation,
    )
    T = random_pose(rng)
    a = obs_pipe(pose_dict(T))
    b = obs_loaded(pose_dict(T))
    assert a == b

    pol_pipe = policy_action_pipeline(EEFPolicyActionCorrectionStep(correction=C, indices=[6, 5, 4, 3, 2, 1]))
    pol_pipe.save_pretrained(tmp_path)
    pol_loaded = DataProcessorPipeline.from_pretrained(
        tmp_path,
        config_filename="policy_postprocessor.json",
        to_transition=policy_action_to_transition,
        to_output=transition_to_policy_action,
    )
    x = torch.randn(3, 8, dtype=torch.float64)
    torch.testing.assert_close(pol_pipe(x), pol_loaded(x), rtol=0, atol=0)


def test_callable_correction_is_not_saved_and_comes_back_through_overrides(tmp_path, rng) -> None:
    _, _, C = random_grasps(rng)
    current = {"C": C}
    pipe = action_pipeline(EEFActionCorrectionStep(correction=lambda: current["C"]))
    pipe.save_pretrained(tmp_path)
    assert not list(tmp_path.glob("*.safetensors"))
    loaded = DataProcessorPipeline.from_pretrained(
        tmp_path,
        config_filename="robot_action_processor.json",
        to_transition=robot_action_observation_to_transition,
        to_output=transition_to_robot_action,
    )
    T = random_pose(rng)
    with pytest.raises(NoSkillGraspError):
        loaded((pose_dict(T), {}))
    loaded = DataProcessorPipeline.from_pretrained(
        tmp_path,
        config_filename="robot_action_processor.json",
        overrides={"skilladapt_eef_action_correction": {"correction": lambda: current["C"]}},
        to_transition=robot_action_observation_to_transition,
        to_output=transition_to_robot_action,
    )
    np.testing.assert_allclose(dict_pose(loaded((pose_dict(T), {}))), T @ C, atol=ATOL64)


def test_saved_correction_source_is_saved_and_restored_with_the_pipeline(tmp_path, rng) -> None:
    """A SavedCorrection travels in the pipeline's config: the restored pipeline reads the same adapter
    state file (written by another process) and follows a new deployment saved there."""
    import os

    from mock_rig import BlankCamera, KinematicRobot, TrueGraspAligner

    from skilladapt.adaptation.adapter import GraspAdapter
    from skilladapt.adaptation.saved_correction import SavedCorrection

    aligner = TrueGraspAligner(se3.exp(np.array([0.01, 0.0, 0.02, 0.1, 0.0, 0.2])))
    adapter = GraspAdapter({"tool": aligner}, min_confidence=0.0)
    robot, cam = KinematicRobot(), BlankCamera()
    S, D, D2 = (random_grasps(rng)[0] for _ in range(3))
    aligner.grasp = S
    adapter.record_skill_grasp("skill", "tool", robot, cam)
    aligner.grasp = D
    adapter.deploy("tool", robot, cam)
    state = adapter.save(tmp_path / "adapter_state.json")

    source = SavedCorrection(state, "skill")
    pipe = policy_action_pipeline(EEFPolicyActionCorrectionStep(correction=source))
    pipe.save_pretrained(tmp_path / "pipe")
    assert not list((tmp_path / "pipe").glob("*.safetensors"))  # no fixed C: the source is in the config
    assert str(state) in (tmp_path / "pipe" / "policy_postprocessor.json").read_text()
    loaded = DataProcessorPipeline.from_pretrained(
        tmp_path / "pipe",
        config_filename="policy_postprocessor.json",
        to_transition=policy_action_to_transition,
        to_output=transition_to_policy_action,
    )
    (step,) = loaded.steps
    assert isinstance(step.correction, SavedCorrection) and step.correction.to_config() == source.to_config()
    T = random_pose(rng)
    x = torch.tensor(se3.to_xyz_rotvec(T), dtype=torch.float64)
    C = adapter.correction("skill").C_eef
    np.testing.assert_allclose(se3.from_xyz_rotvec(loaded(x).numpy()), T @ C, atol=ATOL64)
    # a new grasp, aligned and saved by the aligning process: the restored pipeline follows it
    aligner.grasp = D2
    adapter.deploy("tool", robot, cam)
    adapter.save(state)
    st = os.stat(state)
    os.utime(state, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    C2 = adapter.correction("skill").C_eef
    assert not np.allclose(C2, C, atol=1e-3)
    np.testing.assert_allclose(se3.from_xyz_rotvec(loaded(x).numpy()), T @ C2, atol=ATOL64)
    # its configuration, given as the step's correction (from_pretrained overrides), builds the same source
    step2 = EEFPolicyActionCorrectionStep(correction=source.to_config())
    assert isinstance(step2.correction, SavedCorrection)


def test_transform_features_is_the_identity() -> None:
    from lerobot.configs.types import FeatureType, PipelineFeatureType, PolicyFeature

    feats = {
        PipelineFeatureType.ACTION: {k: PolicyFeature(type=FeatureType.ACTION, shape=(1,)) for k in EE_POSE_KEYS},
        PipelineFeatureType.OBSERVATION: {"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(7,))},
    }
    pipe = action_pipeline(EEFActionCorrectionStep(correction=np.eye(4)), VirtualEEFObservationStep())
    assert pipe.transform_features(feats) == feats


# ------------------------------------------------------------------------------------------------
# the algebra, per action kind
# ------------------------------------------------------------------------------------------------


def test_absolute_pose_dict_actions_map_to_T_C(rng) -> None:
    _, _, C = random_grasps(rng)
    pipe = action_pipeline(EEFActionCorrectionStep(correction=C))
    for T in random_pose(rng, 20):
        action = {**pose_dict(T), "ee.gripper_pos": 0.7}
        out = pipe((action, {}))
        assert out["ee.gripper_pos"] == 0.7
        assert set(out) == set(action)
        assert all(isinstance(out[k], float) for k in EE_POSE_KEYS)
        np.testing.assert_allclose(dict_pose(out), adapt_pose(T, C), atol=ATOL64)
    # the caller's dict is not modified
    assert action == {**pose_dict(T), "ee.gripper_pos": 0.7}


@pytest.mark.parametrize(("dtype", "atol"), [(torch.float64, ATOL64), (torch.float32, ATOL32)])
def test_absolute_pose_tensor_actions_and_chunks(rng, dtype, atol) -> None:
    _, _, C = random_grasps(rng)
    # layout: gripper first, then the pose in a shuffled order
    names = ["gripper", "ee.wz", "ee.x", "ee.wy", "ee.y", "ee.wx", "ee.z"]
    idx = layout_indices(names)
    pipe = policy_action_pipeline(EEFPolicyActionCorrectionStep(correction=C, indices=idx))
    T = random_pose(rng, 2 * 5).reshape(2, 5, 4, 4)  # (batch, chunk)
    chunk = np.zeros((2, 5, 7))
    chunk[..., idx] = se3.to_xyz_rotvec(T)
    chunk[..., 0] = rng.uniform(size=(2, 5))
    x = torch.tensor(chunk, dtype=dtype)
    x_before = x.clone()
    out = pipe(x)
    assert out.dtype == dtype and out.shape == x.shape
    torch.testing.assert_close(x, x_before, rtol=0, atol=0)  # input untouched
    got = se3.from_xyz_rotvec(out.double().numpy()[..., idx])
    np.testing.assert_allclose(got, adapt_pose(T, C), atol=atol)  # every action of every chunk
    np.testing.assert_array_equal(out[..., 0].numpy(), x[..., 0].numpy())
    # single action (A,) and batch (B, A) too
    np.testing.assert_allclose(
        se3.from_xyz_rotvec(pipe(x[0, 0]).double().numpy()[idx]), adapt_pose(T[0, 0], C), atol=atol
    )
    np.testing.assert_allclose(
        se3.from_xyz_rotvec(pipe(x[:, 3]).double().numpy()[..., idx]), adapt_pose(T[:, 3], C), atol=atol
    )


def test_observation_state_maps_to_the_virtual_eef(rng) -> None:
    _, _, C = random_grasps(rng)
    T = random_pose(rng, 4)
    # robot observation dict with ee.* keys
    pipe = observation_pipeline(VirtualEEFObservationStep(correction=C))
    for Ti in T:
        obs = {**pose_dict(Ti), "gripper.pos": 3.0}
        out = pipe(obs)
        assert out["gripper.pos"] == 3.0
        np.testing.assert_allclose(dict_pose(out), virtual_eef(Ti, C), atol=ATOL64)
    # policy batch with observation.state (B, S), pose at indices 1..6
    step = VirtualEEFObservationStep(correction=C, state_indices=[1, 2, 3, 4, 5, 6])
    state = np.zeros((4, 8))
    state[:, 1:7] = se3.to_xyz_rotvec(T)
    state[:, 7] = 9.0
    for dtype, atol in ((torch.float64, ATOL64), (torch.float32, ATOL32)):
        batch = {"observation.state": torch.tensor(state, dtype=dtype), "observation.environment_state": torch.ones(3)}
        out = step(observation_to_transition(batch))["observation"]
        assert out["observation.state"].dtype == dtype
        np.testing.assert_allclose(
            se3.from_xyz_rotvec(out["observation.state"].double().numpy()[:, 1:7]), virtual_eef(T, C), atol=atol
        )
        assert torch.equal(out["observation.state"][:, [0, 7]], torch.tensor(state[:, [0, 7]], dtype=dtype))
        assert torch.equal(out["observation.environment_state"], torch.ones(3))
        np.testing.assert_allclose(step.last_real_eef_pose, T, atol=atol)


def test_delta_eef_actions_map_to_Cinv_delta_C(rng) -> None:
    S, D, C = random_grasps(rng)
    step = EEFActionCorrectionStep(correction=C, mode="delta_eef")
    pipe = action_pipeline(step)
    T_real = random_pose(rng)
    V = virtual_eef(T_real, C)
    for delta in se3.random_uniform_box(rng, 0.05, 0.3, 10):
        out = pipe((pose_dict(delta), {}))
        adapted = dict_pose(out)
        np.testing.assert_allclose(adapted, adapt_delta(delta, C), atol=ATOL64)
        # the tool moves as the skill's delta moved it from the virtual EEF
        np.testing.assert_allclose(T_real @ adapted @ D, V @ delta @ S, atol=ATOL64)


def test_twist_actions(rng) -> None:
    S, D, C = random_grasps(rng)
    T_real = random_pose(rng)
    twists = rng.normal(size=(10, 6))
    body = policy_action_pipeline(EEFPolicyActionCorrectionStep(correction=C, mode="twist_eef"))
    np.testing.assert_allclose(body(torch.tensor(twists)).numpy(), adapt_twist(twists, C), atol=ATOL64)
    # body twists: the tool moves as under the skill
    for xi in twists[:3]:
        xi_real = adapt_twist(xi, C)
        np.testing.assert_allclose(
            T_real @ se3.exp(xi_real * 0.1) @ D, virtual_eef(T_real, C) @ se3.exp(xi * 0.1) @ S, atol=ATOL64
        )
    # world twists at the EEF origin need the real pose: from ee.* in the observation, or eef_pose()
    keys = ["ee.vx", "ee.vy", "ee.vz", "ee.wx", "ee.wy", "ee.wz"]
    world = action_pipeline(EEFActionCorrectionStep(correction=C, mode="twist_world", keys=keys))
    for xi in twists:
        out = world(({k: float(v) for k, v in zip(keys, xi, strict=True)}, pose_dict(T_real)))
        np.testing.assert_allclose([out[k] for k in keys], adapt_world_twist(xi, T_real, C), atol=ATOL64)
    world_cb = policy_action_pipeline(
        EEFPolicyActionCorrectionStep(correction=C, mode="twist_world", eef_pose=lambda _obs: T_real)
    )
    np.testing.assert_allclose(
        world_cb(torch.tensor(twists)).numpy(), adapt_world_twist(twists, T_real, C), atol=ATOL64
    )


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_property_state_and_absolute_action_are_inverse(seed: int) -> None:
    rng = np.random.default_rng(seed)
    _, _, C = random_grasps(rng)
    x = se3.to_xyz_rotvec(random_pose(rng, 5))
    back = map_eef_actions(map_eef_state(x, C), C, "absolute")
    np.testing.assert_allclose(se3.from_xyz_rotvec(back), se3.from_xyz_rotvec(x), atol=ATOL64)
    # identity correction changes nothing
    np.testing.assert_allclose(
        se3.from_xyz_rotvec(map_eef_actions(x, np.eye(4), "absolute")), se3.from_xyz_rotvec(x), atol=ATOL64
    )


# ------------------------------------------------------------------------------------------------
# LeRobot's EE delta convention, through the real EEReferenceAndDelta
# ------------------------------------------------------------------------------------------------


def lerobot_delta_target(T_ref: np.ndarray, d: np.ndarray, step: np.ndarray) -> np.ndarray:
    """What EEReferenceAndDelta computes (reading of lerobot 0.4.4): base-frame translation, EEF-frame rotation."""
    return se3.make(se3.rotation(T_ref) @ se3.so3_exp(d[3:]), se3.translation(T_ref) + d[:3] * step)


@pytest.mark.parametrize("latched", [False, True])
def test_delta_lerobot_through_ee_reference_and_delta(rng, latched: bool) -> None:
    S, D, C = random_grasps(rng)
    sizes = {"x": 0.02, "y": 0.03, "z": 0.01}
    step_arr = np.array([0.02, 0.03, 0.01])

    def make_ee_ref():
        return EEReferenceAndDelta(
            kinematics=PoseKinematics(),
            end_effector_step_sizes=sizes,
            motor_names=MOTORS,
            use_latched_reference=latched,
        )

    ours = EEFActionCorrectionStep(
        correction=C, mode="delta_lerobot", ee_step_sizes=sizes, use_latched_reference=latched
    )
    plain = action_pipeline(make_ee_ref())  # the skill grasp: no adaptation
    adapted = action_pipeline(ours, make_ee_ref())

    # The robot wanders (the commanded targets are not executed here, so a latched reference differs
    # from the current pose); the skill's command is a delta from the *virtual* reference.
    T_real = random_pose(rng)
    latched_virtual = None
    for i in range(6):
        enabled = i != 3  # one disabled step: the latch is re-taken on the next rising edge
        d = rng.uniform(-1, 1, 6) * np.array([1, 1, 1, 0.3, 0.3, 0.3])
        cmd = {**dict(zip(EE_TARGET_KEYS, map(float, d), strict=True)), "enabled": enabled, "gripper_vel": 0.1}
        V = virtual_eef(T_real, C)
        out = adapted((dict(cmd), joint_observation(T_real)))
        if not enabled:
            latched_virtual = None
            T_real = T_real @ se3.random_uniform_box(rng, 0.02, 0.1)
            continue
        if latched_virtual is None or not latched:
            latched_virtual = V
        V_target = lerobot_delta_target(latched_virtual, d, step_arr)
        np.testing.assert_allclose(dict_pose(out), adapt_pose(V_target, C), atol=ATOL64)
        np.testing.assert_allclose(dict_pose(out) @ D, V_target @ S, atol=ATOL64)  # the tool: as the skill
        assert out["ee.gripper_vel"] == 0.1
        # sanity: without adaptation at the virtual pose, EEReferenceAndDelta yields V_target itself
        if not latched:
            ref_out = plain((dict(cmd), joint_observation(V)))
            np.testing.assert_allclose(dict_pose(ref_out), V_target, atol=ATOL64)
        T_real = T_real @ se3.random_uniform_box(rng, 0.02, 0.1)
    ours.reset()
    assert ours._latched_reference is None


def test_delta_lerobot_disabled_passes_through(rng) -> None:
    _, _, C = random_grasps(rng)
    pipe = action_pipeline(EEFActionCorrectionStep(correction=C, mode="delta_lerobot"))
    cmd = {**dict.fromkeys(EE_TARGET_KEYS, 0.5), "enabled": False, "gripper_vel": 0.0}
    assert pipe((dict(cmd), joint_observation(random_pose(rng)))) == cmd


# ------------------------------------------------------------------------------------------------
# closed loop: the tool follows the skill's path (mock kinematic robot, real lerobot pipelines)
# ------------------------------------------------------------------------------------------------


class MockKinematicRobot:
    """Executes EEF commands exactly: absolute targets, EEF-frame deltas, body or world twists."""

    def __init__(self, T_world_eef: np.ndarray, dt: float = 0.1) -> None:
        self.T = T_world_eef.copy()
        self.dt = dt

    def observe(self) -> dict[str, float]:
        return joint_observation(self.T)

    def apply(self, mode: str, x: np.ndarray) -> None:
        if mode in ("absolute", "delta_lerobot"):  # delta_lerobot: EEReferenceAndDelta made it absolute
            self.T = se3.from_xyz_rotvec(x)
        elif mode == "delta_eef":
            self.T = self.T @ se3.from_xyz_rotvec(x)
        elif mode == "twist_eef":
            self.T = self.T @ se3.exp(x * self.dt)
        elif mode == "twist_world":
            # (v, w): v the world velocity of the EEF origin p, w the world angular velocity; integrate the
            # constant spatial twist (v - w x p, w) exactly
            p = self.T[:3, 3]
            xi_s = np.concatenate([x[:3] - np.cross(x[3:], p), x[3:]])
            self.T = se3.exp(xi_s * self.dt) @ self.T
        else:  # pragma: no cover
            raise AssertionError(mode)


def skill_controller(mode: str, T_obs: np.ndarray, goal: np.ndarray, dt: float, step: np.ndarray) -> np.ndarray:
    """A closed-loop skill written for the skill grasp: move a third of the way to ``goal`` per step."""
    target = se3.interpolate(T_obs, goal, 1.0 / 3.0)
    if mode == "absolute":
        return se3.to_xyz_rotvec(target)
    if mode == "delta_eef":
        return se3.to_xyz_rotvec(se3.inverse(T_obs) @ target)
    if mode == "twist_eef":
        return se3.log(se3.inverse(T_obs) @ target) / dt
    if mode == "twist_world":
        v = (target[:3, 3] - T_obs[:3, 3]) / dt
        w = se3.so3_log(target[:3, :3] @ T_obs[:3, :3].T) / dt
        return np.concatenate([v, w])
    if mode == "delta_lerobot":
        dp = (target[:3, 3] - T_obs[:3, 3]) / step
        return np.concatenate([dp, se3.so3_log(T_obs[:3, :3].T @ target[:3, :3])])
    raise AssertionError(mode)


@pytest.mark.parametrize("mode", ["absolute", "delta_eef", "twist_eef", "twist_world", "delta_lerobot"])
def test_closed_loop_rollout_tool_follows_the_skill(rng, mode: str) -> None:
    S, D, C = random_grasps(rng)
    T0 = random_pose(rng)
    goal = T0 @ se3.random_uniform_box(rng, 0.2, 0.8)
    dt = 0.1
    sizes = {"x": 0.01, "y": 0.01, "z": 0.02}
    step = np.array([0.01, 0.01, 0.02])
    keys = list(EE_TARGET_KEYS) if mode == "delta_lerobot" else list(EE_POSE_KEYS)

    def tail_steps():
        if mode != "delta_lerobot":
            return []
        return [
            EEReferenceAndDelta(
                kinematics=PoseKinematics(),
                end_effector_step_sizes=sizes,
                motor_names=MOTORS,
                use_latched_reference=False,
            )
        ]

    def rollout(grasp: np.ndarray, adapt: bool) -> list[np.ndarray]:
        # Under adaptation the robot starts where the skill's EEF would be for the same tool pose.
        robot = MockKinematicRobot(T0 @ S @ np.linalg.inv(grasp), dt)
        obs_steps = [VirtualEEFObservationStep(correction=C)] if adapt else []
        act_steps = (
            [
                EEFActionCorrectionStep(
                    correction=C, mode=mode, keys=keys, ee_step_sizes=sizes, use_latched_reference=False
                )
            ]
            if adapt
            else []
        )
        obs_pipe = observation_pipeline(*obs_steps)
        act_pipe = action_pipeline(*act_steps, *tail_steps())
        tool = []
        for _ in range(8):
            raw_obs = robot.observe()
            obs = obs_pipe(dict(raw_obs))
            x = skill_controller(mode, dict_pose(obs), goal, dt, step)
            cmd = dict(zip(keys, map(float, x), strict=True))
            if mode == "delta_lerobot":
                cmd.update(enabled=True, gripper_vel=0.0)
            out = act_pipe((cmd, raw_obs))
            executed = EE_POSE_KEYS if mode == "delta_lerobot" else keys  # EEReferenceAndDelta wrote ee.*
            robot.apply(mode, np.array([out[k] for k in executed]))
            tool.append(robot.T @ grasp)
        return tool

    skill = rollout(S, adapt=False)
    adapted = rollout(D, adapt=True)
    unadapted = rollout(D, adapt=False)
    for a, b in zip(skill, adapted, strict=True):
        np.testing.assert_allclose(b, a, atol=ATOL64)
    # and adaptation mattered: without it the tool ends elsewhere
    assert np.abs(unadapted[-1] - skill[-1]).max() > 1e-3


# ------------------------------------------------------------------------------------------------
# correction source and validation
# ------------------------------------------------------------------------------------------------


def test_missing_correction_raises_no_skill_grasp(rng) -> None:
    T = random_pose(rng)
    for source in (None, lambda: None):
        with pytest.raises(NoSkillGraspError, match="corrective transform"):
            action_pipeline(EEFActionCorrectionStep(correction=source))((pose_dict(T), {}))
        with pytest.raises(NoSkillGraspError):
            policy_action_pipeline(EEFPolicyActionCorrectionStep(correction=source))(torch.zeros(1, 7))
        with pytest.raises(NoSkillGraspError):
            observation_pipeline(VirtualEEFObservationStep(correction=source))(pose_dict(T))


def test_callable_correction_is_read_at_every_call(rng) -> None:
    _, _, C1 = random_grasps(rng)
    _, _, C2 = random_grasps(rng)
    current = {"C": None}
    step = EEFActionCorrectionStep(correction=lambda: current["C"])
    pipe = action_pipeline(step)
    T = random_pose(rng)
    with pytest.raises(NoSkillGraspError):
        pipe((pose_dict(T), {}))
    current["C"] = C1
    np.testing.assert_allclose(dict_pose(pipe((pose_dict(T), {}))), T @ C1, atol=ATOL64)
    current["C"] = torch.tensor(C2)  # a tensor is accepted too
    np.testing.assert_allclose(dict_pose(pipe((pose_dict(T), {}))), T @ C2, atol=ATOL64)
    step.set_correction(C1)
    np.testing.assert_allclose(dict_pose(pipe((pose_dict(T), {}))), T @ C1, atol=ATOL64)


def test_a_fixed_correction_is_copied(rng) -> None:
    _, _, C = random_grasps(rng)
    C_arr = C.copy()
    step = EEFActionCorrectionStep(correction=C_arr)
    C_arr[:3, 3] += 1.0
    np.testing.assert_array_equal(step.correction, C)


@pytest.mark.parametrize("bad", [np.diag([1.0, 1.0, 2.0, 1.0]), np.full((4, 4), np.nan)])
def test_non_rigid_correction_is_rejected(rng, bad) -> None:
    with pytest.raises(InvalidTransformError):
        action_pipeline(EEFActionCorrectionStep(correction=bad))((pose_dict(random_pose(rng)), {}))
    with pytest.raises(ShapeError):
        action_pipeline(EEFActionCorrectionStep(correction=np.eye(3)))((pose_dict(random_pose(rng)), {}))


@pytest.mark.parametrize("bad_value", [float("nan"), float("inf")])
def test_non_finite_actions_are_rejected(rng, bad_value) -> None:
    _, _, C = random_grasps(rng)
    T = random_pose(rng)
    pipe = action_pipeline(EEFActionCorrectionStep(correction=C))
    with pytest.raises(InvalidTransformError, match="NaN or inf"):
        pipe(({**pose_dict(T), "ee.wy": bad_value}, {}))
    with pytest.raises(InvalidTransformError, match="NaN or inf"):  # any numeric entry, not only the pose
        pipe(({**pose_dict(T), "ee.gripper_pos": bad_value}, {}))
    x = torch.zeros(2, 3, 7)
    x[1, 2, 4] = bad_value
    with pytest.raises(InvalidTransformError, match="NaN or inf"):
        policy_action_pipeline(EEFPolicyActionCorrectionStep(correction=C))(x)
    state = torch.zeros(1, 6)
    state[0, 0] = bad_value
    with pytest.raises(InvalidTransformError):
        VirtualEEFObservationStep(correction=C, state_indices=list(range(6)))(
            observation_to_transition({"observation.state": state})
        )


def test_unknown_keys_layouts_and_modes_are_rejected(rng) -> None:
    _, _, C = random_grasps(rng)
    T = random_pose(rng)
    with pytest.raises(InvalidInputError, match=r"lacks the keys \['ee.wz'\]"):
        d = pose_dict(T)
        del d["ee.wz"]
        action_pipeline(EEFActionCorrectionStep(correction=C))((d, {}))
    with pytest.raises(InvalidInputError, match="expected one of"):
        EEFActionCorrectionStep(correction=C, mode="relative")
    with pytest.raises(InvalidInputError, match="six"):
        EEFActionCorrectionStep(correction=C, keys=["ee.x", "ee.y"])
    with pytest.raises(InvalidInputError, match="six distinct"):
        EEFPolicyActionCorrectionStep(correction=C, indices=[0, 0, 1, 2, 3, 4])
    with pytest.raises(InvalidInputError, match="last dimension"):
        policy_action_pipeline(EEFPolicyActionCorrectionStep(correction=C, indices=[0, 1, 2, 3, 4, 9]))(
            torch.zeros(2, 7)
        )
    with pytest.raises(InvalidInputError, match="lack"):
        layout_indices(["ee.x", "ee.y", "ee.z", "gripper"])
    with pytest.raises(InvalidInputError, match="ee_step_sizes"):
        EEFActionCorrectionStep(correction=C, mode="delta_lerobot", ee_step_sizes={"x": 1.0})
    with pytest.raises(InvalidInputError, match=r"observation\.state"):
        VirtualEEFObservationStep(correction=C, state_indices=list(range(6)))(
            observation_to_transition({"observation.environment_state": torch.zeros(1, 6)})
        )
    # world-frame modes need the measured pose
    with pytest.raises(InvalidInputError, match="measured real EEF pose"):
        action_pipeline(EEFActionCorrectionStep(correction=C, mode="twist_world"))((pose_dict(T), {}))
    with pytest.raises(InvalidInputError, match="measured real EEF pose"):
        policy_action_pipeline(EEFPolicyActionCorrectionStep(correction=C, mode="twist_world"))(torch.zeros(6))
    # a reference whose batch does not match the actions'
    with pytest.raises(InvalidInputError, match="batch shape"):
        map_eef_actions(np.zeros((3, 6)), C, "twist_world", T_world_eef=np.stack([T, T]))
    # lerobot's own type check: a RobotAction step needs a dict
    with pytest.raises(ValueError, match="RobotAction"):
        EEFActionCorrectionStep(correction=C)(policy_action_to_transition(torch.zeros(6)))


def test_policy_tensor_delta_lerobot_latches_until_reset(rng) -> None:
    _, _, C = random_grasps(rng)
    poses = [random_pose(rng) for _ in range(3)]
    current = {"T": poses[0]}
    step = EEFPolicyActionCorrectionStep(
        correction=C, mode="delta_lerobot", eef_pose=lambda _obs: current["T"], use_latched_reference=True
    )
    pipe = policy_action_pipeline(step)
    d = rng.uniform(-0.2, 0.2, 6)
    first = pipe(torch.tensor(d)).numpy()
    current["T"] = poses[1]
    np.testing.assert_allclose(pipe(torch.tensor(d)).numpy(), first, atol=ATOL64)  # still the latched pose
    np.testing.assert_allclose(first, map_eef_actions(d, C, "delta_lerobot", poses[0]), atol=ATOL64)
    step.reset()
    np.testing.assert_allclose(
        pipe(torch.tensor(d)).numpy(), map_eef_actions(d, C, "delta_lerobot", poses[1]), atol=ATOL64
    )

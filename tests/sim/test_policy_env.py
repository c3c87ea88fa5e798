"""The tasks as Gymnasium environments (skilladapt.sim.policy_env): spaces, the demonstrator, grasps.

The demonstrator must succeed under the skill grasp, fail under a new grasp, and succeed again when
its absolute EEF targets are rewritten by the true ``C`` in the task frame (``T · C``): that is the
frame claim the LeRobot steps rely on (an absolute target adapts the same way in any fixed frame).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("gymnasium")

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.sim.policy_env import TaskEnv, expert_actions, pose_to_vec, task_frame, vec_to_pose
from skilladapt.sim.tasks import get_task


@pytest.fixture(scope="module")
def env():
    e = TaskEnv("peg_4mm", image_size=(32, 40))
    yield e
    e.close()


def run(env: TaskEnv, actions: np.ndarray) -> dict:
    info: dict = {}
    for a in actions:
        _, _, terminated, truncated, info = env.step(a)
        if terminated or truncated:
            break
    return info


def test_spaces_and_observation(env: TaskEnv) -> None:
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    assert obs["pixels"]["external"].shape == (32, 40, 3)
    assert obs["pixels"]["external"].std() > 0  # a rendered scene, not a blank buffer
    assert env.action_space.shape == (6,)
    # the measured EEF pose is reported in the task frame: the start is above the bottleneck, near it
    T_task_eef = vec_to_pose(obs["agent_pos"][:6])
    assert np.linalg.norm(T_task_eef[:3, 3]) < 0.3
    assert info["grasp_change_mm"] == pytest.approx(0.0, abs=1e-6)  # the skill grasp by default


def test_gymnasium_checker_passes() -> None:
    from gymnasium.utils.env_checker import check_env

    e = TaskEnv("peg_4mm")
    try:
        check_env(e, skip_render_check=True)
    finally:
        e.close()


def test_fixture_draws_follow_the_seed(env: TaskEnv) -> None:
    a, _ = env.reset(seed=11)
    b, _ = env.reset(seed=11)
    c, _ = env.reset(seed=12)
    np.testing.assert_array_equal(a["environment_state"], b["environment_state"])
    assert np.abs(a["environment_state"] - c["environment_state"]).max() > 1e-4


def test_expert_succeeds_under_the_skill_grasp(env: TaskEnv) -> None:
    env.reset(seed=0)
    info = run(env, expert_actions(env))
    assert info["is_success"], info


def test_new_grasp_fails_unadapted_and_succeeds_with_the_true_correction(env: TaskEnv) -> None:
    seed = 5
    env.reset(seed=seed, options={"grasp": "sampled"})
    assert env.oracle_correction()[:3, 3].any()
    info = run(env, expert_actions(env))
    assert not info["is_success"], "the unadapted demonstrator should miss the hole under a new grasp"
    D, T_fix = env.grasp, env.T_world_fixture
    env.reset(options={"grasp": D, "T_world_fixture": T_fix})
    C = env.oracle_correction()
    adapted = np.stack([pose_to_vec(vec_to_pose(a) @ C) for a in expert_actions(env)])
    info = run(env, adapted)
    assert info["is_success"], info


def test_bad_input_is_refused(env: TaskEnv) -> None:
    with pytest.raises(InvalidInputError, match="grasp must be one of"):
        env.reset(options={"grasp": "upside-down"})
    with pytest.raises(InvalidInputError, match="unknown reset options"):
        env.reset(options={"lighting": 1})
    env.reset(seed=0)
    with pytest.raises(InvalidInputError, match="6 finite numbers"):
        env.step([0.0, 0.0, np.nan, 0.0, 0.0, 0.0])
    with pytest.raises(InvalidInputError, match="6 finite numbers"):
        env.step([0.0, 0.0, 0.0])
    with pytest.raises(InvalidInputError, match="fps must divide"):
        TaskEnv("peg_4mm", fps=7)


def test_an_unsafe_jump_ends_the_episode_unsent(env: TaskEnv) -> None:
    obs, _ = env.reset(seed=0)
    before = env.robot.true_eef_pose()
    far = obs["agent_pos"][:6].astype(float) + np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0])  # 50 cm in 0.1 s
    _, _, terminated, _, info = env.step(far)
    assert terminated and not info["is_success"] and "rejected" in info
    assert np.linalg.norm(env.robot.true_eef_pose()[:3, 3] - before[:3, 3]) < 0.02
    with pytest.raises(InvalidInputError, match="episode is over"):
        env.step(far)


def test_task_frame_keeps_rotation_vectors_off_the_cut() -> None:
    task = get_task("peg_4mm")
    T = task_frame(task)
    assert se3.is_rigid(T)
    env = TaskEnv("hammer")
    try:
        env.reset(seed=0)
        acts = expert_actions(env)
    finally:
        env.close()
    assert np.linalg.norm(acts[:, 3:], axis=1).max() < np.radians(120)


def test_start_jitter_moves_the_start_within_its_bounds() -> None:
    plain = TaskEnv("peg_4mm")
    jittered = TaskEnv("peg_4mm", start_jitter=(0.01, 3.0))
    try:
        a, _ = plain.reset(seed=2)
        b, _ = jittered.reset(seed=2)
        np.testing.assert_array_equal(a["environment_state"], b["environment_state"])  # the same fixture
        d = np.abs(a["agent_pos"][:3] - b["agent_pos"][:3])
        assert d.max() > 1e-4 and np.linalg.norm(d) < 0.01 * np.sqrt(3) + 1e-3
        with pytest.raises(InvalidInputError, match="start_jitter"):
            TaskEnv("peg_4mm", start_jitter=(-0.01, 0.0))
    finally:
        plain.close()
        jittered.close()


def test_aligned_episodes_start_where_their_C_puts_the_skills_start() -> None:
    """AlignedEpisodes: ``none`` starts where the skill was taught to start, ``oracle`` with the tool at
    its path's start, an estimated C (here the exact one moved by 2 mm) at the skill's start rewritten by
    it; a refused alignment ends the episode at its first step, nothing moved."""
    from skilladapt.errors import AlignmentError, LowConfidenceError, NoSkillGraspError
    from skilladapt.sim.policy_deploy import AlignedEpisodes

    env = TaskEnv("peg_4mm")
    try:
        skill_obs, _ = env.reset(seed=5)  # the skill grasp: its start, in the task frame
        start_skill = se3.from_xyz_rotvec(skill_obs["agent_pos"][:6])
        for aligner in ("none", "oracle", lambda e: e.oracle_correction() @ se3.make(np.eye(3), [0.002, 0, 0])):
            ep = AlignedEpisodes(env, aligner)
            with pytest.raises(NoSkillGraspError):
                ep.correction()
            obs, info = ep.reset(seed=5, options={"grasp": "sampled"})
            C = ep.correction()
            real = se3.from_xyz_rotvec(obs["agent_pos"][:6])
            np.testing.assert_allclose(real, start_skill @ C, atol=3e-3)  # tracking noise of the placed arm
            if aligner == "none":
                np.testing.assert_array_equal(C, np.eye(4))
            elif aligner != "oracle":
                assert info["C_error_mm"] == pytest.approx(2.0, abs=1e-6)

        for error in (LowConfidenceError("confidence 0.1 below 0.5"), AlignmentError("the servo stopped: 0.1")):

            def refuse(e, error=error):
                raise error

            ep = AlignedEpisodes(env, refuse)
            obs, info = ep.reset(seed=5, options={"grasp": "sampled"})
            assert info["refused"].startswith(type(error).__name__) and "0.1" in info["refused"]
            # the adapter's steps run before the first step (LeRobot's rollout): they get the identity
            np.testing.assert_array_equal(ep.correction(), np.eye(4))
            _, reward, terminated, truncated, info = ep.step(np.zeros(6))
            assert terminated and not truncated and reward == 0.0 and info["is_success"] is False

        def bug(e):
            raise ZeroDivisionError("a bug, not a refusal")

        with pytest.raises(ZeroDivisionError):
            AlignedEpisodes(env, bug).reset(seed=5, options={"grasp": "sampled"})
    finally:
        env.close()
    # an env that starts as taught: the oracle still starts where its C puts the skill's start
    taught = TaskEnv("peg_4mm", start="taught")
    try:
        ep = AlignedEpisodes(taught, "oracle")
        obs, _ = ep.reset(seed=5, options={"grasp": "sampled"})
        real = se3.from_xyz_rotvec(obs["agent_pos"][:6])
        np.testing.assert_allclose(real, start_skill @ ep.correction(), atol=3e-3)
    finally:
        taught.close()


def test_registered_with_gymnasium_and_a_taught_start() -> None:
    import gymnasium as gym

    from skilladapt.sim.policy_env import register_envs

    register_envs()
    register_envs()  # idempotent
    env = gym.make("skilladapt/peg_4mm", start="taught", grasp="sampled")
    try:
        inner = env.unwrapped
        assert isinstance(inner, TaskEnv) and inner.task.name == "peg_4mm"
        obs, _ = env.reset(seed=5)
        skill = TaskEnv("peg_4mm")
        try:
            skill_obs, _ = skill.reset(seed=5)
        finally:
            skill.close()
        # unadapted: the arm starts where the skill was taught to start, whatever the grasp
        np.testing.assert_allclose(obs["agent_pos"][:6], skill_obs["agent_pos"][:6], atol=3e-3)
        assert inner.oracle_correction()[:3, 3].any()
    finally:
        env.close()
    with pytest.raises(InvalidInputError, match="start"):
        TaskEnv("peg_4mm", start="elsewhere")

"""Record -> train -> evaluate on a tiny budget, with LeRobot's own dataset API and training entry point.

``skilladapt record`` writes a LeRobotDataset v3 of the scripted peg insertion; LeRobot's loader reads it
back (features, fps, episodes, the task's instruction, frames equal to what the demonstrator did);
``lerobot-train`` trains the committed state-only ACT config on it for a few steps; ``skilladapt
eval-policy`` runs the checkpoint through the adapter with the oracle's C. The numbers of a real run are
in docs/results/lerobot.md; this checks the artefacts are what LeRobot expects.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("lerobot.datasets.lerobot_dataset")
pytest.importorskip("skilladapt.sim.policy_env")

from lerobot.datasets.lerobot_dataset import LeRobotDataset

from skilladapt.cli import main as cli
from skilladapt.integrations.lerobot.record import ACTION_NAMES, SIDECAR, STATE_NAMES

CONFIG = Path(__file__).resolve().parents[2] / "integrations" / "lerobot" / "configs" / "act_state.json"
REPO = "skilladapt/peg_4mm"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("ds") / "peg"
    args = ["record", "--task", "peg_4mm", "--episodes", "2", "--out", str(root), "--image-size", "24", "32"]
    assert cli(args) == 0
    return root


def test_the_dataset_loads_with_lerobots_loader(dataset: Path) -> None:
    ds = LeRobotDataset(REPO, root=dataset)
    info = json.loads((dataset / "meta" / "info.json").read_text())
    assert info["codebase_version"].startswith("v3"), info["codebase_version"]
    assert ds.meta.total_episodes == 2 and ds.fps == 10 and len(ds) == ds.meta.total_frames > 20
    assert ds.meta.features["observation.state"]["names"] == list(STATE_NAMES)
    assert ds.meta.features["action"]["names"] == list(ACTION_NAMES)
    assert ds.meta.features["observation.images.external"]["shape"] == [24, 32, 3] or tuple(
        ds.meta.features["observation.images.external"]["shape"]
    ) == (24, 32, 3)
    assert list(ds.meta.tasks.index) == ["insert the 30 mm square peg into a hole with 4 mm clearance per side"]
    first, last = ds[0], ds[len(ds) - 1]
    assert first["observation.images.external"].shape == (3, 24, 32)
    assert int(last["episode_index"]) == 1 and first["task"] == last["task"]
    # the recorded action is the demonstrator's next EEF target: the state follows it one step later
    a0 = first["action"].numpy()
    s1 = ds[1]["observation.state"].numpy()[:6]
    assert np.abs(a0[:3] - s1[:3]).max() < 0.01
    assert ds.meta.stats["action"]["std"].min() >= 0


def test_a_second_call_resumes_the_dataset(dataset: Path) -> None:
    before = json.loads((dataset / SIDECAR).read_text())
    assert (
        cli(["record", "--task", "peg_4mm", "--episodes", "3", "--out", str(dataset), "--image-size", "24", "32"]) == 0
    )
    ds = LeRobotDataset(REPO, root=dataset)
    assert ds.meta.total_episodes == 3
    after = json.loads((dataset / SIDECAR).read_text())
    assert after["attempts"] == before["attempts"] + 1


@pytest.fixture(scope="module")
def trained(dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A checkpoint of the committed config, trained by ``lerobot-train`` for two steps."""
    out = tmp_path_factory.mktemp("train") / "act"
    train = Path(sys.executable).with_name("lerobot-train")
    cmd = [
        str(train),
        f"--config_path={CONFIG}",
        f"--dataset.root={dataset}",
        f"--output_dir={out}",
        "--steps=2",
        "--batch_size=4",
        "--save_freq=2",
        "--log_freq=1",
        "--policy.dim_model=32",
        "--policy.n_heads=2",
        "--policy.dim_feedforward=64",
    ]
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "WANDB_MODE": "disabled"}
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return out / "checkpoints" / "last" / "pretrained_model"


def test_lerobot_train_writes_a_state_only_policy(trained: Path) -> None:
    for name in ("config.json", "model.safetensors", "policy_preprocessor.json", "policy_postprocessor.json"):
        assert (trained / name).is_file(), name
    cfg = json.loads((trained / "config.json").read_text())
    assert set(cfg["input_features"]) == {"observation.state", "observation.environment_state"}
    assert cfg["output_features"]["action"]["shape"] == [6]


def test_eval_policy_runs_the_checkpoint_through_the_adapter(trained: Path, tmp_path: Path) -> None:
    result = tmp_path / "eval.json"
    args = [
        "eval-policy", "--policy", str(trained), "--task", "peg_4mm", "--aligner", "oracle",
        "--grasp", "sampled", "--episodes", "1", "--split", "tune", "--out", str(result),
    ]  # fmt: skip
    assert cli(args) == 0
    rec = json.loads(result.read_text())
    assert rec["summary"]["episodes"] == 1 and rec["summary"]["aligner"] == "oracle"
    ep = rec["episodes"][0]
    assert ep["C_error_mm"] == pytest.approx(0.0, abs=1e-6) and ep["grasp_change_deg"] > 0
    assert isinstance(ep["success"], bool)


def test_lerobots_own_eval_loop_runs_the_adapted_pipelines(trained: Path) -> None:
    """``lerobot.scripts.lerobot_eval.eval_policy`` (what ``lerobot-eval`` calls) on a vector of TaskEnv,
    with the pipelines ``adapt_policy`` built: LeRobot's loop needs nothing else."""
    import gymnasium as gym
    from lerobot.processor import PolicyProcessorPipeline
    from lerobot.scripts.lerobot_eval import eval_policy

    from skilladapt.integrations.lerobot import adapt_policy
    from skilladapt.sim.policy_cli import load_lerobot_policy
    from skilladapt.sim.policy_env import TaskEnv

    probe = TaskEnv("peg_4mm")
    probe.reset(seed=4, options={"grasp": "sampled"})
    D, C = probe.grasp, probe.oracle_correction()
    probe.close()
    policy, pre, post = load_lerobot_policy(trained)
    adapted = adapt_policy(policy, pre, post, correction=C, state_indices=range(6), action_indices=range(6))
    vec = gym.vector.SyncVectorEnv([lambda: TaskEnv("peg_4mm", grasp=D)])
    identity = PolicyProcessorPipeline(steps=[])
    try:
        info = eval_policy(
            vec, adapted.policy, identity, identity, adapted.preprocessor, adapted.postprocessor, n_episodes=1,
            start_seed=0,
        )  # fmt: skip
    finally:
        vec.close()
    assert info["aggregated"]["pc_success"] in (0.0, 100.0)
    assert len(info["per_episode"]) == 1


def test_the_env_config_puts_the_adapter_around_the_policy() -> None:
    """``--env.type=skilladapt`` (``skilladapt.sim.lerobot_env``): with the oracle, the environment
    pre-processor shows the policy the virtual EEF, which at an episode's start is where the skill grasp's
    episode (same seed: same fixture) starts; the post-processor maps a target back as ``T · C``."""
    import torch
    from lerobot.envs.configs import EnvConfig
    from lerobot.envs.utils import preprocess_observation

    from skilladapt.errors import InvalidInputError
    from skilladapt.geometry import se3
    from skilladapt.sim.lerobot_env.config import SkillAdaptEnvConfig
    from skilladapt.sim.policy_env import TaskEnv

    assert EnvConfig.get_choice_class("skilladapt") is SkillAdaptEnvConfig
    cfg = SkillAdaptEnvConfig(task="peg_4mm", grasp="sampled", aligner="oracle")
    with pytest.raises(InvalidInputError, match="batch_size=1"):
        cfg.create_envs(n_envs=2)
    vec = cfg.create_envs(n_envs=1)["skilladapt"][0]
    skill = TaskEnv("peg_4mm")
    try:
        obs, _ = vec.reset(seed=[11])
        env_pre, env_post = cfg.get_env_processors()
        batch = env_pre(preprocess_observation(obs))
        virtual = batch["observation.state"][0, :6].double().numpy()
        obs_skill, _ = skill.reset(seed=11)
        np.testing.assert_allclose(virtual, obs_skill["agent_pos"][:6], atol=2e-3)
        real = np.asarray(obs["agent_pos"][0, :6], float)
        assert np.linalg.norm(real[:3] - virtual[:3]) > 1e-3  # the grasp differs: the real state is elsewhere
        C = cfg._envs[0].correction()
        T = se3.from_xyz_rotvec(virtual)
        out = env_post({"action": torch.tensor(virtual[None], dtype=torch.float32)})["action"][0].double().numpy()
        np.testing.assert_allclose(se3.from_xyz_rotvec(out), T @ C, atol=1e-5)
    finally:
        vec.close()
        skill.close()
    none_pre, none_post = SkillAdaptEnvConfig(task="peg_4mm", aligner="none").get_env_processors()
    assert len(none_pre.steps) == 0 and len(none_post.steps) == 0
    with pytest.raises(InvalidInputError, match="aligner"):
        SkillAdaptEnvConfig(task="peg_4mm", aligner="magic")


def test_lerobot_eval_builds_the_env_through_the_plugin(trained: Path, tmp_path: Path) -> None:
    """LeRobot's own CLI, ``lerobot-eval``, finds the env config through ``--env.discover_packages_path``
    and runs the checkpoint under a new grasp with the adapter's steps (the oracle's C)."""
    out = tmp_path / "eval"
    cmd = [
        str(Path(sys.executable).with_name("lerobot-eval")),
        f"--policy.path={trained}",
        "--policy.device=cpu",
        "--env.discover_packages_path=skilladapt.sim.lerobot_env",
        "--env.type=skilladapt",
        "--env.task=peg_4mm",
        "--env.grasp=sampled",
        "--env.aligner=oracle",
        "--eval.n_episodes=1",
        "--eval.batch_size=1",
        f"--output_dir={out}",
    ]
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "WANDB_MODE": "disabled"}
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    info = json.loads((out / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1
    assert info["overall"]["pc_success"] in (0.0, 100.0)

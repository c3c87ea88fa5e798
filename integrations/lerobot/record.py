"""Recording demonstrations as a LeRobot dataset (v3), through LeRobot's own ``LeRobotDataset`` API.

:func:`record_episodes` runs a demonstrator in a Gymnasium environment whose observations are
``{"agent_pos", "environment_state", ["pixels": {camera: image}]}`` and whose actions are EEF
targets ``[x, y, z, wx, wy, wz]`` (the layout of :class:`skilladapt.sim.policy_env.TaskEnv`; any
environment with it will do), and writes each episode with ``LeRobotDataset.add_frame`` /
``save_episode``:

=================================  ==============================================================
``observation.state``              the measured EEF pose and the gripper (:data:`STATE_NAMES`)
``observation.environment_state``  what the policy may know of the fixture (:data:`ENV_STATE_NAMES`)
``observation.images.<camera>``    each camera's image (``image`` features, stored as PNG frames)
``action``                         the demonstrator's EEF target (:data:`ACTION_NAMES`)
=================================  ==============================================================

The action recorded is the demonstrator's; the one executed has a little noise added
(:class:`DemoNoise`, fresh every step), so the states a policy learns from include small departures
from the path and the actions that lead back to it. Only episodes the environment judges successful
(``info["is_success"]`` at the end) are kept, unless ``keep_failures``.

Nothing recorded is lost to an interruption: every episode is saved as it ends; the dataset is
finalised in a ``finally`` (its parquet footers written) and a later call with the same ``root``
resumes it (``LeRobotDataset.resume``), continuing the demonstrator's seed sequence where it stopped
(``meta/skilladapt_record.json``).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from skilladapt.errors import InvalidInputError
from skilladapt.integrations.lerobot.mapping import EE_POSE_KEYS
from skilladapt.io import atomic_write_json

#: ``observation.state``: the EEF pose (LeRobot's ``ee.*`` names) and the gripper
STATE_NAMES: tuple[str, ...] = (*EE_POSE_KEYS, "ee.gripper_pos")
#: ``observation.environment_state``: the fixture's offset from its nominal pose
ENV_STATE_NAMES: tuple[str, ...] = ("fixture.dx", "fixture.dy", "fixture.dyaw")
#: ``action``: the EEF target
ACTION_NAMES: tuple[str, ...] = EE_POSE_KEYS
#: the recorder's own notes beside LeRobot's metadata (the seed sequence, for a resume)
SIDECAR = "meta/skilladapt_record.json"


@dataclass(frozen=True)
class DemoNoise:
    """Gaussian noise added to each executed action (not to the recorded one): ``translation_m`` on
    x, y, z and ``rotation_rad`` on the rotation vector, standard deviations."""

    translation_m: float = 0.0005
    rotation_rad: float = float(np.radians(0.2))

    def __post_init__(self) -> None:
        if (
            not (np.isfinite(self.translation_m) and np.isfinite(self.rotation_rad))
            or min(self.translation_m, self.rotation_rad) < 0
        ):
            raise InvalidInputError(f"demonstration noise must be finite and non-negative; got {self}")

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        return np.concatenate([rng.normal(0.0, self.translation_m, 3), rng.normal(0.0, self.rotation_rad, 3)])


@dataclass
class RecordReport:
    """What :func:`record_episodes` did: episodes in the dataset, attempts made, attempts discarded."""

    root: str
    episodes: int
    frames: int
    attempts: int
    discarded: int
    seconds: float
    notes: dict[str, Any] = field(default_factory=dict)


def dataset_features(observation_space: Any, action_dim: int = 6) -> dict[str, dict[str, Any]]:
    """LeRobot's feature dict for an environment with the layout of the module docstring."""
    spaces = getattr(observation_space, "spaces", None)
    if spaces is None or "agent_pos" not in spaces or "environment_state" not in spaces:
        raise InvalidInputError(
            "the environment's observation space must be a Dict with 'agent_pos' and 'environment_state' "
            f"(and optionally 'pixels'); got {observation_space!r}"
        )
    n_state, n_env = int(spaces["agent_pos"].shape[0]), int(spaces["environment_state"].shape[0])
    if n_state != len(STATE_NAMES) or n_env != len(ENV_STATE_NAMES) or action_dim != len(ACTION_NAMES):
        raise InvalidInputError(
            f"expected agent_pos {len(STATE_NAMES)}, environment_state {len(ENV_STATE_NAMES)} and actions of "
            f"{len(ACTION_NAMES)}; got {n_state}, {n_env}, {action_dim}"
        )
    features: dict[str, dict[str, Any]] = {
        "observation.state": {"dtype": "float32", "shape": (n_state,), "names": list(STATE_NAMES)},
        "observation.environment_state": {"dtype": "float32", "shape": (n_env,), "names": list(ENV_STATE_NAMES)},
        "action": {"dtype": "float32", "shape": (action_dim,), "names": list(ACTION_NAMES)},
    }
    pixels = spaces.get("pixels")
    for cam, space in (getattr(pixels, "spaces", None) or {}).items():
        features[f"observation.images.{cam}"] = {
            "dtype": "image",
            "shape": tuple(int(s) for s in space.shape),
            "names": ["height", "width", "channels"],
        }
    return features


def frame_from_observation(obs: dict[str, Any], action: np.ndarray, task: str) -> dict[str, Any]:
    """One ``add_frame`` dict from an environment observation and the action taken in it."""
    frame: dict[str, Any] = {
        "observation.state": np.asarray(obs["agent_pos"], np.float32),
        "observation.environment_state": np.asarray(obs["environment_state"], np.float32),
        "action": np.asarray(action, np.float32),
        "task": task,
    }
    for cam, img in (obs.get("pixels") or {}).items():
        frame[f"observation.images.{cam}"] = np.asarray(img, np.uint8)
    return frame


def attempt_seed(seed: int, attempt: int) -> int:
    """The environment seed of the ``attempt``-th demonstration of a recording seeded ``seed``."""
    return int(np.random.SeedSequence([int(seed), int(attempt)]).generate_state(1)[0])


def _lerobot_dataset() -> Any:
    try:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
    except ImportError as exc:
        raise ImportError(
            "recording a LeRobot dataset needs lerobot 0.6 with its dataset extra (Python >= 3.12): "
            "`pip install 'skilladapt[lerobot]'`, or run scripts/lerobot_env.sh and use the python it prints. "
            f"Original error: {exc}"
        ) from exc
    return LeRobotDataset


def record_episodes(
    env: Any,
    expert: Callable[[Any], np.ndarray],
    *,
    episodes: int,
    root: str | Path,
    repo_id: str,
    task: str,
    seed: int = 0,
    noise: DemoNoise | None = None,
    keep_failures: bool = False,
    max_attempts: int | None = None,
    robot_type: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> RecordReport:
    """Record until the dataset at ``root`` holds ``episodes`` episodes (see the module docstring).

    ``expert(env)`` gives the actions ``(T, 6)`` of the episode just reset; ``task`` is the
    episode's language instruction (LeRobot's ``task``); ``max_attempts`` (default ``3 * episodes``)
    bounds the attempts of this call.
    """
    import time

    if int(episodes) < 1:
        raise InvalidInputError(f"episodes must be at least 1; got {episodes}")
    if not task:
        raise InvalidInputError("task (the episodes' instruction) must be a non-empty string")
    LeRobotDataset = _lerobot_dataset()
    noise = DemoNoise() if noise is None else noise
    root = Path(root)
    fps = int(getattr(env, "fps", 0) or env.metadata.get("render_fps", 0))
    if fps <= 0:
        raise InvalidInputError("the environment must state its rate (env.fps or metadata['render_fps'])")
    features = dataset_features(env.observation_space, int(env.action_space.shape[0]))
    sidecar = root / SIDECAR
    if (root / "meta" / "info.json").exists():
        ds = LeRobotDataset.resume(repo_id, root=root)
        if ds.meta.fps != fps or set(features) - set(ds.meta.features):
            raise InvalidInputError(
                f"{root} holds a dataset of another layout (fps {ds.meta.fps}, features {sorted(ds.meta.features)}); "
                f"this recording has fps {fps} and {sorted(features)}: choose another --out"
            )
        state = json.loads(sidecar.read_text()) if sidecar.exists() else {}
        attempts = int(state.get("attempts", ds.meta.total_episodes))
        discarded = int(state.get("discarded", 0))
    elif root.exists() and any(root.iterdir()):
        raise InvalidInputError(f"{root} exists and is not a LeRobot dataset: choose an empty or new folder")
    else:
        ds = LeRobotDataset.create(repo_id, fps, features, root=root, robot_type=robot_type, use_videos=False)
        attempts, discarded = 0, 0
    have = int(ds.meta.total_episodes)
    budget = 3 * int(episodes) if max_attempts is None else int(max_attempts)
    rng = np.random.default_rng([int(seed), 0x7E5])
    t0 = time.perf_counter()
    made = 0
    try:
        while have < episodes and made < budget:
            obs, info = env.reset(seed=attempt_seed(seed, attempts))
            attempts += 1
            made += 1
            actions = np.asarray(expert(env), float)
            info = {"is_success": False}
            for a in actions:
                ds.add_frame(frame_from_observation(obs, a, task))
                obs, _, terminated, truncated, info = env.step(a + noise.sample(rng))
                if terminated or truncated:
                    break
            if bool(info.get("is_success")) or keep_failures:
                ds.save_episode()
                have += 1
            else:
                ds.clear_episode_buffer()
                discarded += 1
            atomic_write_json(
                sidecar, {"seed": int(seed), "attempts": attempts, "discarded": discarded, "noise": asdict(noise)}
            )
            if progress is not None:
                progress(f"episode {have}/{episodes} (attempt {attempts}, {discarded} discarded)")
    finally:
        ds.finalize()
    return RecordReport(
        str(root),
        have,
        int(ds.meta.total_frames),
        attempts,
        discarded,
        time.perf_counter() - t0,
        {"fps": fps, "features": sorted(features)},
    )


__all__ = [
    "ACTION_NAMES",
    "ENV_STATE_NAMES",
    "SIDECAR",
    "STATE_NAMES",
    "DemoNoise",
    "RecordReport",
    "attempt_seed",
    "dataset_features",
    "frame_from_observation",
    "record_episodes",
]

"""The ``skilladapt`` LeRobot environment config (see :mod:`skilladapt.sim.lerobot_env`); importing this
module registers it with LeRobot's ``EnvConfig`` registry and the tasks with Gymnasium. Needs LeRobot."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.processor import PolicyProcessorPipeline
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE

from skilladapt.errors import InvalidInputError
from skilladapt.sim.policy_cli import ALIGNERS
from skilladapt.sim.policy_deploy import AlignedEpisodes, LearnedCorrection
from skilladapt.sim.policy_env import CAMERA_KEY, DEFAULT_FPS, GRASP_CHOICES, GYM_NAMESPACE, TaskEnv, register_envs

#: the name of the config (``--env.type``)
ENV_TYPE = "skilladapt"


def _features() -> dict[str, PolicyFeature]:
    return {
        ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(6,)),
        "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(7,)),
        "environment_state": PolicyFeature(type=FeatureType.ENV, shape=(3,)),
    }


def _features_map() -> dict[str, str]:
    return {
        ACTION: ACTION,
        "agent_pos": OBS_STATE,
        "environment_state": OBS_ENV_STATE,
        f"pixels/{CAMERA_KEY}": f"{OBS_IMAGES}.{CAMERA_KEY}",
    }


def _returning(env: AlignedEpisodes) -> Callable[[], AlignedEpisodes]:
    """An env factory (what a vector env takes) that returns ``env``."""
    return lambda: env


@EnvConfig.register_subclass(ENV_TYPE)
@dataclass
class SkillAdaptEnvConfig(EnvConfig):
    """A simulated task for LeRobot's tools (module docstring). ``image_height``/``image_width`` > 0 add
    the external camera (``observation.images.external``); ``seed`` seeds the arm's noise streams and
    the deployment lighting."""

    task: str | None = "peg_4mm"
    fps: int = DEFAULT_FPS
    grasp: str = "skill"
    aligner: str = "none"
    modality: str = "depth"
    models: str | None = None
    preset: str = "default"
    artifacts: str | None = None
    min_confidence: float | None = None
    image_height: int = 0
    image_width: int = 0
    seed: int = 0
    features: dict[str, PolicyFeature] = field(default_factory=_features)
    features_map: dict[str, str] = field(default_factory=_features_map)

    def __post_init__(self) -> None:
        from skilladapt.sim.tasks import get_task

        get_task(str(self.task))  # a typed error naming the tasks
        if self.grasp not in GRASP_CHOICES:
            raise InvalidInputError(f"env.grasp must be one of {GRASP_CHOICES}; got {self.grasp!r}")
        if self.aligner not in ALIGNERS:
            raise InvalidInputError(f"env.aligner must be one of {ALIGNERS}; got {self.aligner!r}")
        if (self.image_height > 0) != (self.image_width > 0):
            raise InvalidInputError(
                "give both env.image_height and env.image_width (or neither); "
                f"got {self.image_height}x{self.image_width}"
            )
        if self.image_height > 0:
            self.features[f"pixels/{CAMERA_KEY}"] = PolicyFeature(
                type=FeatureType.VISUAL, shape=(self.image_height, self.image_width, 3)
            )

    @property
    def package_name(self) -> str:  # what LeRobot imports when the gym id is not registered yet
        return __name__

    @property
    def gym_id(self) -> str:
        return f"{GYM_NAMESPACE}/{self.task}"

    @property
    def gym_kwargs(self) -> dict[str, Any]:
        size = (self.image_height, self.image_width) if self.image_height > 0 else None
        return {"grasp": self.grasp, "fps": self.fps, "image_size": size, "seed": self.seed}

    def make_one(self) -> AlignedEpisodes:
        """One environment: the task under a deployment lighting (drawn from ``seed``, unlike the
        collection's, as ``skilladapt eval-policy`` runs it), its episodes under this config's aligner."""
        from pathlib import Path

        from skilladapt.sim.lighting import deployment_scene
        from skilladapt.sim.scene import SceneConfig
        from skilladapt.sim.tasks import get_task

        scene = deployment_scene(SceneConfig(control_dt=get_task(str(self.task)).dt), int(self.seed))
        env = TaskEnv(str(self.task), scene=scene, **self.gym_kwargs)
        aligner: Any = self.aligner
        if self.aligner == "learned":
            aligner = LearnedCorrection(
                env,
                modality=self.modality,
                models=None if self.models is None else Path(self.models),
                preset=self.preset,
                artifacts=None if self.artifacts is None else Path(self.artifacts),
                min_confidence=self.min_confidence,
                seed=self.seed,
            )
        return AlignedEpisodes(env, aligner)

    def create_envs(self, n_envs: int, use_async_envs: bool = False) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        if self.aligner != "none" and n_envs != 1:
            raise InvalidInputError(
                f"env.aligner={self.aligner} runs one environment at a time (each episode has its own C); "
                f"got a batch of {n_envs}: pass --eval.batch_size=1"
            )
        envs = [self.make_one() for _ in range(n_envs)]
        object.__setattr__(self, "_envs", envs)
        vec = gym.vector.SyncVectorEnv([_returning(e) for e in envs])
        return {ENV_TYPE: {0: vec}}

    def get_env_processors(self) -> tuple[PolicyProcessorPipeline, PolicyProcessorPipeline]:
        """The adapter's steps around the policy (none for ``aligner=none``): the virtual EEF state in,
        the EEF targets out, ``C`` read from the episode."""
        if self.aligner == "none":
            return PolicyProcessorPipeline(steps=[]), PolicyProcessorPipeline(steps=[])
        from skilladapt.integrations.lerobot import EEFPolicyActionCorrectionStep, VirtualEEFObservationStep

        envs = getattr(self, "_envs", None)
        if not envs:
            raise InvalidInputError("create the environments (create_envs) before their processors")
        source = envs[0].correction
        return (
            PolicyProcessorPipeline(steps=[VirtualEEFObservationStep(correction=source, state_indices=list(range(6)))]),
            PolicyProcessorPipeline(steps=[EEFPolicyActionCorrectionStep(correction=source, indices=list(range(6)))]),
        )


register_envs()

__all__ = ["ENV_TYPE", "SkillAdaptEnvConfig"]

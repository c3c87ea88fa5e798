"""A policy's episodes deployed under a correction: align the grasp, start where ``C`` says, adapt.

:class:`AlignedEpisodes` wraps a :class:`~skilladapt.sim.policy_env.TaskEnv`. Every episode, once the
env has drawn its fixture and its grasp, the wrapper gets the episode's ``C`` from its ``aligner``:

* ``"none"``: no adaptation, ``C = I``; the arm starts where the skill was taught to start;
* ``"oracle"``: the simulator's exact ``C`` (the ceiling; ground truth, for scoring only);
* a callable ``env -> C`` (:class:`LearnedCorrection`: the method, through the Robot / Camera
  protocols only). It may move the arm (an alignment does); an alignment that fails as alignments do
  (:data:`REFUSALS`: too little confidence, a servo that stopped, a pose out of reach, a segmentation
  that failed, a correction the safety checks refuse) makes the episode a **refused** one: nothing
  moves, the first step ends it as a failure (``info["refused"]``, the error's type first). Any other
  error is a bug and propagates.

The episode then starts at the skill's first EEF pose rewritten by that ``C`` (``TaskEnv``'s
``start_correction``): a deployer puts the arm where the ``C`` it believes in says the skill starts,
so the tool starts off the path by the ``C``'s error, as on a real rig. :meth:`AlignedEpisodes.correction`
is the episode's ``C``, the correction source of the adapter's LeRobot steps
(:func:`~skilladapt.integrations.lerobot.adapt_policy`); in a refused episode it is the identity, so
that the steps (which LeRobot's rollout runs before the first ``step``) let that step end the
episode. ``info`` carries ``C_error_mm`` / ``C_error_deg`` (against the exact ``C``: scoring only)
and ``refused``.

``skilladapt eval-policy`` and LeRobot's ``lerobot-eval`` (through :mod:`skilladapt.sim.lerobot_env`)
both run their episodes through it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from skilladapt.errors import (
    AlignmentError,
    InvalidInputError,
    LowConfidenceError,
    NoSkillGraspError,
    SegmentationQualityError,
    UnreachablePoseError,
    UnsafeCommandError,
)
from skilladapt.geometry import se3
from skilladapt.types import F64

#: what an alignment raises when it fails as alignments do: the episode is refused, the run goes on
REFUSALS = (LowConfidenceError, AlignmentError, UnreachablePoseError, SegmentationQualityError, UnsafeCommandError)


class LearnedCorrection:
    """The method's ``C`` for each episode of ``env``: a :class:`~skilladapt.GraspAdapter` holding the
    object's learned aligner (``models``: a trained model folder; default: trained on first use under
    ``artifacts``) aligns the skill grasp once (on the first call, in that episode's scene) and each
    deployment grasp as it comes. The camera is the scene's external one, ``modality`` streams;
    ``min_confidence``: the adapter's gate (``None``: its default; ``0``: every alignment used)."""

    def __init__(
        self,
        env: Any,
        *,
        modality: str = "depth",
        models: Path | None = None,
        preset: str = "default",
        artifacts: Path | None = None,
        min_confidence: float | None = None,
        seed: int = 0,
    ) -> None:
        self.env = env
        self.modality, self.models, self.preset = modality, models, preset
        self.artifacts, self.min_confidence, self.seed = artifacts, min_confidence, int(seed)
        self.object = env.task.object_name
        self.skill = env.task.name
        self.adapter: Any = None

    def _setup(self) -> None:
        from skilladapt import GraspAdapter
        from skilladapt.learning.pipeline import load_aligner
        from skilladapt.sim.camera import SimCamera, stream_seed
        from skilladapt.sim.learning import DEFAULT_ROOT, ensure_models
        from skilladapt.sim.proxies import protocol_rig

        env, task = self.env, self.env.task
        models = self.models or ensure_models(
            task.object_name, self.modality, preset=self.preset, root=self.artifacts or DEFAULT_ROOT
        )
        camera = SimCamera(env.world, self.modality, seed=stream_seed("eval-policy", task.name, self.seed))
        self.robot, self.camera = protocol_rig(env.robot, camera)
        aligners = {self.object: load_aligner(models)}
        mc = self.min_confidence
        adapter = GraspAdapter(aligners) if mc is None else GraspAdapter(aligners, min_confidence=float(mc))
        self._hold(task.skill_grasp)
        # kept only once the skill grasp is aligned: a refusal here refuses this episode, the next tries again
        adapter.record_skill_grasp(self.skill, self.object, self.robot, self.camera)
        self.adapter = adapter

    def _hold(self, grasp: Any) -> None:
        env = self.env
        w = env.world
        w.reset()
        env.task.place_fixture(w.model, w.data, env.T_world_fixture)
        w.set_grasp(grasp)
        env.robot.teleport_eef_to(w.T_world_ref)

    def __call__(self, env: Any) -> F64:
        """Align the grasp the env's episode holds; its ``C`` (one of :data:`REFUSALS` when refused). The
        gate is the adapter's confidence gate (``min_confidence``), not its trained-range check."""
        if env is not self.env:
            raise InvalidInputError("a LearnedCorrection aligns in the environment it was built for")
        if self.adapter is None:
            self._setup()
        self._hold(env.grasp)
        self.adapter.deploy(self.object, self.robot, self.camera)
        return np.asarray(self.adapter.correction(self.skill).C_eef, float)


class AlignedEpisodes(gym.Wrapper):
    """A :class:`~skilladapt.sim.policy_env.TaskEnv` whose episodes run under a correction (module docstring)."""

    def __init__(self, env: Any, aligner: str | Callable[[Any], F64] = "oracle") -> None:
        super().__init__(env)
        if isinstance(aligner, str) and aligner not in ("none", "oracle"):
            raise InvalidInputError(f"aligner is 'none', 'oracle' or a callable env -> C; got {aligner!r}")
        if not isinstance(aligner, str) and not callable(aligner):
            raise InvalidInputError(f"aligner is 'none', 'oracle' or a callable env -> C; got {aligner!r}")
        self.aligner = aligner
        self._C: F64 | None = None
        self.refused: str | None = None
        self._last_obs: Any = None

    def correction(self) -> F64:
        """The episode's ``C`` (a correction source for the adapter's steps); the identity in a refused
        episode, whose first step ends it before any action is executed."""
        if self.refused is not None:
            return np.eye(4)
        if self._C is None:
            raise NoSkillGraspError(
                "no correction for this episode: reset() the environment first"
                + (f" (its alignment was refused: {self.refused})" if self.refused else "")
            )
        return self._C

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        env: Any = self.env.unwrapped
        options = dict(options or {})
        if self.aligner == "none":
            options["start_correction"] = np.eye(4)
        self._C, self.refused = None, None  # nothing of the last episode survives a failed reset
        obs, info = self.env.reset(seed=seed, options=options)
        align = self.aligner
        C: F64 | None
        if align == "none":
            C = np.eye(4)
        elif align == "oracle" or isinstance(align, str):
            C = env.oracle_correction()
            if getattr(env, "start", "adapted") != "adapted":  # a TaskEnv(start="taught"): start where C says
                obs, info = self.env.reset(
                    options={"grasp": env.grasp, "T_world_fixture": env.T_world_fixture, "start_correction": C}
                )
        else:
            try:
                C = se3.check_rigid(np.asarray(align(env), float), "the aligner's C")
            except REFUSALS as exc:
                self.refused = f"{type(exc).__name__}: {exc}"
                C = None
            if C is not None:  # the alignment moved the arm: the episode again, from the start this C gives
                obs, info = self.env.reset(
                    options={"grasp": env.grasp, "T_world_fixture": env.T_world_fixture, "start_correction": C}
                )
        self._C = C
        info = dict(info)
        if self.refused is not None:
            info["refused"] = self.refused[:200]
        elif C is not None and self.aligner != "none":
            from skilladapt.geometry.metrics import pose_errors

            e = pose_errors(C, env.oracle_correction())
            info["C_error_mm"] = float(e.translation_mm[0])
            info["C_error_deg"] = float(e.angle_deg[0])
        self._last_obs = obs
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        if self.refused is not None:  # nothing moves: the episode ends, a failure
            inner: Any = self.env.unwrapped
            info = {**inner._info(), "is_success": False, "refused": self.refused[:200]}
            return self._last_obs, 0.0, True, False, info
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, float(reward), bool(terminated), bool(truncated), dict(info)

    @property
    def task_description(self) -> str:  # what LeRobot's evaluation loop reads through the vector env
        inner: Any = self.env.unwrapped
        return str(inner.task_description)

    @property
    def _max_episode_steps(self) -> int:
        inner: Any = self.env.unwrapped
        return int(inner.max_steps)


__all__ = ["REFUSALS", "AlignedEpisodes", "LearnedCorrection"]

"""Scripted demonstrations: a task's tool path, recorded as EEF skills under a skill grasp.

For a task, a skill grasp ``S_eef_obj`` and a fixture pose, the demonstrated EEF trajectory is
``T_world_eef(t) = T_world_obj(t) · S_eef_obj⁻¹`` (the tool follows :meth:`Task.tool_path`). It is
recorded two ways (:mod:`skilladapt.adaptation.skills`):

* as a :class:`~skilladapt.adaptation.skills.PoseTrajectory` of the whole path (how the paper scripts the
  peg insertions);
* DOME-style: an approach that may use the fixture pose (DOME servoes to the target with its wrist
  camera), then a :class:`~skilladapt.adaptation.skills.DomeSkill` — the bottleneck pose (first pose of the
  interaction) and the body-frame twists that replay the interaction
  (``TwistSequence.from_world_poses``).

:meth:`ScriptedDemo.eef_poses` gives the poses to command for a replay, adapted by a corrective
transform ``C`` when one is given (``adapt(skill, C)``): the approach poses become ``T · C`` and the
interaction is the adapted DOME skill (or the adapted pose trajectory).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from skilladapt.adaptation.skills import DomeSkill, PoseTrajectory, TwistSequence, adapt
from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.sim.tasks.base import Task
from skilladapt.types import F64


def eef_path(task: Task, T_world_fixture: ArrayLike, grasp: ArrayLike) -> F64:
    """``T_world_eef(t) = T_world_obj(t) · grasp⁻¹`` ``(N, 4, 4)`` for the task's tool path."""
    G = se3.check_rigid(grasp, "grasp (T_eef_obj)")
    return task.tool_path(se3.check_rigid(T_world_fixture, "T_world_fixture")) @ se3.inverse(G)


@dataclass(frozen=True)
class ScriptedDemo:
    """One scripted demonstration of ``task`` under ``skill_grasp`` at ``T_world_fixture``."""

    task_name: str
    T_world_fixture: F64
    skill_grasp: F64
    #: the whole demonstrated EEF path (approach + interaction)
    trajectory: PoseTrajectory
    #: EEF poses of the approach, ending at the bottleneck (inclusive)
    approach: PoseTrajectory
    #: the interaction: bottleneck pose + EEF-frame twists
    dome: DomeSkill
    #: "pose" (replay ``trajectory``) or "dome" (approach, then ``dome``)
    kind: str = "dome"

    @property
    def dt(self) -> float:
        return self.trajectory.dt

    def eef_poses(self, C_eef: ArrayLike | None = None, kind: str | None = None) -> F64:
        """EEF targets ``(N, 4, 4)`` to command for a replay, adapted by ``C_eef`` when given."""
        kind = self.kind if kind is None else kind
        C = se3.identity() if C_eef is None else se3.check_rigid(C_eef, "C_eef")
        if kind == "pose":
            return adapt(self.trajectory, C).world_poses()  # type: ignore[union-attr]
        if kind == "dome":
            approach = self.approach.world_poses() @ C
            interaction = adapt(self.dome, C).world_poses()  # type: ignore[union-attr]
            return np.concatenate([approach, interaction[1:]], axis=0)
        raise InvalidInputError(f"kind must be 'pose' or 'dome'; got {kind!r}")


def record_demo(task: Task, T_world_fixture: ArrayLike, skill_grasp: ArrayLike | None = None) -> ScriptedDemo:
    """Record the task's scripted demonstration under ``skill_grasp`` (default ``task.skill_grasp``)."""
    S = se3.check_rigid(task.skill_grasp if skill_grasp is None else skill_grasp, "skill_grasp")
    T_fix = se3.check_rigid(T_world_fixture, "T_world_fixture")
    poses = eef_path(task, T_fix, S)
    k = task.bottleneck_index
    if not 0 <= k < len(poses) - 1:
        raise InvalidInputError(f"task {task.name}: bottleneck index {k} outside the path of {len(poses)} poses")
    traj = PoseTrajectory.from_world_poses(poses, task.dt)
    approach = PoseTrajectory.from_world_poses(poses[: k + 1], task.dt)
    dome = DomeSkill(poses[k], TwistSequence.from_world_poses(poses[k:], task.dt))
    return ScriptedDemo(task.name, T_fix, S, traj, approach, dome, task.skill_kind)


__all__ = ["ScriptedDemo", "eef_path", "record_demo"]

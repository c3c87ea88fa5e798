"""Hammer a nail (paper §V-C): strike a plastic nail standing in a wooden board three times.

Fixture: a 140 x 140 x 40 mm board; the nail is a body on a vertical slide joint (range 30 mm) with
friction loss and damping, so it only moves when the hammer's face hits its head hard enough. The
hammer is held flat (canonical grasp, gripper pointing down), its face pointing down. The path: the
face to 60 mm above the nail head (bottleneck), then three strikes, each lifting to 50 mm and coming
down to a depth 10 mm further than the last (a strike that lands drives the nail ~10 mm).
Success: the nail is driven at least 12 mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from skilladapt.sim.tasks.base import (
    DARK_WOOD,
    METAL,
    R_FLAT,
    WOOD,
    PathBuilder,
    Task,
    TaskResult,
    add_geom,
    box_between,
    pose_at_point,
    trans,
)

BOARD_HALF = 0.07
BOARD_TOP = 0.04
NAIL_LENGTH_ABOVE = 0.03  # shaft above the board before it is driven
NAIL_HEAD_HALF_H = 0.0025
NAIL_HEAD_R = 0.01
NAIL_TRAVEL = 0.03
NAIL_HEAD_TOP0 = BOARD_TOP + NAIL_LENGTH_ABOVE + 2 * NAIL_HEAD_HALF_H
SUCCESS_DRIVE = 0.012
STRIKE_STEP = 0.01  # each strike aims 10 mm deeper than the last


@dataclass(frozen=True, eq=False)
class HammerTask(Task):
    name: str = "hammer"
    object_name: str = "hammer"
    description: str = "drive the nail at least 12 mm into the board with three strikes"
    nail_frictionloss_n: float = 30.0
    nail_damping: float = 200.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "misalignment", trans(0.0, 0.03, 0.0))

    @property
    def nail_joint_name(self) -> str:
        return f"{self.name}_nail_slide"

    def _build_fixture(self, spec: mujoco.MjSpec, root: mujoco.MjsBody) -> None:
        g = self.geom_name
        B = BOARD_HALF
        box_between(root, g("board"), (-B, -B, 0.0), (B, B, BOARD_TOP), WOOD)
        box_between(root, g("board_mark"), (-B, B - 0.015, BOARD_TOP), (B, B - 0.005, BOARD_TOP + 0.0005),
                    DARK_WOOD, collide=False)
        nail = root.add_body(name=f"{self.name}_nail", pos=[0.0, 0.0, BOARD_TOP])
        j = nail.add_joint()
        j.name = self.nail_joint_name
        j.type = mujoco.mjtJoint.mjJNT_SLIDE
        j.axis = [0.0, 0.0, 1.0]
        j.range = [-NAIL_TRAVEL, 0.0]
        j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        j.frictionloss = self.nail_frictionloss_n
        j.damping = [self.nail_damping, 0.0, 0.0]
        j.armature = 0.01
        j.solref_limit = [0.004, 1.0]
        add_geom(nail, g("nail_shaft"), "cylinder", (0.004, 0.0175), (0.0, 0.0, 0.0125), METAL)  # 5 mm below the top
        add_geom(nail, g("nail_head"), "cylinder", (NAIL_HEAD_R, NAIL_HEAD_HALF_H),
                 (0.0, 0.0, NAIL_LENGTH_ABOVE + NAIL_HEAD_HALF_H), (0.85, 0.15, 0.1, 1.0))
        # the shaft goes into the board as it is driven: no nail-board contacts
        spec.add_exclude(bodyname1=f"{self.name}_nail", bodyname2=self.fixture_body_name)

    def _path_fixture_obj(self) -> tuple[np.ndarray, int]:
        face = self.obj.point("head_face")

        def at(z: float) -> np.ndarray:
            return pose_at_point(R_FLAT, face, (0.0, 0.0, z))

        h0 = NAIL_HEAD_TOP0
        p = PathBuilder(at(h0 + 0.12), self.dt)
        p.move_to(at(h0 + 0.06), 1.2)
        k = len(p) - 1
        for i in range(1, 4):
            p.move_to(at(h0 + 0.05), 0.5)
            p.move_to(at(h0 - STRIKE_STEP * i), 0.45)
            p.hold(0.12)
        p.move_to(at(h0 + 0.06), 0.5)
        return p.array(), k

    def nail_drive_m(self, model: mujoco.MjModel, data: mujoco.MjData) -> float:
        jid = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, self.nail_joint_name))
        return float(-data.qpos[model.jnt_qposadr[jid]])

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        jid = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, self.nail_joint_name))
        if jid >= 0:
            data.qpos[model.jnt_qposadr[jid]] = 0.0
            data.qvel[model.jnt_dofadr[jid]] = 0.0

    def _evaluate(self, model: mujoco.MjModel, data: mujoco.MjData) -> TaskResult:
        drive = self.nail_drive_m(model, data)
        return TaskResult(drive >= SUCCESS_DRIVE, {"nail_driven_mm": 1e3 * drive})

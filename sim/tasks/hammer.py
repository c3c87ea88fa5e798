"""Hammer a nail (paper §V-C): strike a plastic nail standing in a wooden board three times.

Fixture: a 140 x 140 x 40 mm board; the nail is a body on a vertical slide joint (range 30 mm) with
friction loss and damping, so it only moves when the hammer hits its head hard enough. The nail stands
in a guide sleeve (a nail set: a tube of inner radius 23 mm whose rim is 6 mm below the nail head's top),
so the first strike can drive it 6 mm with any part of the hammer, but driving it further takes the
hammer's head (radius 16 mm) going into the sleeve: a square strike within ±6 mm of the nail's axis. The
hammer is held flat (canonical grasp, gripper pointing down), its face pointing down. The path: the
face to 60 mm above the nail head (bottleneck), then three strikes, each lifting to 50 mm and coming
down to a depth 10 mm further than the last (a strike that lands drives the nail ~10 mm).
Success: the nail is driven at least 12 mm, and the hammer never hits the board or the sleeve (anything
but the nail) with more than 150 N — a blow that misses the nail and lands on the fixture is a miss
(a :class:`Monitor` follows the run).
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
    Monitor,
    PathBuilder,
    Task,
    TaskResult,
    add_geom,
    box_between,
    contact_normal_force,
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
SLEEVE_R_IN = 0.023
SLEEVE_WALL = 0.004
SLEEVE_TOP = NAIL_HEAD_TOP0 - 0.006
SLEEVE_SEGMENTS = 16


@dataclass(frozen=True, eq=False)
class HammerTask(Task):
    name: str = "hammer"
    object_name: str = "hammer"
    description: str = "drive the nail at least 12 mm into the board with three strikes"
    nail_frictionloss_n: float = 30.0
    nail_damping: float = 200.0
    #: the largest force (N) the hammer may put on the fixture other than the nail (a miss)
    max_miss_force_n: float = 150.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "misalignment", trans(0.0, 0.03, 0.0))

    @property
    def nail_joint_name(self) -> str:
        return f"{self.name}_nail_slide"

    def _build_fixture(self, spec: mujoco.MjSpec, root: mujoco.MjsBody) -> None:
        g = self.geom_name
        B = BOARD_HALF
        box_between(root, g("board"), (-B, -B, 0.0), (B, B, BOARD_TOP), WOOD)
        box_between(
            root,
            g("board_mark"),
            (-B, B - 0.015, BOARD_TOP),
            (B, B - 0.005, BOARD_TOP + 0.0005),
            DARK_WOOD,
            collide=False,
        )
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
        add_geom(
            nail,
            g("nail_head"),
            "cylinder",
            (NAIL_HEAD_R, NAIL_HEAD_HALF_H),
            (0.0, 0.0, NAIL_LENGTH_ABOVE + NAIL_HEAD_HALF_H),
            (0.85, 0.15, 0.1, 1.0),
        )
        # the guide sleeve around the nail
        r_mid = SLEEVE_R_IN + SLEEVE_WALL / 2
        half_t = r_mid * np.tan(np.pi / SLEEVE_SEGMENTS) + 0.0005
        hz = (SLEEVE_TOP - BOARD_TOP) / 2
        for i in range(SLEEVE_SEGMENTS):
            a = 2 * np.pi * i / SLEEVE_SEGMENTS
            quat = (float(np.cos(a / 2)), 0.0, 0.0, float(np.sin(a / 2)))
            add_geom(
                root,
                g(f"sleeve{i:02d}"),
                "box",
                (SLEEVE_WALL / 2, half_t, hz),
                (r_mid * np.cos(a), r_mid * np.sin(a), BOARD_TOP + hz),
                METAL,
                quat=quat,
                material="sa_metal",
            )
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

    def _not_nail_geoms(self, model: mujoco.MjModel) -> list[int]:
        nail = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{self.name}_nail"))
        return [int(g) for g in self.fixture_geom_ids(model) if int(model.geom_bodyid[g]) != nail]

    def _monitor_sample(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, float]:
        cache = self.__dict__.get("_geom_cache")
        if cache is None or cache[0] is not model:
            cache = (model, self.tool_geom_ids(model), self._not_nail_geoms(model))
            object.__setattr__(self, "_geom_cache", cache)
        return {"miss_force": contact_normal_force(model, data, cache[1], cache[2])}

    def _monitor_result(self, monitor: Monitor, data: mujoco.MjData, result: TaskResult) -> TaskResult:
        miss = max((s["miss_force"] for s in monitor.samples), default=0.0)
        result.info["miss_force_n"] = float(miss)
        if miss > self.max_miss_force_n:
            result.success = False
        return result

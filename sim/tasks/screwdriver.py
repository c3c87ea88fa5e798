"""Screwdriver into a screw's slot (paper §V-C, ~1 mm tolerance).

Fixture: a 40 x 40 x 30 mm block on a 120 mm stand (a narrow post: a deployment grasp that tilts the
gripper upwards puts the wrist below and behind the screw head, where a wide block or the table would be),
with a screw head on top (16 x 16 x 6 mm) whose slot is a pocket
8 mm long (F x), 2.6 mm wide (F y) and 3.5 mm deep. The screwdriver's blade (6 x 0.8 mm) thus has
±1 mm along the slot and ±0.9 mm across it. The screwdriver is held by its handle from the side
(canonical grasp, the gripper
horizontal) and lowered: tip from 100 mm above the head to the bottleneck 10 mm above it, then 3 mm into the slot.
Success: the tip is at least 1.5 mm deep in the slot, its centre within the pocket (±1.5 mm along,
±1.3 mm across), the blade turned less than 15° from the slot.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from skilladapt.sim.tasks.base import (
    METAL,
    R_SIDE_DOWN,
    WOOD,
    PathBuilder,
    Task,
    TaskResult,
    add_geom,
    box_between,
    on_stand,
    pose_at_point,
    rot_y,
)

BLOCK_HALF = 0.02
STAND_HEIGHT = 0.12
BLOCK_TOP = 0.03
HEAD_HALF = 0.008
HEAD_TOP = BLOCK_TOP + 0.006
SLOT_DEPTH = 0.0035
SLOT_HALF_LEN = 0.004
SLOT_HALF_W = 0.0013
INSERT_DEPTH = 0.003
SUCCESS_DEPTH = 0.0015


@dataclass(frozen=True, eq=False)
class ScrewdriverTask(Task):
    name: str = "screwdriver"
    object_name: str = "screwdriver"
    description: str = "put the screwdriver's blade into the screw's slot (about 1 mm tolerance)"
    nominal_T_world_fixture: np.ndarray = field(default_factory=lambda: on_stand(STAND_HEIGHT))
    stand_height_m: float = STAND_HEIGHT
    stand_half_xy: tuple[float, float] = (0.015, 0.015)

    def __post_init__(self) -> None:
        object.__setattr__(self, "misalignment", rot_y(np.radians(3.0)))  # 3 deg about E y ~ 9 mm at the tip

    def _build_fixture(self, spec: mujoco.MjSpec, root: mujoco.MjsBody) -> None:
        g = self.geom_name
        B, h = BLOCK_HALF, HEAD_HALF
        box_between(root, g("block"), (-B, -B, 0.0), (B, B, BLOCK_TOP), WOOD)
        bottom = HEAD_TOP - SLOT_DEPTH
        add_geom(
            root,
            g("head_base"),
            "cylinder",
            (0.0095, (bottom - BLOCK_TOP) / 2),
            (0.0, 0.0, (bottom + BLOCK_TOP) / 2),
            METAL,
            material="sa_metal",
        )
        L, W = SLOT_HALF_LEN, SLOT_HALF_W
        box_between(root, g("head_xp"), (L, -h, bottom), (h, h, HEAD_TOP), METAL, material="sa_metal")
        box_between(root, g("head_xn"), (-h, -h, bottom), (-L, h, HEAD_TOP), METAL, material="sa_metal")
        box_between(root, g("head_yp"), (-L, W, bottom), (L, h, HEAD_TOP), METAL, material="sa_metal")
        box_between(root, g("head_yn"), (-L, -h, bottom), (L, -W, HEAD_TOP), METAL, material="sa_metal")
        box_between(
            root, g("slot_floor"), (-L, -W, bottom), (L, W, bottom + 0.0003), (0.1, 0.1, 0.1, 1.0), collide=False
        )

    def _path_fixture_obj(self) -> tuple[np.ndarray, int]:
        tip = self.obj.point("tip")

        def at(z: float) -> np.ndarray:
            return pose_at_point(R_SIDE_DOWN, tip, (0.0, 0.0, z))

        p = PathBuilder(at(HEAD_TOP + 0.10), self.dt)
        p.move_to(at(HEAD_TOP + 0.01), 1.5)
        k = len(p) - 1
        p.move_to(at(HEAD_TOP - INSERT_DEPTH), 1.5).hold(0.4)
        return p.array(), k

    def _evaluate(self, model: mujoco.MjModel, data: mujoco.MjData) -> TaskResult:
        T = self.tool_in_fixture(model, data)
        tip = T[:3, :3] @ self.obj.point("tip") + T[:3, 3]
        depth = HEAD_TOP - tip[2]
        blade_dir = T[:3, 2]  # the blade's width runs along O z
        turn = float(np.degrees(np.arccos(min(1.0, abs(blade_dir[0]) / max(np.linalg.norm(blade_dir[:2]), 1e-9)))))
        ok = depth >= SUCCESS_DEPTH and abs(tip[0]) <= 0.0015 and abs(tip[1]) <= 0.0013 and turn <= 15.0
        return TaskResult(
            bool(ok),
            {"depth_mm": 1e3 * depth, "along_mm": 1e3 * tip[0], "across_mm": 1e3 * tip[1], "blade_turn_deg": turn},
        )

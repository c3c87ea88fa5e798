"""Wine glass upright onto a rack (paper §V-C).

Fixture: a wooden board 109 x 118 x 20 mm on a 120 mm stand (a narrow post: a deployment grasp that tilts
the gripper upwards puts the wrist below the board's top, beside the post), with two low rails (6 mm high,
from 20 mm behind the slot's centre: the palm of a gripper tilted upwards passes over the board behind
the foot) and a back stop forming a U-shaped slot that takes the glass's foot (radius 36 mm) with 6 mm
to spare on each side. The glass is held by
its stem from the side (canonical grasp: the gripper horizontal, pointing along F x) and lowered: foot
from 100 mm above the board to the bottleneck 25 mm above it, then onto the board. The sim's grasp is a
weld and cannot open, so success is judged with the glass still held: upright within 8°, the foot's
centre inside the slot (±7 mm across, -15..+7 mm along), resting on the board (its bottom within
-2..+2.5 mm of the board's top), and never pressed on the rack with more than 30 N.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from skilladapt.sim.objects import GLASS_FOOT_RADIUS_M
from skilladapt.sim.tasks.base import (
    DARK_WOOD,
    WOOD,
    PathBuilder,
    Task,
    TaskResult,
    box_between,
    in_contact,
    on_stand,
    pose_at_point,
    rot_y,
)

BOARD_TOP = 0.02
STAND_HEIGHT = 0.12  # a horizontal gripper any lower would put the forearm into the table
BOARD_BACK = 0.05  # the board ends 50 mm behind the slot's centre (towards the robot): room for the wrist
RAIL_H = 0.006
RAIL_BACK = 0.02  # the rails start 20 mm behind the slot's centre
SPARE = 0.006
RAIL_W = 0.008
#: glass upright, stem along F z; O z = F x so that the canonical grasp has the gripper pointing along F x
R_UPRIGHT = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])


@dataclass(frozen=True, eq=False)
class GlassTask(Task):
    name: str = "glass"
    object_name: str = "glass"
    description: str = "place the wine glass upright in the rack's slot"
    max_contact_force_n: float | None = 30.0
    nominal_T_world_fixture: np.ndarray = field(default_factory=lambda: on_stand(STAND_HEIGHT))
    stand_height_m: float = STAND_HEIGHT
    stand_half_xy: tuple[float, float] = (0.02, 0.025)

    def __post_init__(self) -> None:
        object.__setattr__(self, "misalignment", rot_y(np.radians(10.0)))

    def _build_fixture(self, spec: mujoco.MjSpec, root: mujoco.MjsBody) -> None:
        g = self.geom_name
        r = GLASS_FOOT_RADIUS_M + SPARE
        front = r + RAIL_W + 0.005
        box_between(root, g("board"), (-BOARD_BACK, -front, 0.0), (front, front, BOARD_TOP), WOOD)
        top = BOARD_TOP + RAIL_H
        box_between(root, g("rail_yp"), (-RAIL_BACK, r, BOARD_TOP), (r + RAIL_W, r + RAIL_W, top), DARK_WOOD)
        box_between(root, g("rail_yn"), (-RAIL_BACK, -r - RAIL_W, BOARD_TOP), (r + RAIL_W, -r, top), DARK_WOOD)
        box_between(root, g("stop"), (r, -r, BOARD_TOP), (r + RAIL_W, r, top), DARK_WOOD)

    def _path_fixture_obj(self) -> tuple[np.ndarray, int]:
        foot = self.obj.point("foot")

        def at(z: float) -> np.ndarray:
            return pose_at_point(R_UPRIGHT, foot, (0.0, 0.0, z))

        p = PathBuilder(at(BOARD_TOP + 0.10), self.dt)
        p.move_to(at(BOARD_TOP + 0.025), 1.5)
        k = len(p) - 1
        p.move_to(at(BOARD_TOP - 0.0005), 1.5).hold(0.4)
        return p.array(), k

    def _evaluate(self, model: mujoco.MjModel, data: mujoco.MjData) -> TaskResult:
        T = self.tool_in_fixture(model, data)
        foot = T[:3, :3] @ self.obj.point("foot") + T[:3, 3]
        tilt = float(np.degrees(np.arccos(np.clip(T[2, 0], -1.0, 1.0))))  # O x vs F z
        board = [int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, self.geom_name("board")))]
        foot_geom = [int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{self.object_name}_foot"))]
        touching = in_contact(model, data, foot_geom, board)
        height = foot[2] - BOARD_TOP
        ok = (
            tilt <= 8.0
            and abs(foot[1]) <= SPARE + 0.001
            and -0.015 <= foot[0] <= SPARE + 0.001
            and -0.002 <= height <= 0.0025
        )
        return TaskResult(
            bool(ok),
            {
                "tilt_deg": tilt,
                "along_mm": 1e3 * foot[0],
                "across_mm": 1e3 * foot[1],
                "height_mm": 1e3 * height,
                "touching": float(touching),
            },
        )

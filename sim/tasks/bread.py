"""Bread into a toaster slot (paper §V-C).

Fixture: a two-slot toaster 260 x 170 x 190 mm; each slot is 130 mm long (F x), 30 mm wide (F y) and
140 mm deep. The target is the front slot (centre y = -35 mm). The slice (110 x 100 x 16 mm) is held by
its top edge, hanging along the approach axis, and lowered: far end from 100 mm above the toaster to
the bottleneck 20 mm above it, then 65 mm into the slot. Success: both bottom corners of the slice
are inside the slot's footprint and at least 50 mm below the toaster's top.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from skilladapt.sim.tasks.base import (
    GRASP_ALONG_APPROACH,
    R_DOWN,
    PathBuilder,
    Task,
    TaskResult,
    box_between,
    pose_at_point,
    trans,
)

HALF_X, HALF_Y, TOP = 0.13, 0.085, 0.19
FLOOR = 0.05
SLOT_HALF_LEN, SLOT_HALF_W = 0.065, 0.015
SLOT_Y = -0.035
INSERT_DEPTH = 0.065
SUCCESS_DEPTH = 0.05


@dataclass(frozen=True, eq=False)
class BreadTask(Task):
    name: str = "bread"
    object_name: str = "bread"
    description: str = "insert the slice of bread into the toaster's front slot"
    skill_grasp: np.ndarray = field(default_factory=lambda: GRASP_ALONG_APPROACH.copy())

    def __post_init__(self) -> None:
        object.__setattr__(self, "misalignment", trans(0.0, 0.012, 0.0))  # across the slot

    def _build_fixture(self, spec: mujoco.MjSpec, root: mujoco.MjsBody) -> None:
        g = self.geom_name
        body = (0.78, 0.1, 0.1, 1.0)
        chrome = (0.8, 0.8, 0.82, 1.0)
        L, W = SLOT_HALF_LEN, SLOT_HALF_W
        y0, y1 = SLOT_Y - W, SLOT_Y + W  # front slot
        y2, y3 = -SLOT_Y - W, -SLOT_Y + W  # back slot
        box_between(root, g("base"), (-HALF_X, -HALF_Y, 0.0), (HALF_X, HALF_Y, FLOOR), body)
        box_between(root, g("end_xp"), (L, -HALF_Y, FLOOR), (HALF_X, HALF_Y, TOP), body)
        box_between(root, g("end_xn"), (-HALF_X, -HALF_Y, FLOOR), (-L, HALF_Y, TOP), body)
        box_between(root, g("front"), (-L, -HALF_Y, FLOOR), (L, y0, TOP), chrome, material="sa_metal")
        box_between(root, g("divider"), (-L, y1, FLOOR), (L, y2, TOP), body)
        box_between(root, g("back"), (-L, y3, FLOOR), (L, HALF_Y, TOP), body)
        # visual details: a dark slot floor, a lever on the +x end
        box_between(
            root, g("slot_floor"), (-L, y0, FLOOR), (L, y1, FLOOR + 0.001), (0.05, 0.05, 0.05, 1.0), collide=False
        )
        box_between(
            root, g("lever"), (HALF_X, -0.01, 0.12), (HALF_X + 0.02, 0.01, 0.135), (0.1, 0.1, 0.1, 1.0), collide=False
        )

    def _path_fixture_obj(self) -> tuple[np.ndarray, int]:
        far = self.obj.point("far_end")

        def at(z: float) -> np.ndarray:
            return pose_at_point(R_DOWN, far, (0.0, SLOT_Y, z))

        p = PathBuilder(at(TOP + 0.10), self.dt)
        p.move_to(at(TOP + 0.02), 1.5)
        k = len(p) - 1
        p.move_to(at(TOP - INSERT_DEPTH), 2.0).hold(0.4)
        return p.array(), k

    def _evaluate(self, model: mujoco.MjModel, data: mujoco.MjData) -> TaskResult:
        T = self.tool_in_fixture(model, data)
        info: dict[str, float] = {}
        ok = True
        depths = []
        for name in ("far_corner_pos", "far_corner_neg"):
            c = T[:3, :3] @ self.obj.point(name) + T[:3, 3]
            inside = abs(c[0]) <= SLOT_HALF_LEN + 0.002 and abs(c[1] - SLOT_Y) <= SLOT_HALF_W + 0.002
            depths.append(TOP - c[2])
            ok = ok and bool(inside)
        info["depth_mm"] = 1e3 * float(min(depths))
        ok = ok and min(depths) >= SUCCESS_DEPTH
        return TaskResult(bool(ok), info)

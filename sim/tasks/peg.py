"""Peg-in-hole (paper §V-B): a 30 mm square peg into a square hole with 2, 4, 8 or 12 mm clearance per side.

Fixture: a 120 x 120 x 50 mm block with a square hole 45 mm deep, its centre at F's origin. The peg is
held along the approach axis (:data:`GRASP_ALONG_APPROACH`) and lowered straight in: from 100 mm
above the block to the bottleneck 15 mm above it, then 35 mm into the hole. Success: the peg's tip is
at least 25 mm below the block's top, within the clearance (+1 mm) of the hole's axis.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from skilladapt.sim.objects import PEG_HALF_WIDTH_M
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

BLOCK_HALF = 0.06
BLOCK_TOP = 0.05
HOLE_BOTTOM = 0.005
INSERT_DEPTH = 0.035
SUCCESS_DEPTH = 0.025


@dataclass(frozen=True, eq=False)
class PegInHoleTask(Task):
    name: str = "peg_4mm"
    object_name: str = "peg"
    clearance_m: float = 0.004
    skill_grasp: np.ndarray = field(default_factory=lambda: GRASP_ALONG_APPROACH.copy())
    skill_kind: str = "pose"  # the paper scripts the insertion as a pose trajectory
    description: str = "insert the square peg into the hole"

    def __post_init__(self) -> None:
        # misaligned beyond the clearance (the deliberate-failure check in the tests)
        object.__setattr__(self, "misalignment", trans(0.0, 0.0, self.clearance_m + 0.006))

    @property
    def hole_half_m(self) -> float:
        return PEG_HALF_WIDTH_M + self.clearance_m

    def _build_fixture(self, spec: mujoco.MjSpec, root: mujoco.MjsBody) -> None:
        a, B = self.hole_half_m, BLOCK_HALF
        col = (0.2, 0.45, 0.75, 1.0)
        g = self.geom_name
        box_between(root, g("bottom"), (-B, -B, 0.0), (B, B, HOLE_BOTTOM), col)
        box_between(root, g("wall_xp"), (a, -B, HOLE_BOTTOM), (B, B, BLOCK_TOP), col)
        box_between(root, g("wall_xn"), (-B, -B, HOLE_BOTTOM), (-a, B, BLOCK_TOP), col)
        box_between(root, g("wall_yp"), (-a, a, HOLE_BOTTOM), (a, B, BLOCK_TOP), col)
        box_between(root, g("wall_yn"), (-a, -B, HOLE_BOTTOM), (a, -a, BLOCK_TOP), (0.15, 0.35, 0.6, 1.0))
        # a dark marker at the hole's floor and a white corner mark on the top face (orientation cue)
        box_between(
            root,
            g("floor_mark"),
            (-a, -a, HOLE_BOTTOM),
            (a, a, HOLE_BOTTOM + 0.0005),
            (0.05, 0.05, 0.08, 1.0),
            collide=False,
        )
        box_between(
            root,
            g("corner_mark"),
            (B - 0.02, B - 0.02, BLOCK_TOP),
            (B - 0.005, B - 0.005, BLOCK_TOP + 0.0005),
            (0.95, 0.95, 0.95, 1.0),
            collide=False,
        )

    def _path_fixture_obj(self) -> tuple[np.ndarray, int]:
        tip = self.obj.point("tip")

        def at(z: float) -> np.ndarray:
            return pose_at_point(R_DOWN, tip, (0.0, 0.0, z))

        p = PathBuilder(at(BLOCK_TOP + 0.10), self.dt)
        p.move_to(at(BLOCK_TOP + 0.015), 1.5)
        k = len(p) - 1
        p.move_to(at(BLOCK_TOP - INSERT_DEPTH), 2.0).hold(0.4)
        return p.array(), k

    def _evaluate(self, model: mujoco.MjModel, data: mujoco.MjData) -> TaskResult:
        tip = self.point_in_fixture(model, data, "tip")
        depth = BLOCK_TOP - tip[2]
        lateral = float(np.abs(tip[:2]).max())
        ok = depth >= SUCCESS_DEPTH and lateral <= self.clearance_m + 0.001
        return TaskResult(bool(ok), {"depth_mm": 1e3 * depth, "lateral_mm": 1e3 * lateral})


PEG_TASKS = tuple(
    PegInHoleTask(
        name=f"peg_{mm}mm",
        clearance_m=mm / 1000.0,
        description=f"insert the 30 mm square peg into a hole with {mm} mm clearance per side",
    )
    for mm in (2, 4, 8, 12)
)

"""Nut into the wrench's head (paper §V-C).

Fixture: a 24 mm hex nut (12 mm tall, flats facing ±F y) fixed on a standoff above an 80 x 80 x 20 mm
base. The open-end wrench (27 mm jaw gap: 1.5 mm per side) is held flat, gripper pointing down, at the
nut's mid-height; from 80 mm above, it descends to the bottleneck 50 mm short of the nut along F x,
then slides its jaws over the nut. Success: the nut's centre sits between the jaws, at least 3/4 of its
width inside (±3 mm across, ±4 mm in height), the wrench flat and turned less than 10° from the flats,
and the jaws never pressed on the nut
with more than 40 N (they must slide on, not be forced on).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from skilladapt.geometry import se3
from skilladapt.sim.tasks.base import (
    METAL,
    PLASTIC_GREY,
    R_FLAT,
    PathBuilder,
    Task,
    TaskResult,
    add_geom,
    box_between,
    pose_at_point,
    trans,
)

BASE_HALF = 0.04
BASE_TOP = 0.02
NUT_BOTTOM = 0.03
NUT_HALF_H = 0.006
NUT_AF = 0.024
NUT_Z = NUT_BOTTOM + NUT_HALF_H
APPROACH_OFFSET = 0.05


@dataclass(frozen=True, eq=False)
class WrenchTask(Task):
    name: str = "wrench"
    object_name: str = "wrench"
    description: str = "slide the wrench's jaws over the fixed nut"
    #: the jaws must slide on without forcing: a compliant arm pushed against a nut corner would
    #: otherwise be shoved sideways onto it
    max_contact_force_n: float | None = 40.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "misalignment", trans(0.0, 0.01, 0.0))  # 1 cm across: a jaw meets the nut

    def _build_fixture(self, spec: mujoco.MjSpec, root: mujoco.MjsBody) -> None:
        g = self.geom_name
        B = BASE_HALF
        box_between(root, g("base"), (-B, -B, 0.0), (B, B, BASE_TOP), PLASTIC_GREY)
        add_geom(
            root,
            g("standoff"),
            "cylinder",
            (0.006, (NUT_BOTTOM - BASE_TOP) / 2),
            (0.0, 0.0, (NUT_BOTTOM + BASE_TOP) / 2),
            METAL,
        )
        side = NUT_AF / np.sqrt(3.0)
        for i, a in enumerate((0.0, np.pi / 3, 2 * np.pi / 3)):
            quat = (float(np.cos(a / 2)), 0.0, 0.0, float(np.sin(a / 2)))
            add_geom(
                root,
                g(f"nut{i}"),
                "box",
                (side / 2, NUT_AF / 2, NUT_HALF_H),
                (0.0, 0.0, NUT_Z),
                (0.85, 0.7, 0.1, 1.0),
                quat=quat,
            )
        add_geom(
            root,
            g("bolt"),
            "cylinder",
            (0.006, 0.003),
            (0.0, 0.0, NUT_BOTTOM + 2 * NUT_HALF_H + 0.003),
            METAL,
            collide=False,
        )
        box_between(
            root,
            g("arrow"),
            (-B, -0.004, BASE_TOP),
            (-B + 0.02, 0.004, BASE_TOP + 0.0005),
            (0.95, 0.95, 0.95, 1.0),
            collide=False,
        )

    def _path_fixture_obj(self) -> tuple[np.ndarray, int]:
        jaw = self.obj.point("jaw_centre")

        def at(x: float, z: float) -> np.ndarray:
            return pose_at_point(R_FLAT, jaw, (x, 0.0, z))

        p = PathBuilder(at(-APPROACH_OFFSET, NUT_Z + 0.08), self.dt)
        p.move_to(at(-APPROACH_OFFSET, NUT_Z), 1.5)
        k = len(p) - 1
        p.move_to(at(0.0, NUT_Z), 2.0).hold(0.4)
        return p.array(), k

    def _evaluate(self, model: mujoco.MjModel, data: mujoco.MjData) -> TaskResult:
        T_fo = self.tool_in_fixture(model, data)
        nut_in_obj = se3.transform_points(se3.inverse(T_fo), np.array([0.0, 0.0, NUT_Z]))
        jaw = self.obj.point("jaw_centre")
        d = nut_in_obj - jaw
        tilt = float(np.degrees(np.arccos(np.clip(abs(T_fo[2, 2]), -1.0, 1.0))))
        turn = float(np.degrees(abs(np.arctan2(T_fo[1, 0], T_fo[0, 0]))))
        turn = min(turn % 60.0, 60.0 - turn % 60.0)
        ok = d[0] >= -0.006 and abs(d[1]) <= 0.003 and abs(d[2]) <= 0.004 and tilt <= 10.0 and turn <= 10.0
        return TaskResult(
            bool(ok),
            {
                "along_mm": 1e3 * d[0],
                "across_mm": 1e3 * d[1],
                "height_mm": 1e3 * d[2],
                "tilt_deg": tilt,
                "turn_deg": turn,
            },
        )

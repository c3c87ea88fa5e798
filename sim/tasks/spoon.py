"""Spoon into a mug and stir (paper §V-C; tolerance of several cm).

Fixture: a cup (inner radius 40 mm, 75 mm tall, 16 wall segments, a handle on +F x) on a 120 mm stand (a
narrow post: room for the wrist below the rim when a deployment grasp tilts the gripper). The spoon is held
from the side (canonical grasp, the gripper horizontal), bowl down: from 120 mm above the rim to the
bottleneck 30 mm above it, down to 45 mm above the table, out to a 15 mm radius, two stirring circles in 4 s,
back to the centre. Success (a :class:`Monitor` is needed): the bowl stays inside the mug, below the
rim, for at least 80% of the stir, is inside at the end, and the spoon never presses on the mug with
more than 20 N ("without hitting the wall hard").
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from skilladapt.sim.tasks.base import (
    R_SIDE_DOWN,
    Monitor,
    PathBuilder,
    Task,
    TaskResult,
    add_geom,
    box_between,
    on_stand,
    pose_at_point,
    trans,
)

INNER_R = 0.04
WALL = 0.005
HEIGHT = 0.075
STAND_HEIGHT = 0.12
BOTTOM = 0.008
N_SEGMENTS = 16
STIR_RADIUS = 0.015
STIR_TURNS = 2
STIR_S = 4.0
BOWL_Z = 0.045
INSIDE_FRACTION = 0.8


@dataclass(frozen=True, eq=False)
class SpoonTask(Task):
    name: str = "spoon"
    object_name: str = "spoon"
    description: str = "put the spoon into the mug and stir twice without hitting the wall hard"
    max_contact_force_n: float | None = 20.0
    nominal_T_world_fixture: np.ndarray = field(default_factory=lambda: on_stand(STAND_HEIGHT))
    stand_height_m: float = STAND_HEIGHT
    stand_half_xy: tuple[float, float] = (0.02, 0.02)

    def __post_init__(self) -> None:
        object.__setattr__(self, "misalignment", trans(0.0, 0.0, 0.03))  # 30 mm sideways: the bowl hits the wall

    def _build_fixture(self, spec: mujoco.MjSpec, root: mujoco.MjsBody) -> None:
        g = self.geom_name
        col = (0.1, 0.55, 0.55, 1.0)
        add_geom(root, g("bottom"), "cylinder", (INNER_R + WALL, BOTTOM / 2), (0.0, 0.0, BOTTOM / 2), col)
        r_mid = INNER_R + WALL / 2
        half_t = r_mid * np.tan(np.pi / N_SEGMENTS) + 0.0006
        hz = (HEIGHT - BOTTOM) / 2
        for i in range(N_SEGMENTS):
            a = 2 * np.pi * i / N_SEGMENTS
            quat = (float(np.cos(a / 2)), 0.0, 0.0, float(np.sin(a / 2)))
            add_geom(
                root,
                g(f"wall{i:02d}"),
                "box",
                (WALL / 2, half_t, hz),
                (r_mid * np.cos(a), r_mid * np.sin(a), BOTTOM + hz),
                col if i % 4 else (0.95, 0.95, 0.9, 1.0),
                quat=quat,
            )
        # handle on +x: a C of three boxes
        x0 = INNER_R + WALL
        box_between(root, g("handle_top"), (x0, -0.006, 0.055), (x0 + 0.03, 0.006, 0.065), col)
        box_between(root, g("handle_bottom"), (x0, -0.006, 0.015), (x0 + 0.03, 0.006, 0.025), col)
        box_between(root, g("handle_side"), (x0 + 0.02, -0.006, 0.025), (x0 + 0.03, 0.006, 0.055), col)
        add_geom(
            root,
            g("coffee"),
            "cylinder",
            (INNER_R - 0.001, 0.0005),
            (0.0, 0.0, 0.025),
            (0.3, 0.18, 0.1, 1.0),
            collide=False,
        )

    def _stir_points(self, n: int) -> np.ndarray:
        t = np.arange(1, n + 1) / n
        ang = 2 * np.pi * STIR_TURNS * t
        return np.stack([STIR_RADIUS * np.cos(ang), STIR_RADIUS * np.sin(ang), np.full(n, BOWL_Z)], axis=1)

    def _path_fixture_obj(self) -> tuple[np.ndarray, int]:
        bowl = self.obj.point("bowl")

        def at(x: float, y: float, z: float) -> np.ndarray:
            return pose_at_point(R_SIDE_DOWN, bowl, (x, y, z))

        p = PathBuilder(at(0.0, 0.0, HEIGHT + 0.12), self.dt)
        p.move_to(at(0.0, 0.0, HEIGHT + 0.03), 1.5)
        k = len(p) - 1
        p.move_to(at(0.0, 0.0, BOWL_Z), 1.5)
        p.move_to(at(STIR_RADIUS, 0.0, BOWL_Z), 0.5)
        n = round(STIR_S / self.dt)
        p.extend(np.stack([at(*q) for q in self._stir_points(n)]))
        p.move_to(at(0.0, 0.0, BOWL_Z), 0.5).hold(0.2)
        return p.array(), k

    def _bowl_inside(self, model: mujoco.MjModel, data: mujoco.MjData) -> tuple[bool, np.ndarray]:
        b = self.point_in_fixture(model, data, "bowl")
        inside = bool(np.hypot(b[0], b[1]) <= INNER_R and BOTTOM <= b[2] <= HEIGHT - 0.015)
        return inside, b

    def _evaluate(self, model: mujoco.MjModel, data: mujoco.MjData) -> TaskResult:
        inside, b = self._bowl_inside(model, data)
        return TaskResult(inside, {"bowl_r_mm": 1e3 * float(np.hypot(b[0], b[1])), "bowl_z_mm": 1e3 * float(b[2])})

    def _monitor_sample(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, float]:
        return {"inside": float(self._bowl_inside(model, data)[0])}

    def _monitor_result(self, monitor: Monitor, data: mujoco.MjData, result: TaskResult) -> TaskResult:
        # the stir is the last STIR_S + 0.7 s of the path
        window = STIR_S + 0.7
        t_end = monitor.times[-1] if monitor.times else 0.0
        flags = [s["inside"] for t, s in zip(monitor.times, monitor.samples, strict=True) if t >= t_end - window]
        frac = float(np.mean(flags)) if flags else 0.0
        result.info["inside_fraction"] = frac
        result.success = bool(result.success and frac >= INSIDE_FRACTION)
        return result

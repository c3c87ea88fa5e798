"""How far the simulated Sawyer can turn the held object about E y from the reference pose on its
local IK branch (what a servo's small steps follow), before a joint reaches its limit.

``python research/ik_branch_check.py [OBJECT]`` (default peg) prints, every 4°, whether the local IK
(seeded with the previous solution, no restarts) reaches ``T_world_ref · Ry(angle)``, the largest
joint jump from the previous solution and the joint closest to a limit. Measured 2026-12-15 on the
peg: from +48° joint 4 is at its limit, so a servo step beyond it needs another IK branch.
"""

from __future__ import annotations

import sys

import numpy as np

from skilladapt.geometry import se3
from skilladapt.sim.learning import reference_grasp
from skilladapt.sim.objects import get_object
from skilladapt.sim.robot import SimRobot
from skilladapt.sim.scene import SceneConfig, build_world


def main(object_name: str = "peg") -> None:
    world = build_world(SceneConfig(), obj=get_object(object_name), T_eef_obj=reference_grasp(object_name))
    try:
        robot = SimRobot(world)
        robot.teleport_eef_to(world.T_world_ref)
        for sign in (1, -1):
            q = world.arm_qpos.copy()
            for deg in range(0, 92, 4):
                T = world.T_world_ref @ se3.make(se3.so3_exp(np.deg2rad([0.0, sign * deg, 0.0])), np.zeros(3))
                r = robot.ik.solve(T, q, restarts=0)
                margin = np.minimum(np.abs(r.q - robot.ik.lo), np.abs(robot.ik.hi - r.q))
                print(
                    f"{sign * deg:+4d}°  reached {r.success!s:5s}  joint jump {np.abs(r.q - q).max():.2f} rad  "
                    f"closest to a limit: joint {int(margin.argmin())} ({margin.min():.3f} rad)"
                )
                if r.success:
                    q = r.q
    finally:
        world.close()


if __name__ == "__main__":
    main(*sys.argv[1:2])

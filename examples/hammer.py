"""Hammer a nail on the simulated Sawyer, holding the hammer in a way the skill was never taught.

    python examples/hammer.py [--aligner learned|oracle|none] [--modality rgbd] [--seed N] [--no-gif]

The skill (a DOME-style demonstration: an approach to a bottleneck pose, then EEF twists) was recorded
with the hammer at its skill grasp S. The robot now holds it at another grasp D; the adapter aligns
both grasps with the chosen aligner and rewrites the skill by the corrective transform C:

- ``learned`` (default: the method): the alignment networks trained from the camera alone; trained on
  first use and cached (about 14 min per object on 2 cores, plus about 7 min once for the empty
  gripper; ``--preset tiny`` for a quick, inaccurate run);
- ``oracle``: the simulator's ground truth (the exact C; the ceiling, seconds);
- ``none``: an aligner that always answers the identity, so C = I (the skill unadapted).

It prints each replay's outcome and C's error against the truth, and writes GIFs under ``--out``.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering; set before MuJoCo is imported

import numpy as np

from skilladapt import FixedAligner, GraspAdapter, se3
from skilladapt.errors import LowConfidenceError
from skilladapt.sim.tasks.replay import ExampleScene, example_parser, learned_models

TASK = "hammer"


def build_parser():
    return example_parser(TASK, __doc__)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    ex = ExampleScene(TASK, args)  # the simulated Sawyer, the nail's fixture, grasps S and D, the demonstration
    robot, camera = ex.robot, ex.camera
    if args.aligner == "learned":  # the method: alignment networks trained from the fixed camera's images
        from skilladapt.learning.pipeline import load_aligner
        from skilladapt.sim.proxies import protocol_rig

        aligner = load_aligner(learned_models(ex.object, args))
        robot, camera = protocol_rig(robot, camera)  # it sees the Robot / Camera protocols, nothing else
    elif args.aligner == "oracle":  # the simulator's ground truth: the exact grasp, for comparison
        from skilladapt.sim.oracle import OracleAligner

        aligner = OracleAligner(ex.world, R_eef_obj=se3.identity())
    else:  # no adaptation: every alignment is the identity, so C = I
        aligner = FixedAligner(se3.identity())
    adapter = GraspAdapter({ex.object: aligner})  # one aligner per object

    try:
        try:
            # when the skill is taught: align the skill grasp S, once per skill
            ex.hold(ex.S)
            adapter.record_skill_grasp(TASK, ex.object, robot, camera)
            ex.replay("skill_grasp", ex.S, ex.demo.eef_poses())
            # later, the hammer regrasped at D: align it, once per new grasp
            ex.hold(ex.D)
            adapter.deploy(ex.object, robot, camera)
        except LowConfidenceError as exc:  # low confidence, or the camera moved: nothing adapted, nothing runs
            print(f"{TASK}: the adapter refused an alignment: {exc}")
            return 1
        ex.report(adapter.correction(TASK).C_eef)

        # the skill rewritten by C: the approach pose by pose (T · C), the hammering's twists by Ad_{C⁻¹}
        approach = adapter.adapt(TASK, ex.demo.approach).world_poses()
        strikes = adapter.adapt(TASK, ex.demo.dome).world_poses()
        ex.replay(f"new_grasp_{args.aligner}", ex.D, np.concatenate([approach, strikes[1:]]))
    finally:
        ex.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Peg-in-hole on the simulated Sawyer (2, 4, 8 or 12 mm clearance per side): skill grasp, a new grasp
without adaptation, and adapted.

    MUJOCO_GL=egl python examples/peg_in_hole.py [--clearance 2] [--seed N] [--out out] [--no-gif]
"""

import sys

from skilladapt.sim.tasks.replay import example_main

if __name__ == "__main__":
    clearance = "2"
    if "--clearance" in sys.argv:
        i = sys.argv.index("--clearance")
        clearance = sys.argv[i + 1]
        del sys.argv[i : i + 2]
    raise SystemExit(example_main(f"peg_{clearance}mm"))

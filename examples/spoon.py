"""The spoon task on the simulated Sawyer: skill grasp, a new grasp without adaptation, and adapted.

    MUJOCO_GL=egl python examples/spoon.py [--seed N] [--out out] [--no-gif]
"""

from skilladapt.sim.tasks.replay import example_main

if __name__ == "__main__":
    raise SystemExit(example_main("spoon"))

"""The simulation's part of the skilladapt command (plugged in through the skilladapt.commands
entry point, so the core CLI never imports the simulator; reference: docs/cli.md).

Importing this module registers the simulated cell as the default rig of the core's ``collect``,
``train``, ``align`` and ``calibrate`` (:mod:`skilladapt.sim.rig`); :func:`register` adds:

* ``skilladapt demo``        the end-to-end demo (:mod:`skilladapt.sim.demo`)
* ``skilladapt bench ...``   the benchmarks and their reports (:mod:`skilladapt.sim.experiments.cli`)
* ``skilladapt sim-bench``   render / physics / IK / collection rates (:mod:`skilladapt.sim.bench`)
* ``skilladapt task-eval``   task success under the skill grasp, a new grasp, the oracle C
* ``skilladapt record``      demonstrations of a task as a LeRobot dataset (:mod:`skilladapt.sim.policy_cli`)
* ``skilladapt eval-policy`` a trained LeRobot policy on a task, adapted by none / learned / oracle C
"""

from __future__ import annotations

import argparse
import importlib
import os
from typing import Any

from skilladapt.commands.rig import register_rig

os.environ.setdefault("MUJOCO_GL", "egl")

register_rig("sim", "skilladapt.sim.rig:make_rig", default=True)


def _passthrough(module: str) -> Any:
    def run(args: argparse.Namespace) -> int:
        return int(importlib.import_module(module).main(args.rest))

    return run


def register(sub: Any) -> None:
    from skilladapt.sim import demo

    p = sub.add_parser("demo", help="end-to-end demo: learn to align the hammer, adapt the hammering skill")
    demo.add_arguments(p)
    p.set_defaults(func=demo.main)
    from skilladapt.sim import policy_cli

    p = sub.add_parser("record", help="record demonstrations of a simulated task as a LeRobot dataset")
    policy_cli.add_record_arguments(p)
    p.set_defaults(func=policy_cli.record_main)
    p = sub.add_parser("eval-policy", help="a trained LeRobot policy on a simulated task, adapted or not")
    policy_cli.add_eval_arguments(p)
    p.set_defaults(func=policy_cli.eval_main)
    for name, module, text in (
        ("sim-bench", "skilladapt.sim.bench", "simulation speed: render, physics, IK, collection samples/s"),
        ("task-eval", "skilladapt.sim.tasks.evaluate", "task success: skill grasp, new grasp, oracle correction"),
    ):
        p = sub.add_parser(name, help=text, add_help=False)
        p.set_defaults(func=_passthrough(module), passthrough=True, rest=[])
    try:
        experiments_cli = importlib.import_module("skilladapt.sim.experiments.cli")
    except ModuleNotFoundError:
        return
    experiments_cli.register_bench(sub)

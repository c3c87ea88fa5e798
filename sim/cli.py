"""The simulation's ``skilladapt`` sub-commands (plugged in through the ``skilladapt.commands``
entry point, so the core CLI never imports the simulator).

* ``skilladapt collect``     Algorithm 1's collections (:mod:`skilladapt.sim.commands`)
* ``skilladapt train``       segmenters, f and g, confidence calibration
* ``skilladapt align``       one alignment of a grasp, with its error against the truth
* ``skilladapt demo``        the end-to-end demo (:mod:`skilladapt.sim.demo`)
* ``skilladapt sim-bench``   render / physics / IK / collection rates (:mod:`skilladapt.sim.bench`)
* ``skilladapt task-eval``   task success under the skill grasp, a new grasp, the oracle C
* ``skilladapt bench ...``   the paper's experiments (:mod:`skilladapt.sim.experiments`), when present
"""

from __future__ import annotations

import argparse
import importlib
import os
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")


def _passthrough(module: str) -> Any:
    def run(args: argparse.Namespace) -> int:
        return int(importlib.import_module(module).main(args.rest))

    return run


def register(sub: Any) -> None:
    from skilladapt.sim import commands, demo

    for name, text, add, func in (
        (
            "collect",
            "collect the self-supervised datasets (Algorithm 1) on the sim rig",
            commands.add_collect_arguments,
            commands.collect,
        ),
        (
            "train",
            "collect what is missing, segment, train f and g, calibrate the confidence",
            commands.add_train_arguments,
            commands.train,
        ),
        (
            "align",
            "align a grasp with the trained models; print X, its confidence and its error",
            commands.add_align_arguments,
            commands.align,
        ),
    ):
        p = sub.add_parser(name, help=text)
        add(p)
        p.set_defaults(func=func)
    p = sub.add_parser("demo", help="end-to-end demo: learn to align the hammer, adapt the hammering skill")
    demo.add_arguments(p)
    p.set_defaults(func=demo.main)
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
    bench = sub.add_parser("bench", help="the paper's experiments: accuracy, peg, tasks")
    experiments_cli.register(bench.add_subparsers(dest="experiment_cmd", metavar="EXPERIMENT", required=True))

"""The benchmarks' command line: ``skilladapt bench accuracy|peg|tasks|report|confidence|rig-check [options]``.

:func:`register_bench` adds ``bench`` to the ``skilladapt`` command (:mod:`skilladapt.sim.cli`);
:func:`register` adds the experiments alone to any ``argparse`` sub-parser group.
``python -m skilladapt.sim.experiments`` and ``python -m skilladapt.sim.accuracy`` are aliases of
``skilladapt bench`` and ``skilladapt bench accuracy`` (docs/cli.md).

Outputs, under ``--out`` (default ``out/experiments``) ``/<experiment>/``: ``trials.jsonl`` (the
per-trial cache; rerunning resumes, a finished run re-renders instantly), ``summary.json``,
``summary.csv``, ``table.md`` (markdown, also printed) and the bar plot(s) ``*.png``.
"""

from __future__ import annotations

import argparse
import csv
import os
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

from skilladapt.errors import InvalidInputError, SegmentationQualityError, SkillAdaptError
from skilladapt.io import atomic_write_bytes, atomic_write_json
from skilladapt.sim import splits
from skilladapt.sim.descriptions import SUFFIXES, load_scene, resolve_object
from skilladapt.sim.experiments import accuracy as acc
from skilladapt.sim.experiments import tasks as tk
from skilladapt.sim.experiments.methods import BASELINES, LEARNED, METHODS, check_methods, make_provider, method_label
from skilladapt.sim.experiments.runner import ResultStore, run_trials
from skilladapt.sim.learning import DEFAULT_ROOT, scene_fingerprint

EXPERIMENTS = ("accuracy", "peg", "tasks")
DEFAULT_TRIALS = {"accuracy": 20, "peg": 20, "tasks": 20}
QUICK_TRIALS = {"accuracy": 2, "peg": 2, "tasks": 2}


def _add_options(p: argparse.ArgumentParser, experiment: str) -> None:
    p.add_argument(
        "--methods",
        nargs="+",
        default=list(METHODS),
        metavar="M",
        help=f"methods to compare (default all): {', '.join(METHODS)}",
    )
    if experiment == "accuracy":
        p.add_argument(
            "--objects",
            nargs="+",
            default=list(acc.OBJECTS),
            metavar="OBJ",
            help=f"objects (default {' '.join(acc.OBJECTS)})",
        )
        p.add_argument(
            "--protocols",
            nargs="+",
            default=list(acc.PROTOCOLS),
            choices=acc.PROTOCOLS,
            help="emulated: the paper's FK protocol (EEF displaced by M, true C = M⁻¹); "
            "regrasp: a true regrasp (default both)",
        )
        p.add_argument(
            "--skill-grasps",
            type=int,
            default=4,
            help="skill grasps per object (paper 4); --trials are spread over them",
        )
    else:
        default = tk.PEG_TASKS if experiment == "peg" else tk.EVERYDAY_TASKS
        p.add_argument(
            "--tasks", nargs="+", default=list(default), metavar="TASK", help=f"tasks (default {' '.join(default)})"
        )
    p.add_argument(
        "--trials",
        type=int,
        default=None,
        help=f"trials per {'object and protocol' if experiment == 'accuracy' else 'task'} and method "
        f"(default {DEFAULT_TRIALS[experiment]}; --quick {QUICK_TRIALS[experiment]})",
    )
    splits.add_split_arguments(p)  # --split tune|test, --seed: grasps, fixture poses, sensor noise, lighting
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"{QUICK_TRIALS[experiment]} trials per subject and "
        "the 'tiny' model preset unless --preset is given (minutes, not hours)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=2,
        help="trials at once: the CPUs of the local Ray instance, or at most that many on a cluster "
        "(default 2: both cores); 1 runs them in-process",
    )
    p.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDR",
        help="run the trials on this Ray cluster (host:6379, ray://host:10001 or auto; docs/ray.md); "
        "default: a local Ray instance of --workers CPUs",
    )
    p.add_argument("--out", type=Path, default=Path("out/experiments"), help="output root (default out/experiments)")
    p.add_argument(
        "--oracle-masks",
        action="store_true",
        help="baselines segment with the simulator's perfect masks instead of the learned object "
        "segmenter (diagnosis; rows are labelled @oracle_masks)",
    )
    p.add_argument(
        "--preset", default=None, help="model preset of the learned methods (default 'default'; --quick: 'tiny')"
    )
    p.add_argument("--models-root", type=Path, default=None, help="model cache root for skilladapt.sim.learning")
    p.add_argument(
        "--device",
        default="cpu",
        help="where the learned aligners' networks run: cpu (default), cuda, cuda:N or auto (cuda when present); "
        "training stays on the CPU",
    )
    p.add_argument(
        "--scene",
        type=Path,
        default=None,
        help="a scene file (.toml / .json: camera, lighting, backdrop) to collect, train and score under "
        "(default: the default rig; rows are labelled @scene-<fingerprint>)",
    )
    p.add_argument(
        "--deploy-scene",
        type=Path,
        default=None,
        help="a scene file the trials deploy in, with the models collected and trained under --scene (default: "
        "deploy where the models were collected; rows are labelled @deploy-<fingerprint>): a realism factor "
        "switched off at deployment only, say, or another camera",
    )
    p.add_argument(
        "--grasp-family",
        choices=("none", "planar"),
        default="none",
        help="planar: declare the parallel-jaw grasp family (skilladapt.geometry.grasp_family.PlanarGrasps, "
        "closing axis E y) of every object whose handle does not roll in the fingers or rolls only about its "
        "symmetry axis (the glass about its stem); every "
        "method's alignments are projected onto it (GraspAdapter grasp_families); rows are labelled +planar "
        "(default none: nothing declared)",
    )
    p.add_argument(
        "--provider",
        default=None,
        metavar="MODULE:FUNC",
        help="a model provider FUNC(object_name, modality) -> (aligner, segment_fn) to use instead of "
        "skilladapt.sim.learning (importable by the worker processes); it picks its own models, so "
        "--preset cannot be given with it",
    )
    p.add_argument(
        "--rerun-stale",
        action="store_true",
        help="rerun the cached trials that ran with other code (another fingerprint of the simulator, "
        "method and experiment sources); without it they are reused and the table says the cache mixes versions",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-plot", action="store_true", help="skip the PNG plots")
    p.add_argument(
        "--publish",
        type=Path,
        default=None,
        metavar="DIR",
        help="also write the machine-readable table to DIR/<experiment>.json (the project's: docs/results)",
    )
    p.set_defaults(func=run_command, experiment=experiment)


def _passthrough(module: str) -> Any:
    def run(args: argparse.Namespace) -> int:
        import importlib

        return int(importlib.import_module(module).main(args.rest))

    return run


def register_bench(sub: Any) -> None:
    """Add ``bench`` (the experiments, ``report`` and the confidence and camera-check benchmarks)."""
    bench = sub.add_parser("bench", help="the benchmarks: accuracy, peg, tasks, confidence, rig-check; report")
    group = bench.add_subparsers(dest="experiment_cmd", metavar="BENCHMARK", required=True)
    register(group)
    from skilladapt.sim.experiments import report

    p = group.add_parser(
        "report",
        help="read an experiment's cached trials: its tables, success by grasp change, error of C per axis",
    )
    report.add_arguments(p)
    p.set_defaults(func=lambda a: _guarded(report.report, a))
    for name, module, text in (
        ("confidence", "skilladapt.sim.confidence", "does the aligner know when it is wrong? flag rates per condition"),
        (
            "rig-check",
            "skilladapt.sim.rig_check",
            "the camera check: do models refuse a camera they were not trained on?",
        ),
    ):
        p = group.add_parser(name, help=text, add_help=False)
        p.set_defaults(func=_passthrough(module), passthrough=True, rest=[])


def _guarded(fn: Any, args: argparse.Namespace) -> int:
    try:
        return int(fn(args))
    except SkillAdaptError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def register(subparsers: Any) -> None:
    """Add ``accuracy``, ``peg`` and ``tasks`` to an argparse sub-parser group."""
    helps = {
        "accuracy": "experiment 1: corrective-transform accuracy per object (paper appendix II-A)",
        "peg": "experiment 2: peg-in-hole success at 2/4/8/12 mm tolerance",
        "tasks": "experiment 3: everyday tasks, DOME-style replay under new grasps",
    }
    for name in EXPERIMENTS:
        p = subparsers.add_parser(name, help=helps[name], description=helps[name])
        _add_options(p, name)


def build_parser() -> argparse.ArgumentParser:
    """The ``skilladapt bench`` parser alone (``python -m skilladapt.sim.experiments``)."""
    from skilladapt.cli import HelpFormatter

    ap = argparse.ArgumentParser(prog="skilladapt", formatter_class=HelpFormatter)
    register_bench(ap.add_subparsers(dest="command", metavar="COMMAND", required=True))
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m skilladapt.sim.experiments ARGS`` is ``skilladapt bench ARGS``."""
    from skilladapt.cli import main as skilladapt_main

    return skilladapt_main(["bench", *(sys.argv[1:] if argv is None else argv)])


# --------------------------------------------------------------------------------------------


def _labels(methods: list[str], preset: str, oracle_masks: bool) -> dict[str, str]:
    out = {}
    for m in methods:
        lab = method_label(m, "oracle" if oracle_masks else "learned")
        if preset != "default" and (m in LEARNED or (m in BASELINES and not oracle_masks)):
            lab += f"@{preset}"
        out[m] = lab
    return out


def run_command(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except SkillAdaptError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    exp = args.experiment
    methods = check_methods(args.methods)
    n = args.trials if args.trials is not None else (QUICK_TRIALS if args.quick else DEFAULT_TRIALS)[exp]
    preset = args.preset or ("tiny" if args.quick else "default")
    scene = load_scene(args.scene) if args.scene is not None else None
    labels = _labels(methods, preset, args.oracle_masks)
    if scene is not None:  # another rig: other models, other trials (the label keys the cache)
        labels = {m: f"{lab}@scene-{scene_fingerprint(scene)}" for m, lab in labels.items()}
    deploy_scene = load_scene(args.deploy_scene) if getattr(args, "deploy_scene", None) is not None else None
    if deploy_scene is not None:  # the same models, other trials
        labels = {m: f"{lab}@deploy-{scene_fingerprint(deploy_scene)}" for m, lab in labels.items()}
    grasp_family = getattr(args, "grasp_family", "none")
    if grasp_family != "none":  # the same models, other corrections: other trials
        labels = {m: f"{lab}+{grasp_family}" for m, lab in labels.items()}
    run_seed = splits.run_seed_of(args)
    device = _device(args.device)
    needs_models = any(m in LEARNED for m in methods) or (
        any(m in BASELINES for m in methods) and not args.oracle_masks
    )
    # an absolute model root: Ray workers (on a cluster: other machines sharing the file system) may
    # start in another directory
    models_root = Path(args.models_root if args.models_root is not None else DEFAULT_ROOT).resolve()
    if args.provider and args.preset:
        raise InvalidInputError(
            f"--preset {args.preset} chooses the models of the default provider; --provider {args.provider} "
            "builds its own and does not receive it (the rows would be labelled with a preset they did not "
            "use): pass one of the two"
        )
    provider = (
        (_import_provider(args.provider) if args.provider else make_provider(preset, models_root, scene, device))
        if needs_models
        else None
    )
    tool_files = [o for o in getattr(args, "objects", ()) if str(o).lower().endswith(SUFFIXES)]
    options = {
        "provider": provider,
        "mask_source": "oracle" if args.oracle_masks else "learned",
        "scene": scene,
        "deploy_scene": deploy_scene,
        "tool_files": tool_files,
        "grasp_family": None if grasp_family == "none" else grasp_family,
    }
    if exp == "accuracy":
        subjects = [resolve_object(o) for o in args.objects]
        specs = acc.make_specs(
            subjects,
            methods,
            labels,
            n=n,
            skill_grasps=args.skill_grasps,
            seed=run_seed,
            protocols=list(args.protocols),
            options=options,
        )
        fn = acc.run_trial
        objects = subjects
    else:
        from skilladapt.sim.tasks import get_task

        subjects = list(args.tasks)
        objects = sorted({get_task(t).object_name for t in subjects})
        specs = tk.make_specs(exp, subjects, methods, labels, n=n, seed=run_seed, options=options)
        fn = tk.run_trial
    out_dir = Path(args.out) / exp
    store = ResultStore(out_dir / "trials.jsonl")
    todo = store.pending(specs, rerun_stale=args.rerun_stale)
    if provider is not None and todo:
        # train / load every model the trials need here, once, before the workers load them
        needed = sorted(
            {
                (s.subject if exp == "accuracy" else _object_of(s.subject), s.method if s.method in LEARNED else "rgb")
                for s in todo
                if s.method in LEARNED or (s.method in BASELINES and not args.oracle_masks)
            }
        )
        for obj, mod in needed:
            print(f"[models] {obj} / {mod} (preset {preset})", file=sys.stderr, flush=True)
            try:
                provider(obj, mod)
            except SegmentationQualityError as exc:  # e.g. depth of a specular spoon or a glass
                # its trials still run, and fail at once with this message (recorded per trial)
                print(f"[models] {obj} / {mod} refused: {exc}", file=sys.stderr, flush=True)
    t0 = time.time()
    records = run_trials(
        specs,
        fn,
        store,
        workers=args.workers,
        progress=not args.no_progress,
        desc=exp,
        rerun_stale=args.rerun_stale,
        address=args.ray_address,
    )
    wall = time.time() - t0
    label_order = [labels[m] for m in methods]
    md_cmd = "skilladapt bench " + " ".join(shlex.quote(a) for a in _argv_of(args))
    if exp == "accuracy":
        summary: dict[str, Any] = acc.summarise(records)
        md = acc.tables(summary, label_order)
        rows = acc.csv_rows(summary)
        plots = [] if args.no_plot else acc.plot(summary, label_order, str(out_dir / "accuracy"))
    else:
        summary = tk.summarise(records)
        md = tk.table(summary, label_order, exp) + tk.targets(summary, exp, label_order)
        rows = tk.csv_rows(summary)
        plots = [] if args.no_plot else [tk.plot(summary, label_order, exp, str(out_dir / f"{exp}.png"))]
    notes = []
    codes = sorted({str(r.get("code")) for r in records})
    if len(codes) > 1:
        notes.append(
            f"the cached trials come from {len(codes)} versions of the code ({', '.join(codes)}); "
            "rerun with --rerun-stale to bring them all to the current one"
        )
    if args.oracle_masks and any(m in BASELINES for m in methods):
        notes.append("baselines ran on the simulator's perfect (oracle) masks, not the learned segmenter")
    header = (
        f"## {exp}: {len(records)} trials ({len(todo)} run now in {wall:.0f} s, the rest from the cache)\n\n"
        f"command: `{md_cmd}`\n" + "".join(f"\nnote: {x}\n" for x in notes)
    )
    text = header + "\n" + md
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out_dir / "table.md", text.encode())
    atomic_write_json(
        out_dir / "summary.json",
        {
            "experiment": exp,
            "command": md_cmd,
            "trials_per_subject": n,
            "seed": args.seed,
            "split": args.split,
            "run_seed": run_seed,
            "methods": label_order,
            "subjects": subjects,
            "objects": objects,
            "preset": preset,
            "grasp_family": grasp_family,
            "mask_source": options["mask_source"],
            "n_records": len(records),
            "code": codes,
            "summary": summary,
            "plots": plots,
        },
    )
    _write_csv(out_dir / "summary.csv", rows)
    results = {
        "experiment": exp,
        "split": args.split,
        "seed": args.seed,
        "run_seed": run_seed,
        "command": md_cmd,
        "preset": preset,
        "grasp_family": grasp_family,
        "code": codes,
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "n_records": len(records),
        "rows": rows,
    }
    atomic_write_json(out_dir / "results.json", results)
    if args.publish is not None:
        args.publish.mkdir(parents=True, exist_ok=True)
        atomic_write_json(args.publish / f"{exp}.json", results)
    print(text)
    print(
        f"wrote {out_dir}/table.md, summary.json, summary.csv, results.json"
        + "".join(f", {Path(p).name}" for p in plots)
        + (f"; {args.publish / (exp + '.json')}" if args.publish is not None else "")
    )
    return 0


def _device(name: str) -> str | None:
    """``--device`` checked here, before any worker starts; None for the CPU (the default code path)."""
    from skilladapt.learning.device import resolve_device

    dev = resolve_device(name)
    return None if dev.type == "cpu" else str(dev)


def _import_provider(spec: str) -> Any:
    import importlib

    from skilladapt.errors import InvalidInputError

    mod, _, fn = spec.partition(":")
    try:
        return getattr(importlib.import_module(mod), fn)
    except (ImportError, AttributeError, ValueError) as exc:
        raise InvalidInputError(
            f"--provider {spec!r}: cannot import {fn!r} from {mod!r} ({exc}); expected MODULE:FUNC"
        ) from exc


def _object_of(task_name: str) -> str:
    from skilladapt.sim.tasks import get_task

    return get_task(task_name).object_name


def _argv_of(args: argparse.Namespace) -> list[str]:
    """A command line that reproduces this run."""
    a = [args.experiment, "--methods", *args.methods]
    if args.experiment == "accuracy":
        a += ["--objects", *args.objects, "--protocols", *args.protocols, "--skill-grasps", str(args.skill_grasps)]
    else:
        a += ["--tasks", *args.tasks]
    if args.trials is not None:
        a += ["--trials", str(args.trials)]
    a += ["--split", args.split, "--seed", str(args.seed)]
    if args.quick:
        a.append("--quick")
    if args.oracle_masks:
        a.append("--oracle-masks")
    if args.preset:
        a += ["--preset", args.preset]
    if args.provider:
        a += ["--provider", args.provider]
    if getattr(args, "grasp_family", "none") != "none":
        a += ["--grasp-family", args.grasp_family]
    if args.scene is not None:
        a += ["--scene", str(args.scene)]
    if getattr(args, "deploy_scene", None) is not None:
        a += ["--deploy-scene", str(args.deploy_scene)]
    if args.device != "cpu":
        a += ["--device", args.device]
    a += ["--workers", str(args.workers), "--out", str(args.out)]
    if args.ray_address:
        a += ["--ray-address", args.ray_address]
    return a


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    import io

    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys)
    w.writeheader()
    w.writerows(rows)
    atomic_write_bytes(path, buf.getvalue().encode())

"""Ray as the experiments' engine: trials and per-object trainings as Ray tasks (docs/ray.md).

:func:`run_trials_ray` has the contract of :func:`skilladapt.sim.experiments.runner.run_trials` (the same
cache, the same records, the same return value), with the trials run by :func:`skilladapt.fanout.run`:
locally (a Ray instance sized to the machine) or on an existing cluster (``address``). Only the driver
appends to ``trials.jsonl``, so an interrupted sweep resumes and a finished one re-renders instantly
whichever worker ran a trial. Each trial declares :data:`~skilladapt.sim.experiments.runner.TRIAL_THREADS`
CPUs and runs with that many torch threads, as in the process pool: the records do not depend on the
engine or the worker count.

:func:`train_objects` runs :func:`skilladapt.sim.learning.ensure_models` per (object, modality) as Ray
tasks of ``threads_per_task`` CPUs each (its torch threads), writing into one shared model root.

``python -m skilladapt.sim.experiments.engine --quick [bench accuracy options]`` measures the engine:
the same sweep once through the process pool (``runner.run_trials``, the reference) and once through
:func:`run_trials_ray`, into two fresh stores; it prints both wall times, whether the records are
identical (every field but the timing ones and ``code``, the sources' hash, reported apart) and writes
``docs/results/ray_engine.json``; ``--warm`` adds a third run on a Ray instance started beforehand. It never
trains: methods whose models are not cached are left out, with a message.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import shutil
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

from skilladapt import fanout
from skilladapt.sim.experiments.runner import TRIAL_THREADS, ResultStore, TrialSpec, _execute, run_trials

#: the memory a trial declares to Ray, MiB (a world, its renderer and one object's models: measured
#: ~0.5-1 GiB resident per pool worker); ``None`` would let Ray pack trials by CPU alone
TRIAL_MEMORY_MB: int | None = None


def _run_trial(fn: Callable[[TrialSpec], dict[str, Any]], spec: TrialSpec) -> dict[str, Any]:
    """One trial on a worker, stamped as the process pool stamps it (runner._execute)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    return _execute(fn, spec)


def run_trials_ray(
    specs: Sequence[TrialSpec],
    fn: Callable[[TrialSpec], dict[str, Any]],
    store: ResultStore,
    *,
    workers: int | None = 2,
    progress: bool = True,
    desc: str = "trials",
    rerun_stale: bool = False,
    address: str | None = None,
) -> list[dict[str, Any]]:
    """:func:`~skilladapt.sim.experiments.runner.run_trials` on Ray: run the specs not yet in ``store``
    (``fn`` a module-level function), append each record on the driver as it finishes, and return the
    records of all ``specs`` in order. ``workers``: the CPUs of the local instance (``address=None``) or
    at most that many trials at once on a cluster (``None``: all its CPUs); ``workers <= 1`` runs
    in-process."""
    todo = store.pending(specs, rerun_stale=rerun_stale)
    fanout.run(
        functools.partial(_run_trial, fn),
        todo,
        address=address,
        workers=workers,
        threads_per_task=TRIAL_THREADS,
        memory_mb=TRIAL_MEMORY_MB,
        progress=progress,
        desc=desc,
        on_result=lambda _spec, rec: store.append(rec),
        done_before=len(specs) - len(todo),
    )
    return store.get(specs)


# --------------------------------------------------------------------------------------------
# per-object training
# --------------------------------------------------------------------------------------------


def _train_one(job: tuple[str, str, str, str, Any]) -> dict[str, Any]:
    """One (object, modality) on a worker: :func:`skilladapt.sim.learning.ensure_models` into the shared root."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from skilladapt.sim import learning

    obj, modality, preset, root, scene = job
    t0 = time.perf_counter()
    models = learning.ensure_models(obj, modality, preset=preset, root=Path(root), scene=scene, progress=False)
    import torch

    return {
        "object": obj,
        "modality": modality,
        "models": str(models),
        "seconds": time.perf_counter() - t0,
        "threads": int(torch.get_num_threads()),
        "pid": os.getpid(),
    }


def _eef_ready(modality: str, preset: str, root: Path, scene: Any) -> bool:
    """Whether the modality's shared EEF collection and segmenter (one per robot and camera, used by
    every object) are already in ``root``: then its objects can train side by side from the start."""
    from skilladapt.sim import learning

    _, paths = learning._run_paths("eef", modality, preset, root, None, scene)
    return paths.eef_segmenter.is_dir() and (paths.eef_data / "manifest.json").exists()


def train_objects(
    objects: Sequence[str],
    modalities: Sequence[str],
    preset: str = "default",
    *,
    address: str | None = None,
    workers: int | None = None,
    threads_per_task: int = 2,
    models_root: str | Path | None = None,
    scene: Any = None,
    progress: bool = True,
) -> dict[tuple[str, str], Path]:
    """Train (or load) the models of every (object, modality) as Ray tasks of ``threads_per_task`` CPUs;
    returns their model dirs. Each task's torch threads are its declared CPUs, so with 2 cores and
    ``threads_per_task=2`` one trains at a time. ``models_root`` (default
    :data:`skilladapt.sim.learning.DEFAULT_ROOT`) must be on a file system every worker shares.

    The EEF data and segmenter of a modality are shared by all objects and written by the first
    training that needs them: when they are not cached yet, one object per modality trains first
    and the others follow, so two workers never write the same shared folder."""
    from tqdm.auto import tqdm

    from skilladapt.sim import learning

    root = Path(models_root if models_root is not None else learning.DEFAULT_ROOT).resolve()
    jobs = [
        (str(o), str(m), preset, str(root), scene) for o in dict.fromkeys(objects) for m in dict.fromkeys(modalities)
    ]
    leaders: list[Any] = []
    for m in dict.fromkeys(modalities):
        if not _eef_ready(m, preset, root, scene):
            leaders.append(next(j for j in jobs if j[1] == m))
    waves = [w for w in (leaders, [j for j in jobs if j not in leaders]) if w]
    out: dict[tuple[str, str], Path] = {}

    def done(job: Any, r: dict[str, Any]) -> None:
        out[(r["object"], r["modality"])] = Path(r["models"])
        what = f"{r['object']} / {r['modality']} ({preset})"
        tqdm.write(f"[train] {what}: {r['seconds']:.0f} s, {r['threads']} threads -> {r['models']}", file=sys.stderr)

    for i, wave in enumerate(waves):
        names = ", ".join(f"{j[0]}/{j[1]}" for j in wave)
        tqdm.write(f"[train] {'shared EEF steps first: ' if wave is leaders else ''}{names}", file=sys.stderr)
        fanout.run(
            _train_one,
            wave,
            address=address,
            workers=workers,
            threads_per_task=threads_per_task,
            progress=progress,
            desc="train",
            on_result=done,
            done_before=sum(len(w) for w in waves[:i]),
        )
    return out


# --------------------------------------------------------------------------------------------
# the engine benchmark
# --------------------------------------------------------------------------------------------

#: record fields that measure time (they differ between any two runs); all others must match
TIMING_FIELDS = frozenset({"align_wall_s", "wall_s", "seconds", "elapsed_s"})


def strip_timing(x: Any) -> Any:
    """``x`` without its timing fields (any key in :data:`TIMING_FIELDS` or containing ``wall``)."""
    if isinstance(x, dict):
        return {k: strip_timing(v) for k, v in x.items() if k not in TIMING_FIELDS and "wall" not in k}
    if isinstance(x, list):
        return [strip_timing(v) for v in x]
    return x


def _max_abs_diff(a: Any, b: Any) -> float:
    """The largest absolute difference between the numbers of two records of one shape (inf where
    anything else differs)."""
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return float("inf")
        return max((_max_abs_diff(a[k], b[k]) for k in a), default=0.0)
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return float("inf")
        return max((_max_abs_diff(x, y) for x, y in zip(a, b, strict=True)), default=0.0)
    if isinstance(a, int | float) and isinstance(b, int | float) and not isinstance(a, bool):
        return abs(float(a) - float(b))
    return 0.0 if a == b else float("inf")


def _bench_specs(argv: Sequence[str]) -> tuple[Any, list[TrialSpec], Callable[[TrialSpec], dict[str, Any]], list[str]]:
    """The specs ``skilladapt bench accuracy ARGV`` would run (its own parser and defaults), without the
    methods whose models are not cached (it must not train); returns (args, specs, fn, notes)."""
    from skilladapt.sim import splits
    from skilladapt.sim.descriptions import resolve_object
    from skilladapt.sim.experiments import accuracy as acc
    from skilladapt.sim.experiments import cli
    from skilladapt.sim.experiments.methods import BASELINES, LEARNED, check_methods, make_provider

    args = cli.build_parser().parse_args(["bench", "accuracy", *argv])
    methods = check_methods(args.methods)
    preset = args.preset or ("tiny" if args.quick else "default")
    n = args.trials if args.trials is not None else (cli.QUICK_TRIALS if args.quick else cli.DEFAULT_TRIALS)["accuracy"]
    objects = [resolve_object(o) for o in args.objects]
    notes: list[str] = []
    missing = _missing_models(objects, methods, preset, args.models_root, args.oracle_masks)
    if missing:
        drop = {m for m in methods if any(mod == (m if m in LEARNED else "rgb") for _, mod in missing)}
        drop = {m for m in drop if m in LEARNED or (m in BASELINES and not args.oracle_masks)}
        notes.append(
            f"models not cached (preset {preset}, root {args.models_root or 'artifacts/models'}): "
            + ", ".join(f"{o}/{m}" for o, m in missing)
            + f"; this benchmark never trains, so it leaves out {', '.join(sorted(drop))}"
        )
        methods = [m for m in methods if m not in drop]
    labels = cli._labels(methods, preset, args.oracle_masks)
    needs = any(m in LEARNED for m in methods) or (any(m in BASELINES for m in methods) and not args.oracle_masks)
    root = None if args.models_root is None else Path(args.models_root).resolve()  # the workers' cwd may differ
    provider = make_provider(preset, root) if needs else None
    options: dict[str, Any] = {
        "provider": provider,
        "mask_source": "oracle" if args.oracle_masks else "learned",
        "scene": None,
        "tool_files": [],
    }
    specs = acc.make_specs(
        objects,
        methods,
        labels,
        n=n,
        skill_grasps=args.skill_grasps,
        seed=splits.run_seed_of(args),
        protocols=list(args.protocols),
        options=options,
    )
    if provider is not None:  # load the models in the driver first, as the bench command does
        for obj in objects:
            for mod in sorted({m if m in LEARNED else "rgb" for m in methods if m in LEARNED or m in BASELINES}):
                provider(obj, mod)
    args.methods = methods
    return args, specs, acc.run_trial, notes


def _missing_models(
    objects: Sequence[str], methods: Sequence[str], preset: str, root: Path | None, oracle_masks: bool
) -> list[tuple[str, str]]:
    from skilladapt.sim import learning
    from skilladapt.sim.experiments.methods import BASELINES, LEARNED

    mods = sorted(
        {m for m in methods if m in LEARNED}
        | ({"rgb"} if any(m in BASELINES for m in methods) and not oracle_masks else set())
    )
    out = []
    for obj in objects:
        for mod in mods:
            _, paths = learning._run_paths(obj, mod, preset, root or learning.DEFAULT_ROOT, None, None)
            if not learning.models_ready(paths):
                out.append((obj, mod))
    return out


def benchmark(
    argv: Sequence[str],
    *,
    out: Path,
    publish: Path | None,
    workers: int = 2,
    address: str | None = None,
    warm: bool = False,
) -> dict[str, Any]:
    """The process pool and Ray, side by side on the same sweep; returns (and publishes) the figures."""
    args, specs, fn, notes = _bench_specs(argv)
    for n in notes:
        print(f"[engine] {n}", file=sys.stderr, flush=True)
    if not specs:
        print("[engine] nothing to run: skipped", file=sys.stderr)
        return {"skipped": True, "notes": notes}
    runs: dict[str, Any] = {}
    records: dict[str, list[dict[str, Any]]] = {}
    load_before = os.getloadavg()[0]
    engines: list[tuple[str, Any]] = [("process_pool", run_trials), ("ray", run_trials_ray)]
    if warm:
        engines.append(("ray_warm", run_trials_ray))
    for name, engine in engines:
        folder = out / name
        shutil.rmtree(folder, ignore_errors=True)  # a fresh store: every trial runs
        store = ResultStore(folder / "trials.jsonl")
        kw: dict[str, Any] = {"address": address} if engine is run_trials_ray else {}
        started = name == "ray_warm" and fanout._start_ray(address, workers)  # outside the timing
        t0 = time.perf_counter()
        recs = engine(specs, fn, store, workers=workers, progress=not args.no_progress, desc=name, **kw)
        wall = time.perf_counter() - t0
        if started:
            import ray

            ray.shutdown()
        records[name] = ResultStore(store.path).get(specs)  # as written (JSON), as a later run reads them
        runs[name] = {"wall_s": round(wall, 2), "trials": len(recs), "workers": workers}
        print(f"[engine] {name}: {len(recs)} trials in {wall:.1f} s", file=sys.stderr, flush=True)
    # ``code`` is the hash of the sources each worker read when it started: it differs only when the
    # working tree was edited between the two runs, which says nothing about the engines; reported apart
    codes = {k: sorted({str(r.get("code")) for r in records[k]}) for k in records}
    same = {k: [{f: v for f, v in strip_timing(r).items() if f != "code"} for r in recs] for k, recs in records.items()}
    a = same["process_pool"]
    identical = all(len(x) == len(specs) and x == a for x in same.values())
    differing = sorted(
        {f for x in same.values() for r, q in zip(a, x, strict=False) for f in set(r) | set(q) if r.get(f) != q.get(f)}
    )
    unequal = [(r, q) for x in same.values() for r, q in zip(a, x, strict=False) if r != q]
    deviation = max((_max_abs_diff(r, q) for r, q in unequal), default=0.0)
    ratio = runs["ray"]["wall_s"] / max(runs["process_pool"]["wall_s"], 1e-9)
    import ray

    result = {
        "what": "the same sweep through the process pool (runner.run_trials) and Ray (engine.run_trials_ray), "
        "each into a fresh store; the Ray time includes starting and stopping the local instance",
        "command": "python -m skilladapt.sim.experiments.engine " + " ".join([*argv, "--workers", str(workers)]),
        "bench_args": ["accuracy", *argv],
        "methods": list(args.methods),
        "objects": list(args.objects),
        "n_trials": len(specs),
        "runs": runs,
        "ray_over_pool": round(ratio, 3),
        "ray_minus_pool_s": round(runs["ray"]["wall_s"] - runs["process_pool"]["wall_s"], 2),
        "target_ratio": 1.1,
        "records_identical": identical,
        "fields_differing": differing,
        "records_differing": len(unequal),
        "methods_differing": sorted({str(r.get("label")) for r, _ in unequal}),
        "max_abs_difference": deviation,
        "timing_fields_ignored": [*sorted(TIMING_FIELDS), "*wall*"],
        "code": codes,
        "same_code": codes["process_pool"] == codes["ray"],
        "ray_version": ray.__version__,
        "cpus": os.cpu_count(),
        "load_1min_before": round(load_before, 2),
        "load_1min_after": round(os.getloadavg()[0], 2),
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "notes": notes,
    }
    print(
        json.dumps(
            {
                k: result[k]
                for k in (
                    "runs",
                    "ray_over_pool",
                    "records_identical",
                    "methods_differing",
                    "max_abs_difference",
                    "code",
                )
            },
            indent=1,
        )
    )
    if publish is not None:
        from skilladapt.io import atomic_write_json

        publish.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_json(publish, result)
        print(f"wrote {publish}")
    return result


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m skilladapt.sim.experiments.engine",
        description="time the process pool against Ray on one accuracy sweep "
        "(the other options are skilladapt bench accuracy's)",
    )
    ap.add_argument("--workers", type=int, default=2, help="workers of both engines (default 2)")
    ap.add_argument("--ray-address", default=None, help="an existing Ray cluster (default: a local instance)")
    ap.add_argument("--bench-out", type=Path, default=Path("out/engine"), help="the two stores (default out/engine)")
    ap.add_argument("--publish", type=Path, default=Path("docs/results/ray_engine.json"), help="where the figures go")
    ap.add_argument("--no-publish", action="store_true")
    ap.add_argument("--warm", action="store_true", help="also time Ray on an instance started beforehand")
    ours, rest = ap.parse_known_args(sys.argv[1:] if argv is None else argv)
    if not any(a == "--objects" for a in rest):
        rest = [*rest, "--objects", "hammer"]  # one object: the quick sweep's first
    benchmark(
        rest,
        out=ours.bench_out,
        publish=None if ours.no_publish else ours.publish,
        workers=ours.workers,
        address=ours.ray_address,
        warm=ours.warm,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

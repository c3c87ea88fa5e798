"""``skilladapt bench report``: read an experiment's trial cache again, without simulating.

The trials come from the experiments' result store (:class:`~skilladapt.sim.experiments.runner.ResultStore`:
``<out>/<experiment>/trials.jsonl``, the latest record of a key wins). Three views:

* ``table`` (default): the experiment's tables (accuracy: per-object rows, symmetry-aware rows,
  averages; peg / tasks: success per task and method) over every cached trial, or those of
  ``--labels`` / ``--subjects``;
* ``grasp-range``: success per method, split by how far the deployment grasp is from the skill
  grasp (within the accuracy benchmark's range, <= 25° and <= 3 cm; the rest of the trained
  range, <= 45°; beyond it);
* ``error-axes``: where a method's corrective transforms go wrong: the error of C, ``E = C_true⁻¹ · C_est``,
  per axis of the EEF frame (mean ± std of its rotation vector, degrees, and its translation, mm),
  per grasp-change bin. A mean far from zero against a small spread is a bias, not noise.
"""

from __future__ import annotations

import argparse
import collections
from pathlib import Path
from typing import Any

import numpy as np

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3

EXPERIMENTS = ("accuracy", "peg", "tasks")
VIEWS = ("table", "grasp-range", "error-axes")
RANGE_BINS = ("≤ 25° and ≤ 3 cm", "other, ≤ 45°", "> 45°")
AXIS_BINS = ((0.0, 25.0), (25.0, 45.0), (45.0, 65.0), (65.0, 91.0))


def load_records(
    path: Path, labels: list[str] | None = None, subjects: list[str] | None = None
) -> list[dict[str, Any]]:
    from skilladapt.sim.experiments.runner import ResultStore

    path = Path(path)
    if not path.exists():
        raise InvalidInputError(f"no trial cache at {path}; run the experiment first (skilladapt bench ...)")
    recs = list(ResultStore(path).records.values())
    return [
        r for r in recs if (not labels or r.get("label") in labels) and (not subjects or r.get("subject") in subjects)
    ]


def grasp_range_table(records: list[dict[str, Any]]) -> str:
    counts: dict[tuple[str, str], list[int]] = collections.defaultdict(lambda: [0, 0])
    for r in records:
        deg, mm = r["grasp_change_deg"], r["grasp_change_mm"]
        b = RANGE_BINS[0] if deg <= 25 and mm <= 30 else RANGE_BINS[1] if deg <= 45 else RANGE_BINS[2]
        counts[(r["label"], b)][0] += int(bool(r["success"]))
        counts[(r["label"], b)][1] += 1
    lines = ["| method | " + " | ".join(RANGE_BINS) + " |", "|---|" + "---|" * len(RANGE_BINS)]
    for m in sorted({k[0] for k in counts}):
        cells = [
            f"{100 * counts[(m, b)][0] / max(1, counts[(m, b)][1]):.0f} % ({counts[(m, b)][1]})" for b in RANGE_BINS
        ]
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def error_axes_table(records: list[dict[str, Any]], label: str) -> str:
    rows: dict[int, list[np.ndarray]] = {i: [] for i in range(len(AXIS_BINS))}
    for r in records:
        if r["label"] != label or r.get("C_est") is None or not r.get("aligned", True):
            continue
        E = se3.inverse(np.asarray(r["C_true"], float)) @ np.asarray(r["C_est"], float)
        v = np.concatenate([np.degrees(se3.so3_log(E[None, :3, :3])[0]), E[:3, 3] * 1000.0])
        for i, (lo, hi) in enumerate(AXIS_BINS):
            if lo <= r["grasp_change_deg"] < hi:
                rows[i].append(v)
    if not any(rows.values()):
        raise InvalidInputError(f"no aligned trials labelled {label!r}")
    axes = [f"about E {a} (°)" for a in "xyz"] + [f"along E {a} (mm)" for a in "xyz"]
    lines = [
        f"{label}: error of C = C_true⁻¹ · C_est in the EEF frame, mean ± std per grasp change",
        "| grasp change | n | " + " | ".join(axes) + " |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for i, (lo, hi) in enumerate(AXIS_BINS):
        if not rows[i]:
            continue
        a = np.array(rows[i])
        cells = [f"{m:+.1f} ± {s:.1f}" for m, s in zip(a.mean(axis=0), a.std(axis=0), strict=True)]
        lines.append(f"| {lo:.0f}–{min(hi, 90):.0f}° | {len(a)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def summary_table(experiment: str, records: list[dict[str, Any]]) -> str:
    from skilladapt.sim.experiments import accuracy as acc
    from skilladapt.sim.experiments import tasks as tk

    labels = list(dict.fromkeys(r["label"] for r in records))
    if experiment == "accuracy":
        return acc.tables(acc.summarise(records), labels)
    summary = tk.summarise(records)
    return tk.table(summary, labels, experiment) + tk.targets(summary, experiment, labels)


def report(args: argparse.Namespace) -> int:
    path = args.trials if args.trials is not None else Path(args.out) / args.experiment / "trials.jsonl"
    view = args.view
    if args.error_axes is not None:
        view = "error-axes"
    records = load_records(path, args.labels, args.subjects)
    if view == "error-axes" and args.error_axes is None:
        raise InvalidInputError("the error-axes view needs --error-axes LABEL (a method label as in the tables)")
    if not records:
        raise InvalidInputError(f"no trials in {path}" + (" match the filters" if args.labels or args.subjects else ""))
    print(f"{path}: {len(records)} trials")
    if view == "table":
        print(summary_table(args.experiment, records))
    elif view == "grasp-range":
        print(grasp_range_table(records))
    else:
        print(error_axes_table(records, args.error_axes))
    return 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("experiment", choices=EXPERIMENTS, help="the experiment whose trials to read")
    p.add_argument(
        "--view",
        choices=VIEWS,
        default="table",
        help="table: the experiment's tables; grasp-range: success by grasp change; "
        "error-axes: the error of C per EEF axis (needs --error-axes LABEL)",
    )
    p.add_argument(
        "--error-axes",
        default=None,
        metavar="LABEL",
        help="the error-axes view of this method label (as in the tables, e.g. rgbd@wide)",
    )
    p.add_argument("--labels", nargs="+", default=None, metavar="LABEL", help="keep only these method labels")
    p.add_argument("--subjects", nargs="+", default=None, metavar="NAME", help="keep only these objects or tasks")
    p.add_argument("--out", type=Path, default=Path("out/experiments"), help="output root (default out/experiments)")
    p.add_argument(
        "--trials",
        type=Path,
        default=None,
        metavar="PATH",
        help="a trials.jsonl to read instead of OUT/EXPERIMENT/trials.jsonl",
    )

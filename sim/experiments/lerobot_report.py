"""The LeRobot experiment's table: the cells ``skilladapt eval-policy`` wrote, in one results file.

``scripts/lerobot_experiment.sh`` records a task's demonstrations, trains the committed state-only ACT
and evaluates it cell by cell (``<out>/eval/<task>/<cell>.json``); this gathers those cells, with the
recording's and the training's wall time, into ``docs/results/lerobot_<task>.json`` and prints the
table of ``docs/lerobot.md``.

    python -m skilladapt.sim.experiments.lerobot_report out/lerobot/spoon --recorded spoon \\
        --out docs/results/lerobot_spoon.json
"""

from __future__ import annotations

import argparse
import datetime
import json
import subprocess
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: the cells, in the table's order: (file stem, what it is, the eval-policy options)
CELLS = (
    ("skill_none", "skill grasp, no adaptation", "--grasp skill --aligner none"),
    ("sampled_none", "new grasp, no adaptation", "--grasp sampled --aligner none"),
    ("sampled_learned", "new grasp, learned C (the adapter's confidence gate)", "--grasp sampled --aligner learned"),
    (
        "sampled_learned0",
        "new grasp, learned C (every alignment used)",
        "--grasp sampled --aligner learned --min-confidence 0",
    ),
    ("sampled_oracle", "new grasp, exact C (oracle)", "--grasp sampled --aligner oracle"),
)


def _seconds(path: Path) -> float | None:
    try:
        return float(json.loads(path.read_text())["seconds"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def cell_summary(records: list[dict[str, Any]], seconds: float, command: str) -> dict[str, Any]:
    """One cell: its success rate, why episodes failed, and the learned C's median error."""
    out: dict[str, Any] = {
        "n": len(records),
        "success": float(np.mean([bool(r.get("success")) for r in records])) if records else 0.0,
        "command": command,
        "refused": sum(1 for r in records if "refused" in r),
        "rejected_by_guard": sum(1 for r in records if "rejected" in r),
        "seconds": round(float(seconds), 1),
    }
    mm = [float(r["C_error_mm"]) for r in records if "C_error_mm" in r]
    deg = [float(r["C_error_deg"]) for r in records if "C_error_deg" in r]
    if mm:
        out["C_error_mm_median"] = round(float(np.median(mm)), 2)
        out["C_error_deg_median"] = round(float(np.median(deg)), 2)
    out["episodes"] = records
    return out


def gather(root: Path, modality: str) -> dict[str, dict[str, Any]]:
    """``{task: {cell: summary}}`` of every cell file under ``root/eval``."""
    tasks: dict[str, dict[str, Any]] = {}
    for task_dir in sorted(p for p in (root / "eval").iterdir() if p.is_dir()):
        cells: dict[str, Any] = {}
        for stem, _, opts in CELLS:
            f = task_dir / f"{stem}.json"
            if not f.is_file():
                continue
            data = json.loads(f.read_text())
            extra = f" --modality {modality}" if "learned" in stem else ""
            command = (
                f"skilladapt eval-policy --policy <pretrained_model> --task {task_dir.name} {opts}{extra} "
                f"--episodes {data['summary']['episodes']} --split {data['summary']['split']}"
            )
            cells[stem] = cell_summary(data["episodes"], data["summary"]["seconds"], command)
        if cells:
            tasks[task_dir.name] = cells
    return tasks


def table(tasks: dict[str, dict[str, Any]]) -> str:
    """The markdown table: one row per cell, one column per task."""
    names = list(tasks)
    lines = ["| condition | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for stem, label, _ in CELLS:
        row = []
        for t in names:
            c = tasks[t].get(stem)
            if c is None:
                row.append("—")
                continue
            notes = [f"{c['refused']} refused"] if c["refused"] else []
            if c["rejected_by_guard"]:
                notes.append(f"{c['rejected_by_guard']} stopped by the guard")
            if "C_error_mm_median" in c and stem != "sampled_oracle":
                notes.append(f"C error median {c['C_error_mm_median']:.1f} mm / {c['C_error_deg_median']:.1f}°")
            row.append(f"{100 * c['success']:.0f} %" + (f" ({'; '.join(notes)})" if notes else ""))
        if any(r != "—" for r in row):
            lines.append(f"| {label} | " + " | ".join(row) + " |")
    return "\n".join(lines)


def _code_version() -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def policy_inputs(root: Path) -> str:
    """The trained policy's input features (``name shape``), from its saved config; ``?`` without one."""
    cfg = root / "train" / "checkpoints" / "last" / "pretrained_model" / "config.json"
    try:
        features = json.loads(cfg.read_text())["input_features"]
        return ", ".join(f"{k} {'x'.join(str(n) for n in v['shape'])}" for k, v in features.items())
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return "?"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m skilladapt.sim.experiments.lerobot_report", description=__doc__)
    ap.add_argument("root", type=Path, help="the experiment's folder (scripts/lerobot_experiment.sh's OUT)")
    ap.add_argument("--recorded", required=True, help="the task the demonstrations were recorded on")
    ap.add_argument("--modality", default="depth", help="the learned models' streams")
    ap.add_argument(
        "--config",
        default="integrations/lerobot/configs/act_state.json",
        help="the lerobot-train config the policy was trained with",
    )
    ap.add_argument("--image-size", type=int, nargs=2, default=(0, 0), help="the recorded camera's H W (0 0: none)")
    ap.add_argument("--out", type=Path, default=None, help="the results file (JSON)")
    args = ap.parse_args(argv)
    tasks = gather(args.root, args.modality)
    dataset_info = args.root / "dataset" / "meta" / "info.json"
    episodes = None
    if dataset_info.is_file():
        episodes = json.loads(dataset_info.read_text()).get("total_episodes")
    result = {
        "experiment": f"lerobot_{args.recorded}",
        "date": datetime.date.today().isoformat(),
        "code": _code_version(),
        "policy": (
            f"ACT, inputs {policy_inputs(args.root)} ({args.config}), lerobot-train on episodes recorded by "
            f"`skilladapt record --task {args.recorded} --image-size {args.image_size[0]} {args.image_size[1]}` "
            "(noise 0.5 mm / 0.2 deg, no start jitter)"
        ),
        "recorded_episodes": episodes,
        "record_seconds": _seconds(args.root / "record.json"),
        "train_seconds": _seconds(args.root / "train.json"),
        "learned_models": f"{args.modality}, default preset (collection +-45 deg), honest rig",
        "split": "test",
        "start": (
            "each episode starts at the skill's first EEF pose rewritten by the C of its cell "
            "(none: the identity; learned: the estimate; oracle: the exact C)"
        ),
        "tasks": tasks,
    }
    print(table(tasks))
    if args.out is not None:
        from skilladapt.io import atomic_write_json

        atomic_write_json(args.out, result)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

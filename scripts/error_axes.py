"""Where a method's corrective transforms go wrong: the error of C, per axis of the EEF frame, split
by how far the deployment grasp is from the skill grasp.

For each trial with an alignment, the error is ``E = C_true⁻¹ · C_est`` (EEF frame); this prints,
per grasp-change bin, the mean and the spread of E's rotation vector (degrees about E x, E y, E z)
and of its translation (mm). A mean far from zero against a small spread is a bias, not noise.

Usage: .venv/bin/python scripts/error_axes.py out/experiments/peg/trials.jsonl LABEL [SUBJECT ...]
(LABEL: a method label as in the tables, e.g. ``rgbd@wide``; SUBJECTs keep only those tasks)
"""

from __future__ import annotations

import json
import sys

import numpy as np

from skilladapt.geometry import se3

BINS = ((0.0, 25.0), (25.0, 45.0), (45.0, 65.0), (65.0, 91.0))


def main(path: str, label: str, subjects: list[str] | None = None) -> None:
    records = {}
    with open(path) as f:
        for line in f:
            r = json.loads(line)
            records[r["key"]] = r  # the latest record of a key wins, as in the experiment runner
    rows: dict[int, list[np.ndarray]] = {i: [] for i in range(len(BINS))}
    for r in records.values():
        if r["label"] != label or r.get("C_est") is None or not r.get("aligned", True):
            continue
        if subjects and r["subject"] not in subjects:
            continue
        E = se3.inverse(np.asarray(r["C_true"], float)) @ np.asarray(r["C_est"], float)
        v = np.concatenate([np.degrees(se3.so3_log(E[None, :3, :3])[0]), E[:3, 3] * 1000.0])
        for i, (lo, hi) in enumerate(BINS):
            if lo <= r["grasp_change_deg"] < hi:
                rows[i].append(v)
    if not any(rows.values()):
        raise SystemExit(f"no aligned trials labelled {label!r} in {path}")
    print(f"{label}: error of C = C_true⁻¹ · C_est in the EEF frame, mean ± std per grasp change")
    axes = [f"about E {a} (°)" for a in "xyz"] + [f"along E {a} (mm)" for a in "xyz"]
    print("| grasp change | n | " + " | ".join(axes) + " |")
    print("|---|---|---|---|---|---|---|---|")
    for i, (lo, hi) in enumerate(BINS):
        if not rows[i]:
            continue
        a = np.array(rows[i])
        cells = [f"{m:+.1f} ± {s:.1f}" for m, s in zip(a.mean(axis=0), a.std(axis=0), strict=True)]
        print(f"| {lo:.0f}–{min(hi, 90):.0f}° | {len(a)} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    if len(sys.argv) < 3:
        raise SystemExit(__doc__)
    main(sys.argv[1], sys.argv[2], sys.argv[3:] or None)

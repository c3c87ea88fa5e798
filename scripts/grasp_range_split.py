"""Success of an experiment's trials split by how far the deployment grasp is from the skill grasp.

The learned aligners are trained on displacements within ±45° of the reference grasp; the peg and
task benchmarks draw grasps up to 90°. This prints, per method, the success within the accuracy
benchmark's range (≤ 25° and ≤ 3 cm), the rest of the trained range (≤ 45°) and beyond it.

Usage: .venv/bin/python scripts/grasp_range_split.py out/experiments/peg/trials.jsonl [SUBJECT ...]
(rows are method labels, so ``rgbd@wide`` is its own row; SUBJECTs keep only those tasks)
"""

from __future__ import annotations

import collections
import json
import sys

BINS = ("≤ 25° and ≤ 3 cm", "other, ≤ 45°", "> 45°")


def main(path: str, subjects: list[str] | None = None) -> None:
    records = {}
    with open(path) as f:
        for line in f:
            r = json.loads(line)
            records[r["key"]] = r  # the latest record of a key wins, as in the experiment runner
    counts: dict[tuple[str, str], list[int]] = collections.defaultdict(lambda: [0, 0])
    for r in records.values():
        if subjects and r["subject"] not in subjects:
            continue
        deg, mm = r["grasp_change_deg"], r["grasp_change_mm"]
        b = BINS[0] if deg <= 25 and mm <= 30 else BINS[1] if deg <= 45 else BINS[2]
        counts[(r["label"], b)][0] += int(bool(r["success"]))
        counts[(r["label"], b)][1] += 1
    print("| method | " + " | ".join(BINS) + " |")
    print("|---|" + "---|" * len(BINS))
    for m in sorted({k[0] for k in counts}):
        cells = [f"{100 * counts[(m, b)][0] / max(1, counts[(m, b)][1]):.0f} % ({counts[(m, b)][1]})" for b in BINS]
        print(f"| {m} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])

"""Study: does a second alignment from another EEF start pose tell a wrong answer from a right one?

A study, not shipped (research/README.md). The gate's signals are calibrated on emulated grasps
that keep the reference fingers; at real regrasps the fingers cover other parts of the object and
the mask, area and ``f``/``g`` signals rise on right answers too. Two alignments of the same grasp
from two start poses should agree when both are right, whatever the fingers cover; the hope was
that a wrong one would not land twice on the same answer. Measured (research/README.md): mostly it
does, since the errors are the models' bias at these grasps, so the signal was not kept.

``record`` is a model provider for the experiments (``skilladapt bench tasks|accuracy --provider
research.restart_gate:record``): the default provider's aligner, asked a second time from
``REALIGN_OFFSETS[0]`` (the offset ``GraspAdapter(realign_attempts=...)`` asks from first) after
every alignment. The first answer is returned unchanged, so ``C`` and success are the default
method's; its signals gain ``restart_mm`` / ``restart_deg`` (the two answers' distance, EEF
frame) and ``second_*`` (the second alignment's own signals). Robot time: both alignments' (the
default 2 s budget each stays within the paper's 5 s). ::

    skilladapt bench tasks --methods rgb --trials 20 --split tune --seed 0 --workers 2 \\
        --grasp-family planar --provider research.restart_gate:record --out out/restart/tune
    PYTHONPATH=. python -m research.restart_gate out/restart/tune/tasks/trials.jsonl 2 1.5
"""

from __future__ import annotations

import math
from typing import Any

from skilladapt.adaptation.adapter import REALIGN_OFFSETS
from skilladapt.adaptation.aligner import Alignment
from skilladapt.geometry import se3
from skilladapt.learning.confidence import is_bad
from skilladapt.sim.experiments.methods import learned_provider


def _asked_twice(aligner: Any) -> Any:
    first_align = aligner.align

    def align(robot: Any, camera: Any, **kw: Any) -> Alignment:
        kw.pop("start_offset", None)
        a = first_align(robot, camera, **kw)
        b = first_align(robot, camera, start_offset=REALIGN_OFFSETS[0], **kw)
        m, rad = se3.pose_distance(a.X_eef, b.X_eef)
        signals = dict(a.info.get("signals") or {})
        signals.update(restart_mm=1e3 * m, restart_deg=math.degrees(rad))
        signals.update({f"second_{k}": float(v) for k, v in (b.info.get("signals") or {}).items()})
        signals["second_confidence"] = float(b.confidence)
        return Alignment(a.X_eef, a.confidence, {**a.info, "signals": signals})

    aligner.align = align
    return aligner


def record(object_name: str, modality: str) -> Any:
    aligner, segment = learned_provider(object_name, modality)
    return _asked_twice(aligner), segment


def table(trials: str, mm: float = 2.0, deg: float = 1.5) -> dict[str, Any]:
    """Per object, of a ``record`` run's deployed alignments: how many bad ones (``C`` beyond 5 mm / 3°,
    symmetry-aware) the two answers' distance flags beyond ``mm`` or ``deg``, and how many right ones."""
    import json
    from pathlib import Path

    from research.gate_mask import rows

    subjects = sorted({json.loads(line)["subject"] for line in Path(trials).read_text().splitlines()})
    out: dict[str, Any] = {"trials": trials, "restart_mm": mm, "restart_deg": deg, "objects": {}}
    for subject in subjects:
        rs = [r for r in rows(Path(trials), subject) if not r.get("refused")]
        flagged = [r["signals"]["restart_mm"] > mm or r["signals"]["restart_deg"] > deg for r in rs]
        bad = [is_bad(r["err_mm"], r["err_deg"]) for r in rs]
        out["objects"][subject] = {
            "n": len(rs),
            "bad_flagged": sum(f and b for f, b in zip(flagged, bad, strict=True)),
            "n_bad": sum(bad),
            "good_flagged": sum(f and not b for f, b in zip(flagged, bad, strict=True)),
            "n_good": len(rs) - sum(bad),
        }
    for k in ("bad_flagged", "n_bad", "good_flagged", "n_good"):
        out[k] = sum(o[k] for o in out["objects"].values())
    return out


if __name__ == "__main__":
    import json
    import sys

    if len(sys.argv) not in (2, 4):
        raise SystemExit("PYTHONPATH=. python -m research.restart_gate TRIALS.jsonl [MM DEG]")
    print(json.dumps(table(sys.argv[1], *map(float, sys.argv[2:]))))

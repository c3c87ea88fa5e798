"""Study: the reference-mask signal compared away from the gripper as each view shows it, against
the earlier rule (away from the reference EEF mask's whole region, which covers the tool it holds).

From one run: during the study the aligner recorded both, ``ref_mask_miss`` and the earlier rule
as ``ref_mask_miss_near_eef``, in its calibration records as in every trial. To run it again, put
back in ``VisualServoAligner.signals``, after ``ref_mask_miss``, the one line::

    out["ref_mask_miss_near_eef"] = _mask_miss(ref, mask, ~_grown(self.eef_reference_mask, ref.shape))

then calibrate the models again (``skilladapt calibrate``) and run the bench; the line breaks the
test that an alignment reports exactly :data:`~skilladapt.learning.confidence.SIGNALS`. Each
rule gets its own thresholds, fitted as the calibration fits them (``calibrate`` on the
calibration's right answers), and both gates judge the same deployed alignments of a
``skilladapt bench tasks`` run: an alignment is bad beyond 5 mm / 3° of ``C`` (symmetry-aware for an
object with a symmetry axis), flagged when its confidence is below 0.5.

    PYTHONPATH=. python -m research.gate_mask MODEL_DIR TRIALS.jsonl [MODEL_DIR TRIALS.jsonl ...]
"""

from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from skilladapt.geometry.metrics import symmetric_pose_errors
from skilladapt.learning.bundle import read_bundle
from skilladapt.learning.confidence import ConfidenceModel, calibrate, is_bad

OLD = "ref_mask_miss_near_eef"


def right_signals(records: list[dict[str, Any]]) -> list[dict[str, float]]:
    """The signals of a calibration's right answers (the reference alignment and refusals left out),
    the ones ``calibrate`` fits the thresholds on."""
    return [
        r["signals"]
        for r in records
        if not r.get("reference") and not r.get("refused") and not is_bad(r["err_mm"], r["err_deg"])
    ]


def gates(model_dir: Path) -> dict[str, ConfidenceModel]:
    """The deployed confidence model ("new") and the same calibration with the earlier mask rule."""
    conf = json.loads((model_dir / "confidence.json").read_text())
    good = right_signals(conf["calibration"]["records"])
    new = calibrate(good)
    old = calibrate([{**s, "ref_mask_miss": s[OLD]} for s in good if OLD in s])
    deployed = ConfidenceModel.from_json(conf)
    if any(abs(new.thresholds[k] - v) > 1e-9 for k, v in deployed.thresholds.items()):
        raise SystemExit(f"{model_dir}: refitting does not reproduce confidence.json's thresholds")
    return {"new": new, "old": old}


def rows(trials: Path, subject: str) -> list[dict[str, Any]]:
    """The deployed alignments of ``subject`` in a trials file: errors of ``C``, signals, success."""
    from skilladapt.sim.objects import get_object

    out = []
    for line in trials.read_text().splitlines():
        t = json.loads(line)
        info = t.get("deploy_info") or {}
        if t.get("subject") != subject:
            continue
        if not t.get("aligned") or "signals" not in info:  # it raised instead of answering: flagged
            out.append({"refused": True, "success": bool(t.get("success"))})
            continue
        axis = get_object(t["subject"]).symmetry_axis
        e = symmetric_pose_errors(np.array([t["C_est"]]), np.array([t["C_true"]]), np.array([t["D"]]), axis)
        out.append(
            {
                "err_mm": float(e.translation_mm[0]),
                "err_deg": float(e.angle_deg[0]),
                "signals": info["signals"],
                "success": bool(t.get("success")),
            }
        )
    return out


def _as(rule: str, signals: dict[str, float]) -> dict[str, float]:
    """The signals with ``ref_mask_miss`` by ``rule`` ("new", or "old": the earlier rule)."""
    return signals if rule == "new" else {**signals, "ref_mask_miss": signals[OLD]}


def study(model_dir: Path, trials: Path) -> dict[str, Any]:
    g = gates(model_dir)
    subject = read_bundle(model_dir).object
    rs = rows(trials, subject)
    res: dict[str, Any] = {"object": subject, "model_dir": str(model_dir), "trials": str(trials), "n": len(rs)}
    res["n_refused"] = sum(bool(r.get("refused")) for r in rs)
    bad = [r.get("refused") or is_bad(r["err_mm"], r["err_deg"]) for r in rs]
    for name, model in g.items():
        scored = [(0.0, ["refused"]) if r.get("refused") else model.score(_as(name, r["signals"])) for r in rs]
        flagged = [c < 0.5 for c, _ in scored]
        res[name] = {
            "thresholds": model.thresholds,
            "bad_flagged": sum(f and b for f, b in zip(flagged, bad, strict=True)),
            "good_flagged": sum(f and not b for f, b in zip(flagged, bad, strict=True)),
            "successes_refused": sum(f and r["success"] for f, r in zip(flagged, rs, strict=True)),
            "flags": dict(sorted(Counter(k for _, ks in scored for k in ks).items())),
        }
    res["n_bad"] = sum(bad)
    answered = [r for r in rs if not r.get("refused")]
    res["median_new"] = float(np.median([r["signals"]["ref_mask_miss"] for r in answered])) if answered else None
    res["median_old"] = float(np.median([r["signals"].get(OLD, np.nan) for r in answered])) if answered else None
    return res


def main(argv: list[str]) -> None:
    if len(argv) < 2 or len(argv) % 2:
        raise SystemExit(__doc__)
    for m, t in zip(argv[::2], argv[1::2], strict=True):
        print(json.dumps(study(Path(m), Path(t))))


if __name__ == "__main__":
    main(sys.argv[1:])

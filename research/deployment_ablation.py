"""What each of the honest rig's deployment-side realism factors costs the learned aligner.

Models trained once, on the honest rig (the default scene); the accuracy benchmark is then run with
the trials deployed (``skilladapt bench accuracy --deploy-scene``) in the honest rig with one factor
switched off, and with all of them off, on the same grasps, lighting draws and noise seeds as the
honest rig's own run. A factor's cost is the honest rig's error minus the error without it.

Only the factors that act at deployment can be taken away there without retraining: the colour
sensor's noise and drift, the change of lighting between collection and deployment, shadows, the
arm's kinematic calibration error and encoder noise, its repeatability, the object's slip. The
collection-side factors (independent depth noise between the paired collections, the objects'
textures) change what the models are trained on and need a training per variant (not run here).

Run from the repository root (about 1.5 min per variant on 2 cores, models cached):

    .venv/bin/python research/deployment_ablation.py --out out/ablation_hammer [--objects hammer]
        [--methods rgb rgbd none oracle] [--split test] [--trials 20] [--variants ...]

It writes one scene file per variant under ``OUT/scenes`` (the format of
:mod:`skilladapt.sim.descriptions`), the benchmark's output per variant under ``OUT/<variant>``,
and ``OUT/ablation.json`` (per variant, method and protocol: the per-DoF mean errors, n, failed).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

#: variant name -> the scene file's body (TOML): the honest rig with that factor off at deployment
VARIANTS: dict[str, str] = {
    "honest": "",  # the default scene as a deploy scene: the same trials as the honest rig's own run
    "no_rgb_noise": "[rgb_noise]\nnoise = false\ndrift = false\n",
    "no_lighting_change": "[lighting]\nchange_at_deployment = false\n",
    "no_shadows": "shadows = false\n",
    "no_fk_error": "[robot]\ncalibration = false\nencoder_noise = false\n",
    "no_repeatability": "[robot]\nrepeatability = false\n",
    "no_slip": "[robot]\nslip = false\n",
    "clean_deployment": (
        "shadows = false\n[rgb_noise]\nnoise = false\ndrift = false\n[lighting]\nchange_at_deployment = false\n"
        "[robot]\ncalibration = false\nencoder_noise = false\nrepeatability = false\nslip = false\n"
    ),
}


def _summary_rows(variant: str, out: Path) -> list[dict]:
    data = json.loads((out / "accuracy" / "summary.json").read_text())["summary"]
    rows = []
    for protocol, per_obj in data.items():
        for obj, per_label in per_obj.items():
            for label, s in per_label.items():
                rows.append({"variant": variant, "protocol": protocol, "object": obj, "label": label, **s})
    return rows


def main(argv: list[str] | None = None) -> int:
    from skilladapt.sim.experiments.cli import main as bench

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("out/ablation"))
    ap.add_argument("--objects", nargs="+", default=["hammer"])
    ap.add_argument("--methods", nargs="+", default=["rgb", "rgbd", "none", "oracle"])
    ap.add_argument("--split", default="test", choices=("tune", "test"))
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    args = ap.parse_args(argv)
    scenes = args.out / "scenes"
    scenes.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    for name in args.variants:
        scene = scenes / f"{name}.toml"
        scene.write_text(f"# deployment ablation: {name}\n{VARIANTS[name]}")
        out = args.out / name
        rc = bench(
            [
                "accuracy", "--methods", *args.methods, "--objects", *args.objects,
                "--protocols", "emulated", "regrasp", "--skill-grasps", "4", "--trials", str(args.trials),
                "--split", args.split, "--seed", "0", "--workers", str(args.workers),
                "--deploy-scene", str(scene), "--out", str(out), "--no-progress", "--no-plot",
            ]
        )  # fmt: skip
        if rc != 0:
            print(f"variant {name}: the benchmark failed (exit {rc})", file=sys.stderr)
            return rc
        rows += _summary_rows(name, out)
    (args.out / "ablation.json").write_text(json.dumps(rows, indent=1, default=str))
    print("variant | protocol | object | method | n | failed | per-DoF mean mm | ° | x y z mm | rx ry rz °")
    for r in rows:
        xyz = " ".join(f"{r[f'{a}_mm_mean']:.2f}" for a in "xyz")
        rxyz = " ".join(f"{r[f'r{a}_deg_mean']:.2f}" for a in "xyz")
        print(
            f"{r['variant']} | {r['protocol']} | {r['object']} | {r['label'].split('@')[0]} | {r['n']} | "
            f"{r['failed']} | {r['position_mm_mean']:.2f} | {r['orientation_deg_mean']:.2f} | {xyz} | {rxyz}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

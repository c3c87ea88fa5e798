"""What each of the honest rig's realism factors costs the learned aligner.

Models trained once, on the honest rig (the default scene); the accuracy benchmark is then run with
the trials deployed (``skilladapt bench accuracy --deploy-scene``) in the honest rig with one factor
switched off, and with all of them off, on the same grasps, lighting draws and noise seeds as the
honest rig's own run. A factor's cost is the honest rig's error minus the error without it.

Only the factors that act at deployment can be taken away there without retraining: the colour
sensor's noise and drift, the change of lighting between collection and deployment, shadows, the
arm's kinematic calibration error and encoder noise, its repeatability, the object's slip. The
collection-side factors (independent depth noise between the paired collections, the objects'
textures, shadows in the training images) change what the models are trained on and need a
training per variant: ``--collection-variants`` runs those asked for (``no_textures``: the
objects' flat colours; ``no_shadows_collected``: no shadows; ``shared_depth_noise``: every camera
draws one depth stream, so the paired collections share their depth noise as on the clean rig;
each at collection and deployment alike, 15–19 min of collection and training per modality on 2
cores; ``honest_reseeded``, the control: the honest rig with its collection noise drawn anew, the
spread a retraining alone makes; ``shared_depth_noise_at_collection``: ``shared_depth_noise``'s
models deployed on the honest rig, where each trial draws its own depth noise) with ``--scene`` instead, so
their models are their own and their trials draw other sensor noise (the grasps are the same).

Run from the repository root (about 40 s per variant on 2 cores once the models are cached):

    .venv/bin/python research/deployment_ablation.py --out out/ablation_hammer [--objects hammer]
        [--methods rgb rgbd none oracle] [--split test] [--trials 20] [--variants ...]
        [--collection-variants no_textures no_shadows_collected shared_depth_noise honest_reseeded]

It writes one scene file per variant under ``OUT/scenes`` (the format of
:mod:`skilladapt.sim.descriptions`), the benchmark's output per variant under ``OUT/<variant>``,
and ``OUT/ablation.json`` (per variant: its scene, command, code fingerprint and date; per variant,
method and protocol: the per-DoF mean errors, n, failed).
"""

from __future__ import annotations

import argparse
import json
import math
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

#: variant name -> the scene file's body: a factor that acts at collection, off for collection and deployment
COLLECTION_VARIANTS: dict[str, str] = {
    "no_textures": "object_textures = false\n",
    "no_shadows_collected": "shadows = false\n",
    # the clean rig's fault brought back: the paired collections share their depth noise sample for
    # sample (a depth or RGB-D factor only: an RGB camera draws no depth)
    "shared_depth_noise": "independent_depth_noise = false\n",
    # the control: the honest rig with its collection's noise drawn anew (another scene seed: the
    # sensor and arm noise of collection and calibration; the poses and the networks' initialisation
    # are the pipeline config's), so a collection-side variant's difference can be told from the
    # spread of retraining alone
    "honest_reseeded": "seed = 1\n",
}

#: collection variants deployed on the honest rig (``--scene`` for the models, ``--deploy-scene`` the
#: honest one): the factor at collection alone. Under ``shared_depth_noise`` every deployment camera
#: draws the one stream too, so all trials share their noise; this one keeps the trials' own.
COLLECTION_ONLY: dict[str, str] = {"shared_depth_noise_at_collection": "shared_depth_noise"}


def _summary_rows(variant: str, out: Path) -> list[dict]:
    data = json.loads((out / "accuracy" / "summary.json").read_text())["summary"]
    rows = []
    for protocol, per_obj in data.items():
        for obj, per_label in per_obj.items():
            for label, s in per_label.items():
                rows.append({"variant": variant, "protocol": protocol, "object": obj, "label": label, **s})
    return rows


def _trials(out: Path) -> dict[tuple[str, str, str], dict]:
    """(protocol, method, trial index) -> the trial's record."""
    records = {}
    for line in (out / "accuracy" / "trials.jsonl").read_text().splitlines():
        r = json.loads(line)
        records[(r["protocol"], r["method"], str(r["index"]))] = r
    return records


def _paired(variant: str, out: Path, base: Path) -> list[dict]:
    """The variant's per-trial translation / angle error of C minus the honest run's on the same trial:
    mean and standard error (the trials share grasps, so the pairing removes the grasps' spread)."""
    mine, theirs = _trials(out), _trials(base)
    rows = []
    for protocol, method in sorted({k[:2] for k in mine}):
        keys = [k for k in mine if k[:2] == (protocol, method) and k in theirs]
        row: dict = {"variant": variant, "protocol": protocol, "method": method, "n": len(keys)}
        for field in ("translation_mm", "angle_deg"):
            d = [
                mine[k][field] - theirs[k][field]
                for k in keys
                if mine[k][field] is not None and theirs[k][field] is not None
            ]
            mean = sum(d) / len(d) if d else math.nan
            sd = math.sqrt(sum((x - mean) ** 2 for x in d) / (len(d) - 1)) if len(d) > 1 else math.nan
            row[f"{field}_diff"], row[f"{field}_se"] = mean, sd / math.sqrt(len(d)) if d else math.nan
        rows.append(row)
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
    ap.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument(
        "--collection-variants", nargs="*", default=[], choices=[*COLLECTION_VARIANTS, *COLLECTION_ONLY],
        help="factors off at collection too (each trains its own models)",
    )  # fmt: skip
    args = ap.parse_args(argv)
    scenes = args.out / "scenes"
    scenes.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    runs_info: dict[str, dict] = {}
    honest_scene = scenes / "honest.toml"
    honest_scene.write_text(f"# ablation: honest (--deploy-scene)\n{VARIANTS['honest']}")
    # (name, scene body, the option that carries the scene file, whether it deploys on the honest rig)
    runs = [(name, VARIANTS[name], "--deploy-scene", False) for name in args.variants]
    runs += [
        (name, COLLECTION_VARIANTS[COLLECTION_ONLY.get(name, name)], "--scene", name in COLLECTION_ONLY)
        for name in args.collection_variants
    ]
    for name, body, option, deploy_honest in runs:
        scene = scenes / f"{name}.toml"
        scene.write_text(f"# ablation: {name} ({option})\n{body}")
        scene_args = [option, str(scene)] + (["--deploy-scene", str(honest_scene)] if deploy_honest else [])
        out = args.out / name
        rc = bench(
            [
                "accuracy", "--methods", *args.methods, "--objects", *args.objects,
                "--protocols", "emulated", "regrasp", "--skill-grasps", "4", "--trials", str(args.trials),
                "--split", args.split, "--seed", "0", "--workers", str(args.workers),
                *scene_args, "--out", str(out), "--publish", str(out / "published"),
                "--no-progress", "--no-plot",
            ]
        )  # fmt: skip
        if rc != 0:
            print(f"variant {name}: the benchmark failed (exit {rc})", file=sys.stderr)
            return rc
        rows += _summary_rows(name, out)
        published = json.loads((out / "published" / "accuracy.json").read_text())
        info = {k: published[k] for k in ("command", "code", "date")}
        runs_info[name] = {"option": " ".join(scene_args[::2]), "scene": body, **info}
    paired = (
        [p for name, *_ in runs if name != "honest" for p in _paired(name, args.out / name, args.out / "honest")]
        if "honest" in runs_info
        else []
    )
    summary = {
        "experiment": "ablation", "split": args.split, "trials": args.trials, "runs": runs_info, "rows": rows,
        "paired_against_honest": paired,
    }  # fmt: skip
    (args.out / "ablation.json").write_text(json.dumps(summary, indent=1, default=str))
    print("variant | protocol | object | method | n | failed | per-DoF mean mm | ° | x y z mm | rx ry rz °")
    for r in rows:
        xyz = " ".join(f"{r[f'{a}_mm_mean']:.2f}" for a in "xyz")
        rxyz = " ".join(f"{r[f'r{a}_deg_mean']:.2f}" for a in "xyz")
        print(
            f"{r['variant']} | {r['protocol']} | {r['object']} | {r['label'].split('@')[0]} | {r['n']} | "
            f"{r['failed']} | {r['position_mm_mean']:.2f} | {r['orientation_deg_mean']:.2f} | {xyz} | {rxyz}"
        )
    if paired:
        print("\nvariant | protocol | method | n | translation of C, minus honest (mm ± se) | angle (° ± se)")
    for p in paired:
        print(
            f"{p['variant']} | {p['protocol']} | {p['method']} | {p['n']} | {p['translation_mm_diff']:+.2f} ± "
            f"{p['translation_mm_se']:.2f} | {p['angle_deg_diff']:+.2f} ± {p['angle_deg_se']:.2f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""How good the self-supervised segmentation is, against the simulator's perfect masks (evaluation only).

``python -m skilladapt.sim.segmentation --objects hammer glass --modality rgb --preset default``
trains what is missing (:func:`skilladapt.sim.learning.ensure_models`) and prints, per object:

* ``targets``: the object segmenter's training targets (paired differences or subtracted motion
  masks, :func:`skilladapt.segment.train.object_masks`) on the first ``n`` dataset samples;
* ``object seg``: the trained object segmenter on ``n`` fresh frames at new random displacements
  (not in its training set), the number that matters for alignment;
* ``eef seg``: the EEF segmenter on the same fresh frames against the gripper + arm mask, and the
  fraction of the object it wrongly calls EEF.

IoU is intersection over union with the true mask at the camera's resolution. The method never
sees these masks; :func:`evaluate` is also what :func:`ensure_models` stores in
``segmentation_eval.json`` beside each trained model.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from skilladapt import pipeline
from skilladapt.collect import sample_displacement
from skilladapt.dataset import Dataset, Samples
from skilladapt.errors import UnreachablePoseError
from skilladapt.io import atomic_write_json
from skilladapt.segment.flow import iou
from skilladapt.segment.train import Segmenter, object_masks
from skilladapt.sim.camera import SimCamera, stream_seed
from skilladapt.sim.objects import get_object
from skilladapt.sim.oracle import Oracle
from skilladapt.sim.robot import SimRobot
from skilladapt.sim.scene import SceneConfig, build_world

EVAL_FILE = "segmentation_eval.json"


def _subset(s: Samples, n: int) -> Samples:
    k = slice(0, min(n, len(s)))
    return Samples(
        None if s.rgb is None else s.rgb[k],
        None if s.depth is None else s.depth[k],
        s.label[k],
        s.N[k],
        s.T_world_eef[k],
        s.index[k],
        s.timestamp[k],
    )


def _stats(values: list[float]) -> dict[str, float]:
    a = np.asarray(values, float)
    return {"mean": float(a.mean()), "p10": float(np.percentile(a, 10)), "min": float(a.min())}


def evaluate(
    model_dir: Path,
    data_dir: Path,
    eef_data_dir: Path | None,
    object_name: str,
    T_eef_obj: np.ndarray,
    *,
    n: int = 100,
    seed: int = 12345,
    scene: SceneConfig | None = None,
) -> dict[str, Any]:
    """IoU of targets and segmenters against the simulator's masks (module docstring)."""
    model_dir = Path(model_dir)
    ds = Dataset.open(data_dir, require_complete=True)
    mod = ds.modality
    eef = Segmenter.load(model_dir / pipeline.EEF_SEGMENTER, role="eef", modality=mod)
    obj = Segmenter.load(model_dir / pipeline.OBJECT_SEGMENTER, role="object", object_name=object_name, modality=mod)
    world = build_world(scene or SceneConfig(), obj=get_object(object_name), T_eef_obj=T_eef_obj)
    try:
        robot = SimRobot(world)
        camera = SimCamera(world, mod, seed=stream_seed("segmentation eval", object_name, mod, seed))
        oracle = Oracle(world, camera)
        # 1. the training targets on the first n dataset samples, at the poses they were taken
        sub = _subset(ds.load(), n)
        eef_sub = None
        if eef_data_dir is not None and Path(eef_data_dir).exists():
            eef_sub = _subset(Dataset.open(eef_data_dir, require_complete=True).load(), n)
        targets, info = object_masks(sub, eef, obj_cfg(obj), eef_sub)
        t_iou = []
        for i in range(len(sub)):
            robot.teleport_eef_to(sub.T_world_eef[i])
            t_iou.append(iou(targets[i], oracle.masks()["object"]))
        # 2. both segmenters on fresh frames at new displacements
        R = ds.R_world_eef
        o_iou, e_iou, obj_as_eef = [], [], []
        i = 0
        while len(o_iou) < n:
            N = sample_displacement(seed, i, ds.manifest.ranges, ds.manifest.fine_ranges, 0.35)
            i += 1
            try:
                robot.teleport_eef_to(R @ N)
            except UnreachablePoseError:
                continue
            frame = camera.capture()
            m = oracle.masks()
            po, pe = obj.predict(frame), eef.predict(frame)
            o_iou.append(iou(po, m["object"]))
            e_iou.append(iou(pe, m["robot"] & ~m["object"]))
            obj_as_eef.append(float((pe & m["object"]).sum() / max(int(m["object"].sum()), 1)))
    finally:
        world.close()
    return {
        "object": object_name,
        "modality": mod,
        "n": n,
        "targets_iou": _stats(t_iou),
        "targets": info,
        "object_segmenter_iou": _stats(o_iou),
        "eef_segmenter_iou": _stats(e_iou),
        "object_labelled_eef_fraction": float(np.mean(obj_as_eef)),
        "object_segmenter_training": {k: obj.stats.get(k) for k in ("steps", "seconds", "val_iou_vs_targets")},
    }


def obj_cfg(seg: Segmenter) -> Any:
    """The segmenter config a trained segmenter recorded (for recomputing its targets alike)."""
    from skilladapt.segment.train import SegmenterConfig

    c = dict(seg.stats.get("config", {}))
    keep = {k: v for k, v in c.items() if k in SegmenterConfig.__dataclass_fields__}
    if "widths" in keep:
        keep["widths"] = tuple(keep["widths"])
    return SegmenterConfig(**keep)


def format_table(rows: list[dict[str, Any]]) -> str:
    head = (
        f"{'object':12s} {'mod':5s} {'paired':>6s} {'targets':>14s} {'object seg':>14s} {'eef seg':>8s} "
        f"{'obj as eef':>10s}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        t, o = r["targets_iou"], r["object_segmenter_iou"]
        lines.append(
            f"{r['object']:12s} {r['modality']:5s} {100 * r['targets']['paired_fraction']:5.0f}% "
            f"{t['mean']:6.3f} (p10 {t['p10']:.2f}) {o['mean']:6.3f} (p10 {o['p10']:.2f}) "
            f"{r['eef_segmenter_iou']['mean']:8.3f} {100 * r['object_labelled_eef_fraction']:9.1f}%"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from skilladapt.sim.learning import DEFAULT_ROOT, ModelPaths, ensure_models, reference_grasp

    p = argparse.ArgumentParser(prog="python -m skilladapt.sim.segmentation", description=__doc__.split("\n")[0])
    p.add_argument("--objects", nargs="+", default=["hammer"])
    p.add_argument("--modality", default="rgb", choices=("rgb", "depth", "rgbd"))
    p.add_argument("--preset", default="default")
    p.add_argument("--n", type=int, default=100, help="frames per measurement")
    p.add_argument("--artifacts", type=Path, default=DEFAULT_ROOT)
    p.add_argument("--out", type=Path, default=Path("out/segmentation.json"))
    a = p.parse_args(argv)
    rows = []
    for name in a.objects:
        model_dir = ensure_models(name, a.modality, preset=a.preset, root=a.artifacts)
        paths = ModelPaths(a.artifacts, name, a.modality, a.preset)
        rows.append(evaluate(model_dir, paths.data, paths.eef_data, name, reference_grasp(name), n=a.n))
        print(format_table(rows[-1:]), flush=True)
    print()
    print(format_table(rows))
    atomic_write_json(a.out, json.loads(json.dumps(rows, default=float)))
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

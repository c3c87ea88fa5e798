"""How good the self-supervised segmentation is, against the simulator's perfect masks (evaluation only).

``python -m skilladapt.sim.segmentation --objects hammer glass --modality rgb --preset default``
trains what is missing (:func:`skilladapt.sim.learning.ensure_models`) and prints, per object:

* ``targets``: the object segmenter's training targets (paired differences or subtracted motion
  masks, :func:`skilladapt.learning.segment.train.object_masks`) on the first ``n`` dataset samples;
* ``object seg``: the trained object segmenter on ``n`` fresh frames at new random displacements
  (not in its training set), the number that matters for alignment;
* ``eef seg``: the EEF segmenter on the same fresh frames against the gripper + arm mask, and the
  fraction of the object it wrongly calls EEF.

IoU is intersection over union with the true mask at the camera's resolution. The method never
sees these masks; :func:`evaluate` is also what :func:`ensure_models` stores in
``segmentation_eval.json`` beside each trained model.

``python -m skilladapt.sim.segmentation --compare --objects hammer glass`` (:func:`compare`)
instead scores the ways of making the object's target masks, with no training: on a small
collection (``--n`` EEF-only and ``--n`` object frames per modality, tiny preset's ranges), the
IoU against the true object mask of

* ``paired``: the difference against the EEF-only frame at the same pose (noise-aware,
  :func:`skilladapt.learning.segment.flow.changed`) - what :func:`~skilladapt.learning.segment.train.object_masks` does;
* ``paired, fixed thresholds``: the same with the noiseless rig's fixed thresholds;
* ``change votes``: the motion masks (votes against partner frames, then the background model:
  :func:`~skilladapt.learning.segment.flow.dataset_masks`) of the object frames minus those of their
  EEF-only partners;
* ``DIS flow``: the flow-magnitude mask (:func:`~skilladapt.learning.segment.flow.flow_mask`) of each object
  frame against the object frame at the nearest pose, minus the same for their EEF-only partners
  (the paper's flow-minus-EEF route, with DIS for the unavailable pretrained flow network);

and, for the two motion methods, the IoU of the motion mask itself (``mov``) against the true
robot + object mask (less what is robot in every frame: it never moves). It prints the table
and writes ``docs/results/segmentation_compare.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from skilladapt.errors import UnreachablePoseError
from skilladapt.io import atomic_write_json
from skilladapt.learning import pipeline
from skilladapt.learning.collect import sample_displacement
from skilladapt.learning.dataset import Dataset, Samples
from skilladapt.learning.segment.flow import changed, clean_mask, dataset_masks, flow_mask, iou
from skilladapt.learning.segment.train import Segmenter, SegmenterConfig, object_masks, paired_indices, primary_images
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
        o_iou: list[float] = []
        e_iou: list[float] = []
        obj_as_eef: list[float] = []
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
    from skilladapt.learning.segment.train import SegmenterConfig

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


COMPARE_FILE = Path("docs/results/segmentation_compare.json")
COMPARE_METHODS = ("paired", "paired, fixed thresholds", "change votes", "DIS flow")


def _true_masks(world: Any, samples: Samples) -> tuple[np.ndarray, np.ndarray]:
    """The simulator's (object, robot + object) masks at each sample's EEF pose (evaluation only)."""
    robot, oracle = SimRobot(world), Oracle(world, SimCamera(world, "rgb"))
    obj, moving = [], []
    for T in samples.T_world_eef:
        robot.teleport_eef_to(T)
        m = oracle.masks()
        obj.append(m["object"])
        moving.append(m["robot"] | m["object"])
    return np.array(obj), np.array(moving)


def compare_one(samples: Samples, eef_samples: Samples, truth_object: np.ndarray, truth_moving: np.ndarray) -> dict:
    """Object IoU per method (and motion-mask IoU for the motion methods) on paired samples."""
    pairs = paired_indices(samples, eef_samples)
    use = np.flatnonzero(pairs >= 0)
    a, b = primary_images(samples), primary_images(eef_samples)
    # each paired frame's flow partner: the paired frame at the nearest pose (DIS needs small motion)
    T = samples.T_world_eef[use]
    dist = np.linalg.norm(T[:, None, :3, 3] - T[None, :, :3, 3], axis=-1)
    dist += 0.1 * np.linalg.norm(T[:, None, :3, :3] - T[None, :, :3, :3], axis=(-2, -1))  # 0.1 m per rad, roughly
    np.fill_diagonal(dist, np.inf)
    nxt = use[np.argmin(dist, axis=1)]
    truth_moving = truth_moving & ~truth_moving[use].all(axis=0)  # what never moves is no motion to find
    out: dict[str, dict[str, Any]] = {}

    def score(name: str, masks: dict[Any, np.ndarray], seconds: float, moving: dict[Any, np.ndarray] | None = None):
        v = [iou(masks[i], truth_object[i]) for i in use]
        out[name] = {"object_iou": _stats(v), "ms_per_frame": 1e3 * seconds / max(len(use), 1)}
        if moving is not None:
            out[name]["moving_iou"] = _stats([iou(moving[i], truth_moving[i]) for i in use])

    t = time.perf_counter()
    paired, info = object_masks(samples, None, SegmenterConfig(), eef_samples)
    score("paired", {int(i): paired[i] for i in use}, time.perf_counter() - t)
    out["paired"]["pair_background_change"] = info["pair_background_change"]
    t = time.perf_counter()
    fixed = {int(i): clean_mask(changed(a[i], b[pairs[i]], noise_aware=False), 1, 1) for i in use}
    score("paired, fixed thresholds", fixed, time.perf_counter() - t)
    t = time.perf_counter()
    mv_o, mv_e = dataset_masks(a), dataset_masks(b)
    votes = {int(i): clean_mask(mv_o[i] & ~mv_e[pairs[i]], 1, 1) for i in use}
    score("change votes", votes, time.perf_counter() - t, {int(i): mv_o[i] for i in use})
    # the background gate as it was before the change test knew noise (raw fixed-threshold
    # differences away from what moves; refused above SegmenterConfig.max_pair_background_change)
    near = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (15, 15))
    far = [
        float(
            (
                changed(a[i], b[pairs[i]], noise_aware=False) & ~cv2.dilate(mv_o[i].astype(np.uint8), near).astype(bool)
            ).mean()
        )
        for i in use
    ]
    out["paired, fixed thresholds"]["pair_background_change"] = float(np.median(far)) if far else None
    t = time.perf_counter()
    fo = {int(i): clean_mask(flow_mask(a[i], a[j])) for i, j in zip(use, nxt, strict=True)}
    fe = {int(i): clean_mask(flow_mask(b[pairs[i]], b[pairs[j]])) for i, j in zip(use, nxt, strict=True)}
    flows = {i: clean_mask(fo[i] & ~fe[i], 1, 1) for i in fo}
    score("DIS flow", flows, time.perf_counter() - t, fo)
    return {"paired_samples": len(use), "methods": out}


def compare(
    objects: list[str],
    modalities: tuple[str, ...] = ("rgb", "depth"),
    *,
    n: int = 40,
    root: Path = Path("out/segmentation_compare"),
    scene: SceneConfig | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """The object-mask methods against the simulator's masks (module docstring); evaluation only."""
    from skilladapt.sim.experiments.runner import code_fingerprint
    from skilladapt.sim.learning import ensure_datasets, reference_grasp, scene_fingerprint

    scene = scene or SceneConfig()
    cfg = pipeline.preset("tiny")
    cfg = replace(cfg, collect=replace(cfg.collect, n_samples=n, n_eef_samples=n))
    rows = []
    for name in objects:
        for mod in modalities:
            eef_dir, obj_dir = ensure_datasets(
                name, mod, preset="tiny", root=root, scene=scene, config=cfg, progress=progress
            )
            s = Dataset.open(obj_dir, require_complete=True).load()
            e = Dataset.open(eef_dir, require_complete=True).load()
            world = build_world(scene, obj=get_object(name), T_eef_obj=reference_grasp(name))
            try:
                t_obj, t_mov = _true_masks(world, s)
            finally:
                world.close()
            rows.append({"object": name, "modality": mod, "n": len(s), **compare_one(s, e, t_obj, t_mov)})
    return {
        "what": "IoU of object-mask methods against the simulator's object masks (evaluation only)",
        "command": "python -m skilladapt.sim.segmentation --compare --objects " + " ".join(objects) + f" --n {n}",
        "scene_fingerprint": scene_fingerprint(scene),
        "code_fingerprint": code_fingerprint(),
        "date": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "rows": rows,
    }


def format_compare(result: dict[str, Any]) -> str:
    head = f"{'object':8s} {'mod':5s} " + " ".join(f"{m:>26s}" for m in COMPARE_METHODS)
    lines = [head, "-" * len(head)]
    for r in result["rows"]:
        cells = []
        for m in COMPARE_METHODS:
            c = r["methods"][m]
            mv = f" mov {c['moving_iou']['mean']:.2f}" if "moving_iou" in c else ""
            cells.append(f"{c['object_iou']['mean']:.3f} (p10 {c['object_iou']['p10']:.2f}){mv}".rjust(26))
        lines.append(f"{r['object']:8s} {r['modality']:5s} " + " ".join(cells))
    lines.append("background gate (median fraction of the frame changed away from what moves; refused above 2 %):")
    for r in result["rows"]:
        now, before = (r["methods"][m].get("pair_background_change") for m in COMPARE_METHODS[:2])
        lines.append(
            f"  {r['object']:8s} {r['modality']:5s} noise-aware {100 * (now or 0):.2f} %, "
            f"fixed thresholds (the old gate) {100 * (before or 0):.2f} %"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from skilladapt.sim.learning import DEFAULT_ROOT, ModelPaths, ensure_models, reference_grasp

    p = argparse.ArgumentParser(prog="python -m skilladapt.sim.segmentation", description=__doc__.split("\n")[0])
    p.add_argument("--objects", nargs="+", default=["hammer"])
    p.add_argument("--modality", default="rgb", choices=("rgb", "depth", "rgbd"))
    p.add_argument("--preset", default="default")
    p.add_argument("--n", type=int, default=None, help="frames per measurement (default 100; --compare: 40)")
    p.add_argument("--artifacts", type=Path, default=DEFAULT_ROOT)
    p.add_argument(
        "--out", type=Path, default=None, help=f"JSON (default out/segmentation.json; --compare: {COMPARE_FILE})"
    )
    p.add_argument("--compare", action="store_true", help="score the object-mask methods (no training)")
    a = p.parse_args(argv)
    if a.compare:
        res = compare(a.objects, n=a.n or 40, root=a.artifacts / "segmentation_compare")
        print(format_compare(res))
        out = a.out or COMPARE_FILE
        atomic_write_json(out, json.loads(json.dumps(res, default=float)))
        print(f"wrote {out}")
        return 0
    a.out = a.out or Path("out/segmentation.json")
    a.n = a.n or 100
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

"""Training the alignment networks f (coarse) and g (fine) (paper §I-C, Algorithm 1 lines 13-16).

Inputs: the object dataset, the object masks of every sample (object segmenter), the EEF mask at
the reference pose (EEF segmenter on the reference frame). Per model:

* **Crop policy**: one fixed square window in camera pixels covering where the object appears
  across the model's samples (percentile box of the pooled mask pixels, plus a margin), resized to
  ``size``². A fixed window keeps the mapping image position -> displacement intact; the fine
  model's window is smaller (the object moves less near the reference), i.e. finer pixels.
* **Loss**: smooth-L1 on the displacement ``N`` normalised per axis by the sampling range
  (translation in range units: the coarse x range ±6 cm makes 1 unit = 60 mm; rotation-vector
  components likewise); AdamW; cosine decay with warm-up over the planned steps (``epochs`` × steps per
  epoch), so what is learned does not depend on the machine's speed or load. Training stops after
  ``epochs`` epochs; a wall-clock cap ``budget_s`` is off by default and only an explicit opt-in: a
  run it cuts short is labelled ``complete: false`` (and ``stopped_by: "budget_s"``) in its stats,
  which the model's manifest and the bundle carry. The epoch with the lowest held-out error is kept.
* **Checkpoint**: after every epoch (atomically), as safetensors + JSON
  (:mod:`skilladapt.learning.checkpoint`, no pickle) — an interrupted or budget-stopped training resumes
  from it. An old pickled ``*.ckpt`` file is deleted unread.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch.nn import functional as F  # noqa: N812
from tqdm.auto import tqdm

from skilladapt.errors import CorruptStateError, InvalidInputError
from skilladapt.geometry import se3
from skilladapt.learning.align.model import AlignArch, AlignmentModel, AlignNet, alignment_to_targets, label_scales
from skilladapt.learning.augment import (
    AugmentConfig,
    augment_batch,
    hash_view,
    load_photo_backgrounds,
    procedural_backgrounds,
    test_time_input,
)
from skilladapt.learning.checkpoint import (
    discard_legacy,
    finite_or_none,
    flatten_optimizer,
    load_checkpoint,
    save_checkpoint,
    unflatten_optimizer,
    with_prefix,
)
from skilladapt.learning.dataset import Samples
from skilladapt.learning.device import resolve_device
from skilladapt.learning.modelio import InputSpec
from skilladapt.learning.ranges import Ranges
from skilladapt.types import F64

Mask = NDArray[np.bool_]
log = logging.getLogger(__name__)


@dataclass
class AlignTrainConfig:
    size: int = 64
    widths: tuple[int, ...] = (8, 16, 32, 64)  # (16, 32, 64, 64) trains ~10x slower on 2 cores
    hidden: int = 128
    separate: bool = True
    batch: int = 32
    lr: float = 2e-3
    weight_decay: float = 1e-4
    epochs: int = 40
    #: opt-in wall-clock cap (s; None: off). Training is epoch-limited; a run the cap stops is
    #: labelled ``complete: false`` and its checkpoint kept so that it can be resumed
    budget_s: float | None = None
    val_fraction: float = 0.1
    seed: int = 0
    crop_margin: float = 0.12
    crop_percentile: float = 0.5
    n_backgrounds: int = 256
    background_dir: str | None = None
    smooth_l1_beta: float = 0.02
    augment: AugmentConfig = field(default_factory=AugmentConfig)

    def fingerprint(self, extra: str = "") -> str:
        d = asdict(self)
        d.pop("budget_s")  # a resumed run may be given more time
        d.pop("epochs")
        d["augment"] = hash_view(d["augment"])
        return hashlib.sha256((json.dumps(d, sort_keys=True, default=str) + extra).encode()).hexdigest()[:16]


def crop_window(
    masks: Mask, resolution: tuple[int, int], margin: float = 0.12, percentile: float = 0.5, min_side: int = 16
) -> tuple[int, int, int]:
    """Square ``(y0, x0, side)`` covering the pooled mask pixels (``percentile`` trimmed each side)."""
    counts = np.asarray(masks).reshape(-1, *masks.shape[-2:]).sum(0).astype(float)
    if counts.sum() == 0:
        H, W = resolution
        side = min(H, W)
        return ((H - side) // 2, (W - side) // 2, side)
    ys, xs = np.nonzero(counts)
    w = counts[ys, xs]

    def wpct(v: NDArray[Any], q: float) -> float:
        o = np.argsort(v)
        c = np.cumsum(w[o]) / w.sum()
        k = int(min(int(np.searchsorted(c, q / 100.0)), len(v) - 1))
        return float(v[o][k])

    y_lo, y_hi = wpct(ys, percentile), wpct(ys, 100 - percentile)
    x_lo, x_hi = wpct(xs, percentile), wpct(xs, 100 - percentile)
    side = max(y_hi - y_lo, x_hi - x_lo) + 1
    side = math.ceil(max(min_side, side * (1 + 2 * margin)))
    cy, cx = (y_lo + y_hi + 1) / 2, (x_lo + x_hi + 1) / 2
    return (round(cy - side / 2), round(cx - side / 2), side)


@dataclass
class TrainingSet:
    x: NDArray[np.float16]  # (n, C, s, s) unmasked crops
    obj: Mask  # (n, s, s)
    eef_ref: Mask  # (s, s)
    label: F64  # (n, 4, 4) = N⁻¹
    spec: InputSpec
    ranges: Ranges
    index: NDArray[np.int64]  # dataset indices


def subset_indices(samples: Samples, ranges: Ranges) -> NDArray[np.int64]:
    """Samples whose displacement lies inside ``ranges`` (the fine model's subset)."""
    return np.nonzero(ranges.contains(samples.N))[0]


def build_training_set(
    samples: Samples,
    object_masks: Mask,
    eef_ref_mask: Mask,
    base_spec: InputSpec,
    ranges: Ranges,
    config: AlignTrainConfig,
    indices: NDArray[np.int64] | None = None,
) -> TrainingSet:
    """Crops of the samples in ``indices`` (all by default) with a crop window fitted to them."""
    idx = np.arange(len(samples)) if indices is None else np.asarray(indices)
    if len(idx) < 4:
        raise InvalidInputError(f"only {len(idx)} samples fall in the model's range; collect more or widen it")
    crop = crop_window(object_masks[idx], base_spec.resolution, config.crop_margin, config.crop_percentile)
    spec = InputSpec(
        base_spec.modality, base_spec.resolution, config.size, crop, base_spec.depth_far_m, base_spec.depth_scale_m
    )
    x = np.stack([spec.prepare(samples.frame(int(i))) for i in idx]).astype(np.float16)
    obj = np.stack([spec.warp(object_masks[int(i)].astype(np.float32)) > 0.5 for i in idx])
    eef = spec.warp(np.asarray(eef_ref_mask, np.float32)) > 0.5
    return TrainingSet(x, obj, eef, samples.label[idx], spec, ranges, idx.astype(np.int64))


def pose_errors(pred: F64, true: F64) -> dict[str, Any]:
    """Per-DoF mean/std abs error (mm, deg) between predicted and true alignments (n, 4, 4)."""
    dt = (pred[:, :3, 3] - true[:, :3, 3]) * 1000.0
    dr = np.rad2deg(se3.so3_log(np.swapaxes(true[:, :3, :3], -1, -2) @ pred[:, :3, :3]))
    return {
        "mm_per_axis_mean": np.abs(dt).mean(0).round(3).tolist(),
        "deg_per_axis_mean": np.abs(dr).mean(0).round(3).tolist(),
        "mm_mean": float(np.abs(dt).mean()),
        "mm_std": float(np.abs(dt).std()),
        "deg_mean": float(np.abs(dr).mean()),
        "deg_std": float(np.abs(dr).std()),
        "mm_norm_mean": float(np.linalg.norm(dt, axis=1).mean()),
        "deg_geodesic_mean": float(
            np.rad2deg(se3.geodesic_angle(np.swapaxes(true[:, :3, :3], -1, -2) @ pred[:, :3, :3])).mean()
        ),
        "n": len(pred),
    }


def _backgrounds(config: AlignTrainConfig) -> torch.Tensor:
    bgs = procedural_backgrounds(config.n_backgrounds, config.size, config.seed)
    if config.background_dir:
        photos = load_photo_backgrounds(Path(config.background_dir), config.size, seed=config.seed)
        bgs = np.concatenate([bgs, photos], 0)
    return torch.from_numpy(bgs)


def _lr_factor(progress: float, warmup: float = 0.03) -> float:
    if progress < warmup:
        return max(progress / warmup, 0.05)
    p = min(1.0, (progress - warmup) / (1 - warmup))
    return 0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * p))


def train_alignment_model(
    ts: TrainingSet,
    *,
    role: str,
    R_world_eef: F64,
    object_name: str,
    config: AlignTrainConfig,
    checkpoint: Path | None = None,
    progress: bool = True,
    device: str | torch.device | None = None,
) -> AlignmentModel:
    """Train one alignment model (f or g) on a :class:`TrainingSet`; resumes from ``checkpoint``.

    ``checkpoint``: the stem of the checkpoint files (``<checkpoint>.safetensors`` and
    ``<checkpoint>.json``, see :mod:`skilladapt.learning.checkpoint`); a file at ``<checkpoint>`` itself
    ending in ``.ckpt`` is an old pickled checkpoint and is deleted unread. A checkpoint of another
    configuration or a damaged one is ignored (with a warning): training starts afresh.
    ``config.budget_s`` (opt-in) stops training after that many seconds; the model's stats then say
    ``complete: False``. ``device``: where the network trains
    (:func:`~skilladapt.learning.device.resolve_device`; default the CPU); the batches are drawn and
    augmented on the CPU either way, so the random draws do not depend on the device."""
    dev = resolve_device(device)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    n = len(ts.x)
    n_val = max(1, round(config.val_fraction * n))
    perm = rng.permutation(n)
    val, tr = np.sort(perm[:n_val]), perm[n_val:]
    if len(tr) < 2:
        raise InvalidInputError(f"too few samples to train ({n})")
    scales = label_scales(ts.ranges)
    Y = torch.from_numpy(alignment_to_targets(ts.label, scales))
    X = torch.from_numpy(ts.x)
    OBJ = torch.from_numpy(ts.obj)
    EEF = torch.from_numpy(ts.eef_ref)
    n_rgb = 3 if ts.spec.modality in ("rgb", "rgbd") else 0
    arch = AlignArch(ts.spec.channels, config.size, tuple(config.widths), config.hidden, config.separate)
    net = AlignNet(arch).to(dev)
    opt = torch.optim.AdamW(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    bgs = _backgrounds(config) if n_rgb else None
    g = torch.Generator().manual_seed(config.seed)
    steps_per_epoch = max(1, len(tr) // config.batch)
    planned = steps_per_epoch * config.epochs
    fp = config.fingerprint(f"{n}:{role}:{ts.spec.to_json()}")

    state: dict[str, Any] = {
        "epoch": 0,
        "step": 0,
        "elapsed": 0.0,
        "best_val": float("inf"),
        "best": None,
        "history": [],
    }
    if checkpoint is not None:
        if Path(checkpoint).suffix == ".ckpt":
            discard_legacy(Path(checkpoint))
        resumed = _resume(Path(checkpoint), fp, net, opt, g)
        if resumed is not None:
            rng, state = resumed

    def save_ck() -> None:
        if checkpoint is None:
            return
        opt_tensors, opt_meta = flatten_optimizer(opt.state_dict())
        tensors = {f"net.{k}": v for k, v in net.state_dict().items()}
        tensors.update(opt_tensors)
        tensors["gen"] = g.get_state()
        if state["best"] is not None:
            tensors.update({f"best.{k}": v for k, v in state["best"].items()})
        meta = {
            "fingerprint": fp,
            "optimizer": opt_meta,
            "numpy_rng": rng.bit_generator.state,
            "state": {k: v for k, v in state.items() if k != "best"}
            | {"best_val": finite_or_none(state["best_val"]), "has_best": state["best"] is not None},
        }
        save_checkpoint(Path(checkpoint), tensors, meta)

    Xv = test_time_input(X[val].float(), OBJ[val], EEF).to(dev)

    def validate() -> tuple[float, F64]:
        net.eval()
        with torch.no_grad():
            out = torch.cat([net(Xv[i : i + 128]) for i in range(0, len(Xv), 128)]).cpu().numpy()
        net.train()
        return float(np.abs(out - Y[val].numpy()).mean()), out

    t_start = time.monotonic() - float(state["elapsed"])
    bar = tqdm(total=planned, initial=min(state["step"], planned), desc=f"align {role}", disable=not progress)
    seen = 0
    t_loop = time.monotonic()
    stop = False
    net.train()
    while state["epoch"] < config.epochs and not stop:
        order = rng.permutation(tr)
        losses = []
        for b in range(steps_per_epoch):
            elapsed = time.monotonic() - t_start
            if config.budget_s is not None and elapsed > config.budget_s:
                stop = True
                break
            prog = state["step"] / max(planned, 1)
            for pg in opt.param_groups:
                pg["lr"] = config.lr * _lr_factor(prog)
            idx = torch.from_numpy(order[b * config.batch : (b + 1) * config.batch])
            xb = augment_batch(X[idx].float(), OBJ[idx], EEF, bgs, n_rgb, config.augment, g)
            loss = F.smooth_l1_loss(net(xb.to(dev)), Y[idx].to(dev), beta=config.smooth_l1_beta)
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
            state["step"] += 1
            seen += len(idx)
            bar.update(1)
        if not losses:
            break
        state["epoch"] += 1 if not stop else 0
        v, _ = validate()
        state["history"].append({"epoch": state["epoch"], "train_loss": float(np.mean(losses)), "val_l1": v})
        bar.set_postfix(loss=f"{np.mean(losses):.4f}", val=f"{v:.4f}")
        if v < state["best_val"]:
            state["best_val"] = v
            state["best"] = {k: t.clone() for k, t in net.state_dict().items()}
        state["elapsed"] = time.monotonic() - t_start
        save_ck()
    bar.close()
    train_s = time.monotonic() - t_loop
    if state["best"] is not None:
        net.load_state_dict(state["best"])
    _, out = validate()
    from skilladapt.learning.align.model import outputs_to_alignment

    pred = outputs_to_alignment(out, scales)
    ident = np.broadcast_to(np.eye(4), pred.shape)
    complete = bool(state["epoch"] >= config.epochs)
    if not complete:
        log.warning(
            "alignment model %s stopped by budget_s=%s after %d of %d epochs: labelled complete=False",
            role,
            config.budget_s,
            state["epoch"],
            config.epochs,
        )
    stats = {
        "epochs": state["epoch"],
        "epochs_planned": config.epochs,
        "steps": state["step"],
        "complete": complete,
        "stopped_by": "epochs" if complete else "budget_s",
        "stopped_by_budget": not complete,
        "seconds": round(float(state["elapsed"]), 2),
        "img_per_s": round(seen / max(train_s, 1e-9), 1),
        "n_train": len(tr),
        "n_val": n_val,
        "val": pose_errors(pred, ts.label[val]),
        "val_identity": pose_errors(ident, ts.label[val]),
        "history": state["history"][-50:],
        "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(config).items()},
    }
    return AlignmentModel(net, ts.spec, ts.ranges, R_world_eef, object_name, role, stats)


def _resume(
    checkpoint: Path, fingerprint: str, net: AlignNet, opt: torch.optim.Optimizer, g: torch.Generator
) -> tuple[np.random.Generator, dict[str, Any]] | None:
    """Load the checkpoint into ``net``, ``opt`` and ``g``; the numpy RNG and the loop state.
    None (start afresh) when there is none, it is another configuration's or it is damaged."""
    try:
        ck = load_checkpoint(checkpoint)
        if ck is None:
            return None
        tensors, meta = ck
        if meta.get("fingerprint") != fingerprint:
            log.warning("checkpoint %s is of another configuration: training starts afresh", checkpoint)
            return None
        saved = dict(meta["state"])
        state: dict[str, Any] = {
            "epoch": int(saved["epoch"]),
            "step": int(saved["step"]),
            "elapsed": float(saved["elapsed"]),
            "best_val": float("inf") if saved["best_val"] is None else float(saved["best_val"]),
            "best": with_prefix(tensors, "best.") if saved["has_best"] else None,
            "history": list(saved["history"]),
        }
        rng = np.random.default_rng()
        rng.bit_generator.state = dict(meta["numpy_rng"])
        net_state, opt_state = with_prefix(tensors, "net."), unflatten_optimizer(tensors, meta["optimizer"])
        before = ({k: v.clone() for k, v in net.state_dict().items()}, opt.state_dict(), g.get_state())
        try:
            net.load_state_dict(net_state)
            if state["best"] is not None:
                AlignNet(net.arch).load_state_dict(state["best"])
            opt.load_state_dict(opt_state)
            g.set_state(tensors["gen"])
        except BaseException:
            net.load_state_dict(before[0])
            opt.load_state_dict(before[1])
            g.set_state(before[2])
            raise
        return rng, state
    except (CorruptStateError, KeyError, TypeError, ValueError, RuntimeError) as e:
        log.warning("checkpoint %s cannot be resumed (%s): training starts afresh", checkpoint, e)
        return None

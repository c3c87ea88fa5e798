"""Training the EEF and object segmenters (paper §I-A, Algorithm 1 lines 7-12).

1. EEF segmenter (once per robot): motion masks (:func:`skilladapt.segment.flow.dataset_masks`) of
   the EEF-only dataset are the targets of a small UNet.
2. Object segmenter (per object): motion masks of the object dataset show EEF + object; minus the
   EEF segmenter's prediction they leave the object; a second UNet learns those masks.

Both run on the whole frame resized to ``size``² (the crop of the alignment network is derived
from the object masks afterwards).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch.nn import functional as F  # noqa: N812
from tqdm.auto import tqdm

from skilladapt.dataset import Dataset, Samples, modality_streams
from skilladapt.errors import InvalidInputError
from skilladapt.modelio import InputSpec, load_model, save_model
from skilladapt.protocols import Frame
from skilladapt.segment.flow import clean_mask, dataset_masks, iou
from skilladapt.segment.unet import UNet

Mask = NDArray[np.bool_]


@dataclass
class SegmenterConfig:
    size: int = 64  # network input side (whole frame resized)
    widths: tuple[int, ...] = (16, 32, 64)
    steps: int = 600
    batch: int = 16
    lr: float = 3e-3
    budget_s: float = 120.0
    val_fraction: float = 0.1
    n_partners: int = 6
    seed: int = 0


class Segmenter:
    """A trained UNet + the input spec it needs; ``predict(frame)`` gives a camera-sized mask."""

    def __init__(self, net: UNet, spec: InputSpec, role: str, object_name: str, stats: dict[str, Any] | None = None):
        self.net = net.eval()
        self.spec = spec
        self.role = role
        self.object_name = object_name
        self.stats = dict(stats or {})
        self.threshold = 0.5

    @torch.no_grad()
    def predict_small(self, x: NDArray[np.float32]) -> NDArray[np.float32]:
        """Probabilities (n, size, size) for prepared inputs (n, C, size, size)."""
        out = []
        for i in range(0, len(x), 64):
            out.append(torch.sigmoid(self.net(torch.from_numpy(np.ascontiguousarray(x[i : i + 64]))))[:, 0].numpy())
        return np.concatenate(out, 0)

    def predict(self, frame: Frame) -> Mask:
        """Camera-sized boolean mask of the frame (refuses frames of the wrong size/modality)."""
        p = self.predict_small(self.spec.prepare(frame)[None])[0]
        return self.spec.unwarp_mask(p > self.threshold)

    def save(self, path: Path) -> Path:
        return save_model(
            path,
            self.net.state_dict(),
            {
                "kind": "segmenter",
                "role": self.role,
                "object": self.object_name,
                "modality": self.spec.modality,
                "input": self.spec,
                "arch": {"name": "unet", "in_channels": self.net.in_channels, "widths": list(self.net.widths)},
                "training": self.stats,
            },
        )

    @staticmethod
    def load(
        path: Path, *, role: str | None = None, object_name: str | None = None, modality: str | None = None
    ) -> Segmenter:
        state, m = load_model(path, kind="segmenter", object_name=object_name, modality=modality)
        if role is not None and m.get("role") != role:
            raise InvalidInputError(f"segmenter {path} is a {m.get('role')!r} segmenter, not {role!r}")
        arch = m["arch"]
        net = UNet(int(arch["in_channels"]), tuple(arch["widths"]))
        net.load_state_dict(state)
        return Segmenter(net, InputSpec.from_json(m["input"]), str(m["role"]), str(m["object"]), m.get("training"))


def primary_images(samples: Samples) -> NDArray[Any]:
    """The stream motion masks are computed on: RGB when there is one, else depth."""
    if samples.rgb is not None:
        return samples.rgb
    if samples.depth is not None:
        return samples.depth
    raise InvalidInputError("samples hold neither rgb nor depth")


def prepare_all(samples: Samples, spec: InputSpec) -> NDArray[np.float32]:
    return np.stack([spec.prepare(samples.frame(i)) for i in range(len(samples))])


def depth_normalisation(samples: Samples) -> tuple[float, float]:
    """(far, scale) in metres from the valid depth of a dataset (defaults without depth)."""
    if samples.depth is None:
        return 1.0, 0.25
    v = samples.depth[samples.depth > 0]
    if v.size == 0:
        return 1.0, 0.25
    lo, hi = np.percentile(v, [2, 98])
    return float(hi), float(max((hi - lo) / 2, 0.05))


def _jitter(x: torch.Tensor, g: torch.Generator) -> torch.Tensor:
    n = x.shape[0]
    a = 1 + 0.3 * (torch.rand(n, 1, 1, 1, generator=g) - 0.5)
    b = 0.1 * (torch.rand(n, 1, 1, 1, generator=g) - 0.5)
    return x * a + b + 0.01 * torch.randn(x.shape, generator=g)


def fit_unet(
    x: NDArray[np.float32], y: Mask, config: SegmenterConfig, desc: str = "segmenter", progress: bool = True
) -> tuple[UNet, dict[str, Any]]:
    """Train a UNet on prepared inputs ``x`` (n, C, s, s) and targets ``y`` (n, s, s)."""
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    n = len(x)
    n_val = max(1, round(config.val_fraction * n)) if n >= 10 else 0
    perm = rng.permutation(n)
    val, tr = perm[:n_val], perm[n_val:]
    net = UNet(x.shape[1], config.widths)
    opt = torch.optim.AdamW(net.parameters(), lr=config.lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=config.lr, total_steps=config.steps, pct_start=0.1)
    X = torch.from_numpy(x)
    Y = torch.from_numpy(y.astype(np.float32))[:, None]
    g = torch.Generator().manual_seed(config.seed)
    t0 = time.monotonic()
    bar = tqdm(range(config.steps), desc=desc, disable=not progress)
    losses: list[float] = []
    step = 0
    net.train()
    for step in bar:
        idx = torch.from_numpy(rng.choice(tr, size=min(config.batch, len(tr)), replace=len(tr) < config.batch))
        xb, yb = _jitter(X[idx], g), Y[idx]
        if rng.random() < 0.5:
            xb, yb = xb.flip(-1), yb.flip(-1)
        logits = net(xb)
        p = torch.sigmoid(logits)
        dice = 1 - (2 * (p * yb).sum((1, 2, 3)) + 1) / (p.sum((1, 2, 3)) + yb.sum((1, 2, 3)) + 1)
        loss = F.binary_cross_entropy_with_logits(logits, yb) + dice.mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        losses.append(float(loss.detach()))
        if step % 20 == 0:
            bar.set_postfix(loss=f"{np.mean(losses[-20:]):.3f}")
        if time.monotonic() - t0 > config.budget_s:
            break
    net.eval()
    stats: dict[str, Any] = {
        "steps": step + 1,
        "seconds": round(time.monotonic() - t0, 2),
        "final_loss": float(np.mean(losses[-20:])),
        "n_train": len(tr),
        "n_val": n_val,
        "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(config).items()},
    }
    if n_val:
        with torch.no_grad():
            pv = torch.sigmoid(net(X[torch.from_numpy(val)]))[:, 0].numpy() > 0.5
        stats["val_iou_vs_targets"] = float(np.mean([iou(pv[i], y[val[i]]) for i in range(n_val)]))
    return net, stats


def _spec(ds: Dataset, samples: Samples, config: SegmenterConfig) -> InputSpec:
    c, s = depth_normalisation(samples)
    return InputSpec(ds.modality, ds.manifest.resolution, config.size, None, c, s)


def _small_masks(masks: Mask, spec: InputSpec) -> Mask:
    return np.stack([spec.warp(m.astype(np.float32)) > 0.5 for m in masks])


def train_eef_segmenter(
    eef_dataset: Dataset, config: SegmenterConfig | None = None, progress: bool = True
) -> Segmenter:
    """EEF segmenter from an EEF-only dataset (no object in the gripper)."""
    config = config or SegmenterConfig()
    if eef_dataset.manifest.kind != "eef":
        raise InvalidInputError(
            f"{eef_dataset.root} is a {eef_dataset.manifest.kind!r} dataset; the EEF segmenter needs kind 'eef'"
        )
    samples = eef_dataset.load()
    masks = dataset_masks(primary_images(samples), n_partners=config.n_partners, seed=config.seed)
    spec = _spec(eef_dataset, samples, config)
    net, stats = fit_unet(prepare_all(samples, spec), _small_masks(masks, spec), config, "EEF segmenter", progress)
    stats["dataset"] = str(eef_dataset.root)
    return Segmenter(net, spec, "eef", "eef", stats)


def object_masks(samples: Samples, eef: Segmenter, config: SegmenterConfig | None = None) -> Mask:
    """Motion masks of the object dataset minus the EEF segmenter's output (camera-sized)."""
    config = config or SegmenterConfig()
    moving = dataset_masks(primary_images(samples), n_partners=config.n_partners, seed=config.seed)
    x = np.stack([eef.spec.prepare(samples.frame(i)) for i in range(len(samples))])
    p = eef.predict_small(x) > eef.threshold
    out = np.zeros_like(moving)
    for i in range(len(samples)):
        out[i] = clean_mask(moving[i] & ~eef.spec.unwarp_mask(p[i]), open_px=1, close_px=1)
    return out


def train_object_segmenter(
    object_dataset: Dataset, eef: Segmenter, config: SegmenterConfig | None = None, progress: bool = True
) -> tuple[Segmenter, Mask]:
    """Object segmenter; also returns the (camera-sized) target masks it was trained on."""
    config = config or SegmenterConfig()
    if object_dataset.manifest.kind != "object":
        raise InvalidInputError(f"{object_dataset.root} is a {object_dataset.manifest.kind!r} dataset, not 'object'")
    _ = modality_streams(object_dataset.modality)
    if eef.spec.modality != object_dataset.modality:
        raise InvalidInputError(
            f"EEF segmenter is for modality {eef.spec.modality!r}, the dataset is {object_dataset.modality!r}"
        )
    samples = object_dataset.load()
    targets = object_masks(samples, eef, config)
    spec = _spec(object_dataset, samples, config)
    net, stats = fit_unet(prepare_all(samples, spec), _small_masks(targets, spec), config, "object segmenter", progress)
    stats["dataset"] = str(object_dataset.root)
    return Segmenter(net, spec, "object", object_dataset.manifest.object, stats), targets

"""Training the EEF and object segmenters (paper §I-A, Algorithm 1 lines 7-12).

1. EEF segmenter (once per robot): motion masks (:func:`skilladapt.learning.segment.flow.dataset_masks`) of
   the EEF-only dataset are the targets of a small UNet.
2. Object segmenter (per object): a second UNet learns the object's masks, its targets made in one
   of two ways (:func:`object_masks`):

   * **paired** (preferred): the EEF-only collection visits the same displacement sequence as the
     object collection (same seed and ranges: :func:`skilladapt.learning.collect.sample_displacement`), so
     object sample ``i`` and EEF sample ``i`` show the gripper at the same pose, once with and once
     without the object. What changed between the two frames is the object, wherever it lies
     (in front of the background or of the fingers). "Changed" is judged against the two frames'
     own noise (:func:`skilladapt.learning.segment.flow.changed`: gain-matched RGB, depth thresholds that
     grow with the estimated noise at each depth, silhouettes common to both frames ignored):
     two captures by a real camera never agree bit for bit. Measured on the noisy sim rig
     (``python -m skilladapt.sim.segmentation --compare``, IoU against the true object mask,
     60 pairs): hammer 0.95 RGB / 0.90 depth, glass 0.61 / 0.38 (semi-transparent; its depth
     mostly sees through it) - ``docs/results/segmentation_compare.json``;
   * **subtracted** (the paper's, for samples without a partner): motion masks (EEF + object) minus
     the EEF segmenter's prediction. A segmenter trained only on EEF images over one static
     background may learn "everything that is not the background" and then erases the object too:
     in one measured run it labelled 82 % of the hammer as EEF and the targets had IoU 0.07.

:func:`check_segmentation` refuses (``SegmentationQualityError``) what cannot be trained on.

Both run on the whole frame resized to ``size``² (the crop of the alignment network is derived
from the object masks afterwards).
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from numpy.typing import NDArray
from torch.nn import functional as F  # noqa: N812
from tqdm.auto import tqdm

from skilladapt.errors import CorruptStateError, InvalidInputError, SegmentationQualityError
from skilladapt.learning.dataset import Dataset, Samples
from skilladapt.learning.device import resolve_device
from skilladapt.learning.modelio import InputSpec, load_model, save_model
from skilladapt.learning.segment.flow import changed, clean_mask, dataset_masks, iou
from skilladapt.learning.segment.unet import UNet
from skilladapt.protocols import Frame, modality_streams

Mask = NDArray[np.bool_]
log = logging.getLogger(__name__)


@dataclass
class SegmenterConfig:
    size: int = 64  # network input side (whole frame resized)
    widths: tuple[int, ...] = (16, 32, 64)
    steps: int = 600
    batch: int = 16
    lr: float = 3e-3
    #: opt-in wall-clock cap (s; None: off): training is step-limited so results do not depend on
    #: load; a run the cap stops is labelled ``complete: False`` in its stats (and its manifest)
    budget_s: float | None = None
    val_fraction: float = 0.1
    n_partners: int = 6
    seed: int = 0
    #: quality gate (:func:`check_segmentation`)
    min_val_iou: float = 0.5  # the object segmenter against its held-out targets
    max_empty_fraction: float = 0.2  # object targets with no pixel at all
    max_pair_background_change: float = 0.02  # paired frames differing far from anything that moves


class Segmenter:
    """A trained UNet + the input spec it needs; ``predict(frame)`` gives a camera-sized mask."""

    def __init__(self, net: UNet, spec: InputSpec, role: str, object_name: str, stats: dict[str, Any] | None = None):
        self.net = net.eval()
        self.device = next(net.parameters()).device  # where it runs (load(device=...), the training's)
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
            xb = torch.from_numpy(np.ascontiguousarray(x[i : i + 64])).to(self.device)
            out.append(torch.sigmoid(self.net(xb))[:, 0].cpu().numpy())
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
        path: Path,
        *,
        role: str | None = None,
        object_name: str | None = None,
        modality: str | None = None,
        device: str | torch.device | None = None,
    ) -> Segmenter:
        """A saved segmenter, verified (:func:`~skilladapt.learning.modelio.load_model`), on ``device``
        (:func:`~skilladapt.learning.device.resolve_device`; default the CPU)."""
        dev = resolve_device(device)
        state, m = load_model(path, kind="segmenter", object_name=object_name, modality=modality)
        if role is not None and m.get("role") != role:
            raise InvalidInputError(f"segmenter {path} is a {m.get('role')!r} segmenter, not {role!r}")
        try:
            arch = m["arch"]
            net = UNet(int(arch["in_channels"]), tuple(int(w) for w in arch["widths"]))
            net.load_state_dict(state)
            net.to(dev)
            spec = InputSpec.from_json(m["input"])
            return Segmenter(net, spec, str(m["role"]), str(m["object"]), m.get("training"))
        except (KeyError, TypeError, ValueError, IndexError, RuntimeError) as e:
            raise CorruptStateError(f"segmenter {path}: manifest or weights malformed ({type(e).__name__}: {e})") from e

    @property
    def complete(self) -> bool:
        """False when an opt-in wall-clock budget cut the training short (``SegmenterConfig.budget_s``)."""
        return self.stats.get("complete", True) is not False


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
    x: NDArray[np.float32],
    y: Mask,
    config: SegmenterConfig,
    desc: str = "segmenter",
    progress: bool = True,
    device: str | torch.device | None = None,
) -> tuple[UNet, dict[str, Any]]:
    """Train a UNet on prepared inputs ``x`` (n, C, s, s) and targets ``y`` (n, s, s), on ``device``
    (:func:`~skilladapt.learning.device.resolve_device`; default the CPU). The batches are drawn and
    augmented on the CPU either way, so the random draws do not depend on the device."""
    dev = resolve_device(device)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    n = len(x)
    n_val = max(1, round(config.val_fraction * n)) if n >= 10 else 0
    perm = rng.permutation(n)
    val, tr = perm[:n_val], perm[n_val:]
    net = UNet(x.shape[1], config.widths).to(dev)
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
        xb, yb = xb.to(dev), yb.to(dev)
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
        if config.budget_s is not None and time.monotonic() - t0 > config.budget_s:
            break
    net.eval()
    stopped_early = step + 1 < config.steps
    if stopped_early:
        log.warning(
            "%s stopped by budget_s=%s after %d of %d steps: labelled complete=False",
            desc,
            config.budget_s,
            step + 1,
            config.steps,
        )
    stats: dict[str, Any] = {
        "steps": step + 1,
        "steps_planned": config.steps,
        "complete": not stopped_early,
        "stopped_by": "budget_s" if stopped_early else "steps",
        "stopped_by_budget": stopped_early,
        "seconds": round(time.monotonic() - t0, 2),
        "final_loss": float(np.mean(losses[-20:])),
        "n_train": len(tr),
        "n_val": n_val,
        "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(config).items()},
    }
    if n_val:
        with torch.no_grad():
            pv = torch.sigmoid(net(X[torch.from_numpy(val)].to(dev)))[:, 0].cpu().numpy() > 0.5
        stats["val_iou_vs_targets"] = float(np.mean([iou(pv[i], y[val[i]]) for i in range(n_val)]))
    return net, stats


def _spec(ds: Dataset, samples: Samples, config: SegmenterConfig) -> InputSpec:
    c, s = depth_normalisation(samples)
    return InputSpec(ds.modality, ds.manifest.resolution, config.size, None, c, s)


def _small_masks(masks: Mask, spec: InputSpec) -> Mask:
    return np.stack([spec.warp(m.astype(np.float32)) > 0.5 for m in masks])


def train_eef_segmenter(
    eef_dataset: Dataset,
    config: SegmenterConfig | None = None,
    progress: bool = True,
    device: str | torch.device | None = None,
) -> Segmenter:
    """EEF segmenter from an EEF-only dataset (no object in the gripper), trained on ``device``."""
    config = config or SegmenterConfig()
    if eef_dataset.manifest.kind != "eef":
        raise InvalidInputError(
            f"{eef_dataset.root} is a {eef_dataset.manifest.kind!r} dataset; the EEF segmenter needs kind 'eef'"
        )
    samples = eef_dataset.load()
    masks = dataset_masks(primary_images(samples), n_partners=config.n_partners, seed=config.seed)
    spec = _spec(eef_dataset, samples, config)
    x, y = prepare_all(samples, spec), _small_masks(masks, spec)
    net, stats = fit_unet(x, y, config, "EEF segmenter", progress, device)
    stats["dataset"] = str(eef_dataset.root)
    return Segmenter(net, spec, "eef", "eef", stats)


#: measured displacements of paired samples: the same draws, landed within the arm's repeatability
#: and read through its encoders (~0.1 mm, ~0.1 mrad apart); two different draws differ by centimetres
PAIR_ATOL_N = 1e-3
PAIR_ATOL_M = 1e-3  # measured EEF positions of paired samples (1 mm)


def paired_indices(samples: Samples, eef_samples: Samples) -> NDArray[np.int64]:
    """For each object sample, the index of the EEF-only sample at the same pose (-1: none).

    Two samples pair when they are the same draw of the displacement sequence (same ``index``,
    same ``N``) and the robot measured the same EEF pose for both (1 mm, 1 mrad)."""
    pos = {int(k): j for j, k in enumerate(eef_samples.index)}
    out = np.full(len(samples), -1, np.int64)
    for i, k in enumerate(samples.index):
        j = pos.get(int(k))
        if j is None:
            continue
        if not np.allclose(samples.N[i], eef_samples.N[j], atol=PAIR_ATOL_N):
            continue
        dT = samples.T_world_eef[i] - eef_samples.T_world_eef[j]
        if np.abs(dT[:3, 3]).max() > PAIR_ATOL_M or np.abs(dT[:3, :3]).max() > 1e-3:
            continue
        out[i] = j
    return out


def _stream_pairs(samples: Samples, eef_samples: Samples) -> tuple[NDArray[Any], NDArray[Any]]:
    a, b = primary_images(samples), primary_images(eef_samples)
    if a.shape[1:] != b.shape[1:]:
        raise InvalidInputError(
            f"object frames {a.shape[1:]} and EEF-only frames {b.shape[1:]} differ: same camera and modality needed"
        )
    return a, b


def object_masks(
    samples: Samples,
    eef: Segmenter | None,
    config: SegmenterConfig | None = None,
    eef_samples: Samples | None = None,
) -> tuple[Mask, dict[str, Any]]:
    """Object target masks (camera-sized) and how they were made (module docstring).

    Paired samples (with ``eef_samples``) take what changed against their EEF-only partner; the
    rest take the motion mask minus ``eef``'s prediction (``eef`` is then required)."""
    config = config or SegmenterConfig()
    n = len(samples)
    pairs = np.full(n, -1, np.int64) if eef_samples is None else paired_indices(samples, eef_samples)
    moving = dataset_masks(primary_images(samples), n_partners=config.n_partners, seed=config.seed)
    out = np.zeros_like(moving)
    far_change: list[float] = []
    if (pairs >= 0).any():
        assert eef_samples is not None
        imgs, eef_imgs = _stream_pairs(samples, eef_samples)
        near = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (15, 15))
        for i in np.flatnonzero(pairs >= 0):
            # noise-aware: two captures of the same scene differ by the sensor's noise, not by zero
            m = clean_mask(changed(imgs[i], eef_imgs[pairs[i]]), open_px=1, close_px=1)
            # a change far from anything that moves means the scene (light, background) changed
            # between the two collections, not the object; measured after cleaning, so the
            # sensor's isolated outliers (noise tails, dropouts) are not taken for one
            nearby = cv2.dilate(moving[i].astype(np.uint8), near).astype(bool)
            far_change.append(float((m & ~nearby).mean()))
            out[i] = m
    rest = np.flatnonzero(pairs < 0)
    if len(rest):
        if eef is None:
            raise InvalidInputError(
                f"{len(rest)} of {n} object samples have no EEF-only partner at the same pose and no EEF "
                "segmenter was given to subtract; collect the EEF-only data with the same seed and ranges"
            )
        x = np.stack([eef.spec.prepare(samples.frame(int(i))) for i in rest])
        p = eef.predict_small(x) > eef.threshold
        for row, i in enumerate(rest):
            out[i] = clean_mask(moving[i] & ~eef.spec.unwarp_mask(p[row]), open_px=1, close_px=1)
    area = out.reshape(n, -1).sum(1)
    info: dict[str, Any] = {
        "paired_fraction": float((pairs >= 0).mean()),
        "empty_fraction": float((area == 0).mean()),
        "median_area_px": float(np.median(area)),
        "median_moving_area_px": float(np.median(moving.reshape(n, -1).sum(1))),
        "pair_background_change": float(np.median(far_change)) if far_change else None,
    }
    return out, info


def check_segmentation(stats: dict[str, Any], config: SegmenterConfig, what: str) -> None:
    """Raise :class:`SegmentationQualityError` when the targets or the trained segmenter are unusable."""
    problems = []
    t = stats.get("targets", {})
    if t.get("empty_fraction", 0.0) > config.max_empty_fraction:
        problems.append(
            f"{100 * t['empty_fraction']:.0f} % of the object target masks are empty (at most "
            f"{100 * config.max_empty_fraction:.0f} % expected): is the object in view and held?"
        )
    if (t.get("pair_background_change") or 0.0) > config.max_pair_background_change:
        problems.append(
            f"the paired object and EEF-only frames differ on {100 * t['pair_background_change']:.1f} % of the "
            f"frame away from the robot (at most {100 * config.max_pair_background_change:.1f} % expected): the "
            "light or the background changed between the two collections (collect the EEF-only data again), or, "
            "with depth, the sensor's depth of this object is unstable (a specular or transparent surface: "
            "use RGB or RGB-D for it)"
        )
    v = stats.get("val_iou_vs_targets")
    if v is not None and v < config.min_val_iou:
        problems.append(
            f"the segmenter reaches IoU {v:.2f} on its held-out targets (at least {config.min_val_iou:.2f} "
            "expected): train longer (SegmenterConfig.steps) or check the targets"
        )
    if problems:
        raise SegmentationQualityError(f"{what}: " + "; ".join(problems))


def train_object_segmenter(
    object_dataset: Dataset,
    eef: Segmenter | None,
    config: SegmenterConfig | None = None,
    progress: bool = True,
    eef_dataset: Dataset | None = None,
    device: str | torch.device | None = None,
) -> tuple[Segmenter, Mask]:
    """Object segmenter; also returns the (camera-sized) target masks it was trained on.

    With ``eef_dataset`` (the EEF-only collection of the same displacement sequence) the targets
    are paired differences; samples without a partner fall back on subtracting ``eef``'s masks.
    Raises :class:`SegmentationQualityError` when the result is unusable (:func:`check_segmentation`).
    ``device``: where it trains (:func:`~skilladapt.learning.device.resolve_device`; default the CPU)."""
    config = config or SegmenterConfig()
    if object_dataset.manifest.kind != "object":
        raise InvalidInputError(f"{object_dataset.root} is a {object_dataset.manifest.kind!r} dataset, not 'object'")
    _ = modality_streams(object_dataset.modality)
    if eef is not None and eef.spec.modality != object_dataset.modality:
        raise InvalidInputError(
            f"EEF segmenter is for modality {eef.spec.modality!r}, the dataset is {object_dataset.modality!r}"
        )
    eef_samples = None
    if eef_dataset is not None:
        if eef_dataset.manifest.kind != "eef":
            raise InvalidInputError(f"{eef_dataset.root} is a {eef_dataset.manifest.kind!r} dataset, not 'eef'")
        if eef_dataset.modality != object_dataset.modality:
            raise InvalidInputError(
                f"EEF-only dataset is {eef_dataset.modality!r}, the object dataset {object_dataset.modality!r}"
            )
        eef_samples = eef_dataset.load()
    samples = object_dataset.load()
    targets, info = object_masks(samples, eef, config, eef_samples)
    spec = _spec(object_dataset, samples, config)
    x, y = prepare_all(samples, spec), _small_masks(targets, spec)
    net, stats = fit_unet(x, y, config, "object segmenter", progress, device)
    stats["dataset"] = str(object_dataset.root)
    stats["targets"] = info
    check_segmentation(stats, config, f"object segmenter of {object_dataset.manifest.object!r}")
    return Segmenter(net, spec, "object", object_dataset.manifest.object, stats), targets

"""Can the alignment encoder see a global depth offset? A synthetic check (about 2.5 min on 2 cores).

The learned depth models barely see the EEF axis along the camera's line of sight (README). This
check isolates the input normalisation. Each synthetic depth crop shows a blob of varying shape
and relief at 0.60 m plus an offset in [-1, 1] cm, which is the target. The project's AlignNet
(GroupNorm, CoordConv, attention) is trained for the same wall time on three inputs:
``(1 m - d) / 0.25 m`` (the default ``InputSpec``), the same without GroupNorm, and depth centred on
the reference ``(0.70 m - d) / 0.10 m``. It prints the held-out error and the slope of the
prediction against the truth.

Usage: .venv/bin/python research/depth_offset_check.py (a study, not shipped: research/README.md)
"""

from __future__ import annotations

import time

import numpy as np
import torch
from torch import nn

from skilladapt.learning.align.model import AlignArch, AlignNet

SIDE = 32


def make(rng: np.random.Generator, n: int, far: float, scale: float) -> tuple[torch.Tensor, torch.Tensor]:
    yy, xx = np.mgrid[0:SIDE, 0:SIDE] / SIDE
    x = np.zeros((n, 1, SIDE, SIDE), np.float32)
    y = rng.uniform(-1, 1, n).astype(np.float32)  # the offset, in cm
    for i in range(n):
        cx, cy = rng.uniform(0.35, 0.65, 2)
        r = rng.uniform(0.15, 0.3)
        mask = ((xx - cx) ** 2 / r**2 + (yy - cy) ** 2 / (0.5 * r) ** 2) < 1
        relief = 0.02 * np.cos(6 * (xx - cx)) * rng.uniform(0.5, 1.5)
        d = 0.60 + 0.01 * y[i] + relief + rng.normal(0, 0.002, (SIDE, SIDE))
        x[i, 0] = np.where(mask, (far - d) / scale, 0.0)
    return torch.tensor(x), torch.tensor(y)[:, None]


def run(name: str, far: float, scale: float, no_norm: bool = False, seconds: float = 45.0) -> None:
    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    xtr, ytr = make(rng, 3000, far, scale)
    xte, yte = make(rng, 400, far, scale)
    net = AlignNet(AlignArch(in_channels=1, size=SIDE, widths=(8, 16, 32), hidden=64, separate=False))
    if no_norm:
        for module in list(net.modules()):
            for key, child in list(module.named_children()):
                if isinstance(child, nn.GroupNorm):
                    setattr(module, key, nn.Identity())
    opt = torch.optim.AdamW(net.parameters(), 2e-3)
    t0, epochs = time.time(), 0
    while time.time() - t0 < seconds:
        perm = torch.randperm(len(xtr))
        for b in range(0, len(xtr), 64):
            i = perm[b : b + 64]
            loss = nn.functional.smooth_l1_loss(net(xtr[i])[:, :1], ytr[i], beta=0.1)
            opt.zero_grad()
            loss.backward()
            opt.step()
        epochs += 1
    with torch.no_grad():
        p = net(xte)[:, :1]
    err_mm = (p - yte).abs().mean().item() * 10
    identity_mm = yte.abs().mean().item() * 10
    slope = np.polyfit(yte[:, 0].numpy(), p[:, 0].numpy(), 1)[0]
    print(
        f"{name:42s} {epochs:3d} epochs, held-out error {err_mm:.2f} mm (identity {identity_mm:.2f}), slope {slope:.2f}"
    )


def main() -> None:
    torch.set_num_threads(2)
    run("default: (1 m - d) / 0.25 m, GroupNorm", 1.0, 0.25)
    run("default normalisation, GroupNorm removed", 1.0, 0.25, no_norm=True)
    run("centred: (0.70 m - d) / 0.10 m, GroupNorm", 0.70, 0.10)


if __name__ == "__main__":
    main()

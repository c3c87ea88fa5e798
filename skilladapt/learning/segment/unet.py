"""A small UNet (paper §I-A: "all our segmentation networks use the UNet architecture")."""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F  # noqa: N812

from skilladapt.learning.nn import ConvBlock


class UNet(nn.Module):
    """Encoder ``widths`` with max-pooling, bilinear-upsampling decoder with skips, 1x1 logits head.

    Input side must be divisible by ``2**(len(widths)-1)``.
    """

    def __init__(self, in_channels: int, widths: tuple[int, ...] = (16, 32, 64), out_channels: int = 1) -> None:
        super().__init__()
        self.in_channels = in_channels
        self.widths = tuple(int(w) for w in widths)
        self.down = nn.ModuleList()
        c = in_channels
        for w in self.widths:
            self.down.append(ConvBlock(c, w))
            c = w
        self.up = nn.ModuleList()
        for w in reversed(self.widths[:-1]):
            self.up.append(ConvBlock(c + w, w))
            c = w
        self.head = nn.Conv2d(c, out_channels, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        skips = []
        for i, block in enumerate(self.down):
            x = block(x)
            if i < len(self.down) - 1:
                skips.append(x)
                x = F.max_pool2d(x, 2)
        for block in self.up:
            s = skips.pop()
            x = F.interpolate(x, size=s.shape[-2:], mode="bilinear", align_corners=False)
            x = block(torch.cat([x, s], dim=1))
        return self.head(x)

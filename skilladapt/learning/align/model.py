"""The alignment network (paper §I-D): UNet-style encoder with CoordConv and self-attention, MLP head.

``AlignNet`` regresses the displacement of a sample from its segmented object crop. The paper
trains one network for the position DoFs and one for the orientation DoFs and found that best, so
by default there are two complete encoder+head branches (``separate=True``); ``separate=False``
shares one encoder between the two heads (half the compute).

Outputs are normalised: ``[t / t_scale, r / r_scale]`` of the EEF displacement ``N`` (t in metres,
r its rotation vector), with the per-axis scales = the training ranges; :class:`AlignmentModel`
turns them into the label ``N⁻¹`` (4x4), i.e. the displacement that aligns the grasp to the
reference grasp. RGB (3 channels), depth (1) and RGB-D (4) inputs only differ in ``in_channels``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn
from torch.nn import functional as F  # noqa: N812

from skilladapt.errors import CorruptStateError, InvalidInputError, SkillAdaptError
from skilladapt.geometry import se3
from skilladapt.learning.device import resolve_device
from skilladapt.learning.modelio import InputSpec, load_model, save_model
from skilladapt.learning.nn import ConvBlock
from skilladapt.learning.ranges import Ranges
from skilladapt.protocols import Frame
from skilladapt.types import F64


class CoordConvBlock(nn.Module):
    """ConvBlock over the input with two coordinate channels appended (CoordConv)."""

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.block = ConvBlock(cin + 2, cout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n, _, h, w = x.shape
        ys = torch.linspace(-1, 1, h, dtype=x.dtype, device=x.device).view(1, 1, h, 1).expand(n, 1, h, w)
        xs = torch.linspace(-1, 1, w, dtype=x.dtype, device=x.device).view(1, 1, 1, w).expand(n, 1, h, w)
        return self.block(torch.cat([x, ys, xs], dim=1))


class SelfAttention2d(nn.Module):
    """SAGAN-style self-attention over the spatial positions, with a learned residual gate."""

    def __init__(self, ch: int) -> None:
        super().__init__()
        self.qk = max(ch // 8, 4)
        self.q = nn.Conv2d(ch, self.qk, 1)
        self.k = nn.Conv2d(ch, self.qk, 1)
        self.v = nn.Conv2d(ch, ch, 1)
        self.gamma = nn.Parameter(torch.zeros(1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n, c, h, w = x.shape
        q = self.q(x).flatten(2).transpose(1, 2)  # n, hw, qk
        k = self.k(x).flatten(2)  # n, qk, hw
        a = torch.softmax(q @ k / self.qk**0.5, dim=-1)  # n, hw, hw
        v = self.v(x).flatten(2)  # n, c, hw
        out = (v @ a.transpose(1, 2)).view(n, c, h, w)
        return x + self.gamma * out


class Encoder(nn.Module):
    """UNet down path (double conv + max-pool) with CoordConv blocks; attention at the last stage."""

    def __init__(self, cin: int, widths: tuple[int, ...], pool_to: int = 4) -> None:
        super().__init__()
        self.blocks = nn.ModuleList()
        c = cin
        for w in widths:
            self.blocks.append(CoordConvBlock(c, w))
            c = w
        self.attn = SelfAttention2d(c)
        self.pool_to = pool_to
        self.out_dim = c * pool_to * pool_to

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for i, b in enumerate(self.blocks):
            if i > 0:
                x = F.max_pool2d(x, 2)
            x = b(x)
        x = self.attn(x)
        return F.adaptive_avg_pool2d(x, self.pool_to).flatten(1)


def _mlp(cin: int, hidden: int, cout: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(cin, hidden),
        nn.SiLU(inplace=True),
        nn.Linear(hidden, hidden // 2),
        nn.SiLU(inplace=True),
        nn.Linear(hidden // 2, cout),
    )


@dataclass(frozen=True)
class AlignArch:
    in_channels: int = 3
    size: int = 64
    widths: tuple[int, ...] = (8, 16, 32, 64)
    hidden: int = 128
    separate: bool = True

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["widths"] = list(self.widths)
        return d

    @staticmethod
    def from_json(d: dict[str, Any]) -> AlignArch:
        return AlignArch(
            int(d["in_channels"]),
            int(d["size"]),
            tuple(int(w) for w in d["widths"]),
            int(d["hidden"]),
            bool(d["separate"]),
        )


class AlignNet(nn.Module):
    """(n, C, s, s) -> (n, 6) normalised ``[t/t_scale, r/r_scale]`` of the displacement ``N``."""

    def __init__(self, arch: AlignArch) -> None:
        super().__init__()
        self.arch = arch
        self.pos_encoder = Encoder(arch.in_channels, arch.widths)
        self.pos_head = _mlp(self.pos_encoder.out_dim, arch.hidden, 3)
        if arch.separate:
            self.rot_encoder: Encoder | None = Encoder(arch.in_channels, arch.widths)
        else:
            self.rot_encoder = None
        self.rot_head = _mlp(self.pos_encoder.out_dim, arch.hidden, 3)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        fp = self.pos_encoder(x)
        fr = self.rot_encoder(x) if self.rot_encoder is not None else fp
        return torch.cat([self.pos_head(fp), self.rot_head(fr)], dim=1)


def label_scales(ranges: Ranges) -> NDArray[np.float64]:
    """Per-output scales (6,) = the sampling ranges (metres, radians)."""
    return np.concatenate([ranges.translation_m, ranges.rotation_rad]).astype(float)


def outputs_to_alignment(y: NDArray[np.floating[Any]], scales: NDArray[np.float64]) -> F64:
    """Network outputs (n, 6) -> predicted labels ``N⁻¹`` (n, 4, 4)."""
    v = np.asarray(y, float) * scales
    return se3.inverse(se3.from_xyz_rotvec(v))


def alignment_to_targets(label: F64, scales: NDArray[np.float64]) -> NDArray[np.float32]:
    """Labels ``N⁻¹`` (n, 4, 4) -> normalised targets (n, 6)."""
    return (se3.to_xyz_rotvec(se3.inverse(label)) / scales).astype(np.float32)


class AlignmentModel:
    """A trained alignment network with its input spec, ranges and reference pose.

    ``role``: "coarse" (f, the full range) or "fine" (g, near the reference). :meth:`predict`
    returns the label ``N⁻¹`` = the EEF displacement (EEF frame) that aligns the grasp seen in the
    frame to the reference grasp, as if the EEF were at the reference pose.
    """

    def __init__(
        self,
        net: AlignNet,
        spec: InputSpec,
        ranges: Ranges,
        R_world_eef: F64,
        object_name: str,
        role: str,
        stats: dict[str, Any] | None = None,
    ) -> None:
        self.net = net.eval()
        self.device = next(net.parameters()).device  # where it runs (load(device=...), the training's)
        self.spec = spec
        self.ranges = ranges
        self.scales = label_scales(ranges)
        self.R_world_eef = se3.check_rigid(R_world_eef, "R_world_eef")
        self.object_name = object_name
        self.role = role
        self.stats = dict(stats or {})

    @torch.no_grad()
    def predict_inputs(self, x: NDArray[np.float32]) -> F64:
        """Prepared inputs (n, C, s, s) -> labels ``N⁻¹`` (n, 4, 4)."""
        if x.ndim != 4 or x.shape[1:] != (self.spec.channels, self.spec.size, self.spec.size):
            raise InvalidInputError(
                f"alignment input must be (n, {self.spec.channels}, {self.spec.size}, {self.spec.size}); got {x.shape}"
            )
        y = self.net(torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32)).to(self.device)).cpu().numpy()
        return outputs_to_alignment(y, self.scales)

    def predict(self, frame: Frame, object_mask: NDArray[np.bool_]) -> F64:
        """One frame + its (camera-sized) object mask -> ``N⁻¹`` (4, 4)."""
        return self.predict_inputs(self.spec.prepare(frame, object_mask)[None])[0]

    def save(self, path: Path) -> Path:
        return save_model(
            path,
            self.net.state_dict(),
            {
                "kind": "align",
                "role": self.role,
                "object": self.object_name,
                "modality": self.spec.modality,
                "input": self.spec,
                "arch": self.net.arch.to_json(),
                "ranges": self.ranges.to_json(),
                "R_world_eef": self.R_world_eef.tolist(),
                "training": self.stats,
            },
        )

    @staticmethod
    def load(
        path: Path,
        *,
        object_name: str | None = None,
        modality: str | None = None,
        role: str | None = None,
        input_spec: InputSpec | None = None,
        device: str | torch.device | None = None,
    ) -> AlignmentModel:
        """A saved alignment model, verified (:func:`~skilladapt.learning.modelio.load_model`), on
        ``device`` (:func:`~skilladapt.learning.device.resolve_device`; default the CPU)."""
        dev = resolve_device(device)
        state, m = load_model(path, kind="align", object_name=object_name, modality=modality, input_spec=input_spec)
        if role is not None and m.get("role") != role:
            raise InvalidInputError(f"alignment model {path} is the {m.get('role')!r} model, not {role!r}")
        try:
            net = AlignNet(AlignArch.from_json(m["arch"]))
            net.load_state_dict(state)
            net.to(dev)
            return AlignmentModel(
                net,
                InputSpec.from_json(m["input"]),
                Ranges.from_json(m["ranges"]),
                np.array(m["R_world_eef"], float),
                str(m["object"]),
                str(m["role"]),
                m.get("training"),
            )
        except (KeyError, TypeError, ValueError, IndexError, RuntimeError) as e:
            if isinstance(e, SkillAdaptError):
                raise CorruptStateError(f"alignment model {path}: {e}") from e
            raise CorruptStateError(
                f"alignment model {path}: manifest or weights malformed (the weights must fit the "
                f"architecture; {type(e).__name__}: {e})"
            ) from e

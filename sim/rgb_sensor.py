"""A consumer RGB-D camera's colour stream, applied to MuJoCo's noiseless render (seeded, per capture).

The render is taken as the image an ideal camera would deliver after its ISP (8-bit, display
encoded, in DN = digital numbers 0..255). What this model adds, per capture:

* **auto-exposure drift**: the whole image scaled by ``1 + U(-exposure_drift, +exposure_drift)``
  (auto-exposure re-settles between captures, by a few per cent on a static scene);
* **white-balance drift**: each channel scaled by its own ``1 + U(-wb_drift, +wb_drift)``
  (auto white balance re-estimates the illuminant every frame);
* **sensor noise**: (nearly) Gaussian (:func:`unit_normal_fast`), signal-dependent, per pixel and channel,
  ``σ²(s) = read_noise_dn² + shot_gain_dn · s`` for a signal ``s`` in DN (read noise plus
  photon shot noise, whose variance grows linearly with the collected signal);
* rounding and clipping back to uint8.

Default levels, for an Azure-Kinect / RealSense-D4xx class colour camera (small-pixel rolling
shutter CMOS, 8-bit output after ISP denoising) at indoor light:

* read noise σ = 1.5 DN: the dark-frame noise such cameras deliver after ISP is 1-2 DN;
* ``shot_gain_dn`` = 0.05 DN per DN: mid-grey (128 DN) then has σ = √(1.5² + 0.05·128) = 2.9 DN
  (SNR ≈ 44 at mid-grey; measured consumer colour streams indoors sit at 2-4 DN), white (255) 3.9 DN;
* exposure ±2.5 % and white balance ±1.5 % per channel: the frame-to-frame flicker of auto
  exposure / white balance on a static scene (a few DN at mid-grey).

Noise is independent per pixel (demosaicing and ISP denoising correlate it over a few pixels on
a real camera; left out). :meth:`RGBSensorModel.sigma_dn` is the model's own per-pixel σ, for
tests; the method never sees it (it estimates noise from its images,
:mod:`skilladapt.learning.segment.flow`). Cost: ~2 ms per 256² frame (float32 arithmetic, one normal
draw per channel value).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import InvalidInputError, ShapeError


@dataclass(frozen=True)
class RGBSensorModel:
    """Noise and drift of an 8-bit colour stream (module docstring). Levels in DN (0..255)."""

    read_noise_dn: float = 1.5
    shot_gain_dn: float = 0.05
    exposure_drift: float = 0.025
    wb_drift: float = 0.015
    #: switches for ablations: each factor alone can be turned off
    noise: bool = True
    drift: bool = True

    def __post_init__(self) -> None:
        for name in ("read_noise_dn", "shot_gain_dn", "exposure_drift", "wb_drift"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v < 0:
                raise InvalidInputError(f"RGBSensorModel.{name} must be finite and >= 0; got {v}")
        if self.exposure_drift >= 1 or self.wb_drift >= 1:
            raise InvalidInputError("RGBSensorModel drifts are fractions below 1")

    def sigma_dn(self, signal_dn: NDArray[np.floating]) -> NDArray[np.float64]:
        """The modelled noise σ (DN) at a signal level (DN), before rounding."""
        s = np.clip(np.asarray(signal_dn, np.float64), 0, None)
        return np.sqrt(self.read_noise_dn**2 + self.shot_gain_dn * s) if self.noise else np.zeros_like(s)

    def draw_gains(self, rng: np.random.Generator) -> NDArray[np.float32]:
        """The per-channel gain (3,) of one capture: exposure × white balance (ones without drift)."""
        if not self.drift:
            return np.ones(3, np.float32)
        exposure = 1.0 + rng.uniform(-self.exposure_drift, self.exposure_drift)
        wb = 1.0 + rng.uniform(-self.wb_drift, self.wb_drift, 3)
        return (exposure * wb).astype(np.float32)

    def apply(self, rgb: NDArray[np.uint8], rng: np.random.Generator) -> NDArray[np.uint8]:
        """One capture of the ideal image ``rgb`` (H, W, 3) uint8; returns a new uint8 image."""
        a = np.asarray(rgb)
        if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8:
            raise ShapeError(f"RGBSensorModel.apply expects an (H, W, 3) uint8 image; got {a.shape} {a.dtype}")
        s = a.astype(np.float32) * self.draw_gains(rng)
        if self.noise:
            sigma = np.sqrt(np.float32(self.read_noise_dn**2) + np.float32(self.shot_gain_dn) * s)
            s += sigma * unit_normal_fast(rng, a.shape)
        np.clip(s, 0.0, 255.0, out=s)
        return np.rint(s, out=s).astype(np.uint8)


_IH_MEAN = 4 * 255 / 2
_IH_SD = float(np.sqrt(4 * (256**2 - 1) / 12))


def unit_normal_fast(rng: np.random.Generator, shape: tuple[int, ...]) -> NDArray[np.float32]:
    """Zero-mean, unit-variance, nearly normal float32 noise: the sum of four uniform bytes
    (Irwin-Hall, n = 4; bounded at ±3.5 σ, excess kurtosis -0.3), ~4x faster than
    ``rng.standard_normal`` (1.9 ms for 256² x 3 values on our CPU), which alone would eat the
    camera's 3 ms budget for noise."""
    n = int(np.prod(shape))
    b = np.frombuffer(rng.bytes(4 * n), np.uint8).reshape(4, n)
    x = b[0].astype(np.int16) + b[1] + b[2] + b[3]
    out = x.astype(np.float32)
    out -= np.float32(_IH_MEAN)
    out *= np.float32(1.0 / _IH_SD)
    return out.reshape(shape)

"""A time-of-flight depth camera model applied to MuJoCo's ideal depth (docs/design.md §4).

What real ToF cameras (Kinect v2 / Azure Kinect / L515 class) get wrong, and what this model
reproduces, seeded:

* **range-dependent noise**: Gaussian, ``σ(z) = noise_base_m + noise_quad_m · z²``;
* **quantisation** to ``quantization_m`` (1 mm, the uint16-millimetre output);
* **range limits**: nothing returned outside ``[min_range_m, max_range_m]``;
* **flying pixels** at depth discontinuities: a pixel whose 3x3 neighbourhood spans more than
  ``edge_threshold_m`` returns a value between the foreground and background
  (``flying_pixel_prob``) or nothing (``edge_dropout_prob``);
* **specular (metal) surfaces**: the emitted light is mirrored away or returns by several
  bounces, so in spatially coherent blobs (``blob_px``) the pixel returns nothing
  (``specular_dropout``) or a depth that is too long by ``specular_bias_m`` (multipath);
* **transparent (glass) surfaces**: the light mostly passes through, so the pixel returns nothing
  (``transparent_dropout``), the surface *behind* the glass (``transparent_see_through``), or
  a mixture of the two (the rest).

Which pixels are specular or transparent comes from a segmentation pass rendered inside the
simulator (:class:`skilladapt.sim.camera.SimCamera`) and the per-geom surface of the grasped
object; the method only ever receives the corrupted depth. Depth 0.0 = no return.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from skilladapt.sim.scene import SURFACE_CODE

F32 = NDArray[np.float32]


@dataclass(frozen=True)
class ToFDepthModel:
    min_range_m: float = 0.15
    max_range_m: float = 3.0
    noise_base_m: float = 0.001
    noise_quad_m: float = 0.0015
    quantization_m: float = 0.001
    edge_threshold_m: float = 0.02
    flying_pixel_prob: float = 0.5
    edge_dropout_prob: float = 0.25
    specular_dropout: float = 0.6
    specular_bias_m: tuple[float, float] = (0.02, 0.12)
    transparent_dropout: float = 0.35
    transparent_see_through: float = 0.45
    blob_px: int = 5

    def _blobs(self, rng: np.random.Generator, shape: tuple[int, int]) -> NDArray[np.float64]:
        """Smooth random field in [0, 1], uniform marginals, correlated over ~``blob_px`` pixels."""
        H, W = shape
        s = max(1, int(self.blob_px))
        small = rng.standard_normal((H // s + 2, W // s + 2)).astype(np.float32)
        field = cv2.resize(small, (W + 2 * s, H + 2 * s), interpolation=cv2.INTER_CUBIC)[s : s + H, s : s + W]
        field = (field - field.mean()) / max(float(field.std()), 1e-6)
        # back to (nearly) uniform marginals: logistic approximation of the normal CDF
        return 1.0 / (1.0 + np.exp(-1.702 * field.astype(np.float64)))

    def apply(
        self,
        depth_true: NDArray[np.floating],
        surface: NDArray[np.integer] | None,
        rng: np.random.Generator,
        depth_behind: NDArray[np.floating] | None = None,
    ) -> F32:
        """Corrupt an ideal depth image.

        ``depth_true``: (H, W) metres along the optical axis. ``surface``: (H, W) per-pixel
        surface code (-1 not the object, else :data:`skilladapt.sim.scene.SURFACE_CODE`).
        ``depth_behind``: depth with the transparent geoms hidden (needed only when some pixel is
        transparent). Returns float32, 0.0 where nothing was returned.
        """
        z = np.asarray(depth_true, dtype=np.float64).copy()
        H, W = z.shape
        drop = np.zeros((H, W), dtype=bool)
        valid = (z > 0) & np.isfinite(z)

        # flying pixels / edge dropouts, from the true geometry
        zmax = cv2.dilate(z.astype(np.float32), np.ones((3, 3), np.uint8)).astype(np.float64)
        zmin = cv2.erode(z.astype(np.float32), np.ones((3, 3), np.uint8)).astype(np.float64)
        edge = valid & ((zmax - zmin) > self.edge_threshold_m)
        u = rng.random((H, W))
        fly = edge & (u < self.flying_pixel_prob)
        edge_drop = edge & (u >= self.flying_pixel_prob) & (u < self.flying_pixel_prob + self.edge_dropout_prob)
        mix = rng.random((H, W))
        z = np.where(fly, zmin + mix * (zmax - zmin), z)
        drop |= edge_drop

        if surface is not None:
            spec = surface == SURFACE_CODE["specular"]
            if spec.any():
                b = self._blobs(rng, (H, W))
                drop |= spec & (b < self.specular_dropout)
                bias = self.specular_bias_m[0] + self._blobs(rng, (H, W)) * (
                    self.specular_bias_m[1] - self.specular_bias_m[0]
                )
                z = np.where(spec & ~drop, z + bias, z)
            glass = surface == SURFACE_CODE["transparent"]
            if glass.any():
                behind = z if depth_behind is None else np.asarray(depth_behind, dtype=np.float64)
                b = self._blobs(rng, (H, W))
                drop |= glass & (b < self.transparent_dropout)
                see = glass & ~drop & (b < self.transparent_dropout + self.transparent_see_through)
                mixed = glass & ~drop & ~see
                alpha = 0.3 + 0.6 * self._blobs(rng, (H, W))
                z = np.where(see, behind, z)
                z = np.where(mixed, z + alpha * (behind - z), z)

        sigma = self.noise_base_m + self.noise_quad_m * z * z
        z = z + rng.standard_normal((H, W)) * sigma
        if self.quantization_m > 0:
            z = np.round(z / self.quantization_m) * self.quantization_m
        drop |= ~valid | (z < self.min_range_m) | (z > self.max_range_m)
        z[drop] = 0.0
        return z.astype(np.float32)

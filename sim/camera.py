"""The fixed external camera as a :class:`skilladapt.protocols.Camera` (RGB, depth or RGB-D).

Rendering is MuJoCo's offscreen OpenGL (EGL; software Mesa on our CPU machines). Shadows are off
by default (``SceneConfig.shadows``): measured on this 2-core machine at 256² (decimated robot
meshes, see :mod:`skilladapt.sim.assets`), an RGB frame takes ~16 ms without and ~165 ms with
shadows, and the static, evenly lit background the method assumes does not need them. Depth
goes through the time-of-flight model (:mod:`skilladapt.sim.depth_sensor`) unless
``depth_model=None`` (ideal depth).

:func:`randomize_appearance` varies lights and the colours of the table, floor and backdrop
(seeded) between episodes; the robot and the grasped object keep their looks.
"""

from __future__ import annotations

from typing import Literal

import mujoco
import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import InvalidInputError
from skilladapt.protocols import Frame
from skilladapt.sim.depth_sensor import ToFDepthModel
from skilladapt.sim.scene import SURFACE_CODE, SimWorld

Modality = Literal["rgb", "depth", "rgbd"]
_DEFAULT_TOF = ToFDepthModel()


class SimCamera:
    """The scene's external camera. ``modality`` fixes what :meth:`capture` returns.

    ``resolution`` (H, W) defaults to ``world.config.camera.resolution``. ``depth_model`` is the
    sensor model for the depth stream (``None`` = ideal depth); ``seed`` seeds its noise.
    """

    def __init__(
        self,
        world: SimWorld,
        modality: Modality = "rgb",
        *,
        resolution: tuple[int, int] | None = None,
        depth_model: ToFDepthModel | None = _DEFAULT_TOF,
        seed: int = 0,
    ) -> None:
        if modality not in ("rgb", "depth", "rgbd"):
            raise InvalidInputError(f"modality must be 'rgb', 'depth' or 'rgbd'; got {modality!r}")
        H, W = resolution if resolution is not None else world.config.camera.resolution
        if H < 8 or W < 8:
            raise InvalidInputError(f"resolution must be at least 8x8; got {(H, W)}")
        g = world.model.vis.global_
        if g.offwidth < W or g.offheight < H:
            raise InvalidInputError(
                f"resolution {(H, W)} exceeds the offscreen buffer {g.offheight}x{g.offwidth}; set "
                "SceneConfig.camera.resolution to it so build_world sizes the buffer"
            )
        self.world = world
        self.modality: Modality = modality
        self._res = (int(H), int(W))
        self.depth_model = depth_model
        self.rng = np.random.default_rng(seed)
        self.camera_id = world.camera_id

    @property
    def resolution(self) -> tuple[int, int]:
        return self._res

    # ---- passes -----------------------------------------------------------------------------

    def _renderer(self, see_through: bool = False) -> mujoco.Renderer:
        r = self.world.renderer(*self._res)
        opt = self.world.scene_option(see_through=see_through)
        r.update_scene(self.world.data, camera=self.camera_id, scene_option=opt)
        return r

    def render_rgb(self) -> NDArray[np.uint8]:
        r = self._renderer()
        r.disable_depth_rendering()
        r.disable_segmentation_rendering()
        return r.render()

    def render_depth_true(self, *, see_through: bool = False) -> NDArray[np.float32]:
        """Ideal metric depth along the optical axis (``see_through`` hides transparent geoms)."""
        r = self._renderer(see_through)
        r.disable_segmentation_rendering()
        r.enable_depth_rendering()
        try:
            d = r.render().astype(np.float32)
        finally:
            r.disable_depth_rendering()
        far = self.world.model.vis.map.zfar * self.world.model.stat.extent
        d[d >= 0.999 * far] = 0.0
        return d

    def render_segmentation(self) -> NDArray[np.int32]:
        """(H, W) geom id per pixel, -1 where no geom."""
        r = self._renderer()
        r.disable_depth_rendering()
        r.enable_segmentation_rendering()
        try:
            seg = r.render()
        finally:
            r.disable_segmentation_rendering()
        ids = seg[..., 0].astype(np.int32)
        ids[seg[..., 1] != int(mujoco.mjtObj.mjOBJ_GEOM)] = -1
        return ids

    def surface_map(self, geom_ids: NDArray[np.int32] | None = None) -> NDArray[np.int8]:
        """Per-pixel surface code of the grasped object (-1 elsewhere)."""
        ids = self.render_segmentation() if geom_ids is None else geom_ids
        lut = self.world.geom_surface
        out = np.full(ids.shape, -1, dtype=np.int8)
        ok = ids >= 0
        out[ok] = lut[ids[ok]]
        return out

    def render_depth(self) -> NDArray[np.float32]:
        """Depth as the sensor reports it (the ToF model applied), 0.0 = no return."""
        z = self.render_depth_true()
        if self.depth_model is None:
            return z
        surf = None
        behind = None
        if (self.world.geom_surface > SURFACE_CODE["matte"]).any():
            surf = self.surface_map()
            if (surf == SURFACE_CODE["transparent"]).any():
                behind = self.render_depth_true(see_through=True)
        return self.depth_model.apply(z, surf, self.rng, behind)

    # ---- Camera protocol ------------------------------------------------------------------------

    def capture(self) -> Frame:
        rgb = self.render_rgb() if self.modality in ("rgb", "rgbd") else None
        depth = self.render_depth() if self.modality in ("depth", "rgbd") else None
        return Frame(
            rgb=rgb,
            depth=depth,
            timestamp=float(self.world.data.time),
            meta={"camera": self.world.config.camera.name, "modality": self.modality},
        )


def randomize_appearance(world: SimWorld, rng: np.random.Generator, strength: float = 1.0) -> None:
    """Vary the lights and the table/floor/backdrop colours (seeded); :meth:`SimWorld.reset_appearance` undoes it.

    ``strength`` 1.0: light intensity ×[0.7, 1.3], light positions ±0.3 m, colours ±0.08 per channel."""
    world.reset_appearance()
    m = world.model
    s = float(strength)
    m.light_diffuse[:] = np.clip(m.light_diffuse * rng.uniform(1 - 0.3 * s, 1 + 0.3 * s, (m.nlight, 1)), 0, 1)
    m.light_pos[:] = m.light_pos + rng.uniform(-0.3 * s, 0.3 * s, m.light_pos.shape)
    m.vis.headlight.ambient[:] = np.clip(m.vis.headlight.ambient * rng.uniform(1 - 0.3 * s, 1 + 0.3 * s), 0, 1)
    for name in ("table", "floor", "backdrop"):
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
        if g >= 0:
            m.geom_rgba[g, :3] = np.clip(m.geom_rgba[g, :3] + rng.uniform(-0.08 * s, 0.08 * s, 3), 0, 1)

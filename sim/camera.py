"""The fixed external camera as a :class:`skilladapt.protocols.Camera` (RGB, depth or RGB-D).

Rendering is MuJoCo's offscreen OpenGL (EGL; software Mesa on our CPU machines). Shadows are on
by default (``SceneConfig.shadows``; the key light casts them into a 512² shadow map,
:class:`skilladapt.sim.scene.LightingConfig`); their render cost is measured by
``python -m skilladapt.sim.bench``.

What :meth:`SimCamera.capture` returns is what a sensor reports, never the ideal render: RGB goes
through the colour-stream model (:mod:`skilladapt.sim.rgb_sensor`: shot and read noise,
auto-exposure and white-balance drift; off with ``SceneConfig(rgb_noise=None)`` or
``rgb_model=None``), depth through the time-of-flight model (:mod:`skilladapt.sim.depth_sensor`)
unless ``depth_model=None`` (ideal depth). Each camera draws its noise from its own seeded streams
(one for RGB, one for depth); :func:`stream_seed` derives a camera's seed from what it is for, so
that two collections, two trials, or a collection and a deployment never share noise.
``SceneConfig(independent_depth_noise=False)`` brings back, for an ablation, the clean rig's fault:
every camera draws its depth noise from one fixed stream, whatever its seed.

:func:`randomize_appearance` varies lights and the colours of the table, floor and backdrop
(seeded) between episodes; the robot and the grasped object keep their looks.
"""

from __future__ import annotations

import hashlib
import numbers
from collections.abc import Sequence
from typing import Literal, cast

import mujoco
import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import InvalidInputError
from skilladapt.protocols import Frame
from skilladapt.sim.depth_sensor import ToFDepthModel
from skilladapt.sim.rgb_sensor import RGBSensorModel
from skilladapt.sim.scene import SURFACE_CODE, SimWorld, apply_lighting

Modality = Literal["rgb", "depth", "rgbd"]
_DEFAULT_TOF = ToFDepthModel()
#: the spawn keys of a camera's two noise streams under its seed
_DEPTH_STREAM, _RGB_STREAM = 0, 1
#: the seed of the one depth stream every camera shares under ``SceneConfig(independent_depth_noise=False)``
_SHARED_DEPTH_ENTROPY = 0


def stream_seed(*purpose: object) -> int:
    """A 64-bit seed for one camera's noise, derived from what the camera is for.

    ``purpose`` names it, e.g. ``stream_seed("collect", "eef", scene.seed, collect.seed)``: equal
    purposes give equal seeds (reproducible runs), different purposes independent ones (a stable
    hash, the same in every process, unlike Python's ``hash``)."""
    if not purpose:
        raise InvalidInputError("stream_seed needs at least one part naming what the stream is for")

    def word(p: object) -> str:  # an int is an int, whether Python's or numpy's
        if isinstance(p, str):
            return p
        if isinstance(p, numbers.Integral) and not isinstance(p, bool):
            return str(int(p))
        return repr(p)

    text = "\x1f".join(word(p) for p in purpose)
    return int.from_bytes(hashlib.blake2b(text.encode(), digest_size=8).digest(), "little")


class SimCamera:
    """The scene's external camera. ``modality`` fixes what :meth:`capture` returns.

    ``resolution`` (H, W) defaults to ``world.config.camera.resolution``. ``depth_model`` is the
    sensor model for the depth stream (``None`` = ideal depth), ``rgb_model`` the colour stream's
    (default ``world.config.rgb_noise``; ``None``: the ideal render). ``seed`` (an int or a
    sequence of ints; :func:`stream_seed` makes one from a purpose) seeds both streams, independently
    of each other: ``rng`` draws the depth noise, ``rgb_rng`` the colour noise.
    """

    def __init__(
        self,
        world: SimWorld,
        modality: str = "rgb",  # a Modality, checked here (callers pass the command line's strings)
        *,
        resolution: tuple[int, int] | None = None,
        depth_model: ToFDepthModel | None = _DEFAULT_TOF,
        rgb_model: RGBSensorModel | Literal["scene"] | None = "scene",
        seed: int | Sequence[int] = 0,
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
        self.modality: Modality = cast(Modality, modality)
        self._res = (int(H), int(W))
        self.depth_model = depth_model
        if isinstance(rgb_model, str) and rgb_model != "scene":
            raise InvalidInputError(f"rgb_model must be an RGBSensorModel, None or 'scene'; got {rgb_model!r}")
        self.rgb_model: RGBSensorModel | None = world.config.rgb_noise if isinstance(rgb_model, str) else rgb_model
        entropy = int(seed) if isinstance(seed, (int, np.integer)) else [int(x) for x in seed]
        if min(np.atleast_1d(entropy), default=0) < 0:
            raise InvalidInputError(f"seed must be a non-negative int or a sequence of them; got {seed!r}")
        # SceneConfig.independent_depth_noise=False (an ablation): one fixed depth stream for every camera
        depth_entropy = entropy if world.config.independent_depth_noise else _SHARED_DEPTH_ENTROPY
        self.rng = np.random.default_rng(np.random.SeedSequence(depth_entropy, spawn_key=(_DEPTH_STREAM,)))
        self.rgb_rng = np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=(_RGB_STREAM,)))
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
        """The ideal (noiseless) colour render (videos, evaluation); :meth:`capture` adds the sensor."""
        r = self._renderer()
        r.disable_depth_rendering()
        r.disable_segmentation_rendering()
        return r.render()

    def render_rgb_sensor(self) -> NDArray[np.uint8]:
        """Colour as the sensor reports it: :attr:`rgb_model` applied to the render (a fresh draw per call)."""
        rgb = self.render_rgb()
        return rgb if self.rgb_model is None else self.rgb_model.apply(rgb, self.rgb_rng)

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
        rgb = self.render_rgb_sensor() if self.modality in ("rgb", "rgbd") else None
        depth = self.render_depth() if self.modality in ("depth", "rgbd") else None
        return Frame(
            rgb=rgb,
            depth=depth,
            timestamp=float(self.world.data.time),
            meta={"camera": self.world.config.camera.name, "modality": self.modality},
        )


def randomize_appearance(world: SimWorld, rng: np.random.Generator, strength: float = 1.0) -> None:
    """A random lighting and table/floor/backdrop colours (seeded); :meth:`SimWorld.reset_appearance`
    returns to the scene's own lighting and colours.

    The lighting goes through the mechanism a scene's lighting draw uses
    (:func:`skilladapt.sim.scene.apply_lighting`): a draw from the scene's
    :class:`~skilladapt.sim.scene.LightingConfig` ranges scaled by ``strength`` (in [0, 2]) about the
    nominal lighting. ``strength`` 1.0: the declared ranges (by default key intensity ×[0.75, 1.25],
    key direction up to 15°, 4000-6500 K, ambient ×[0.8, 1.2]), colours ±0.08 per channel."""
    world.reset_appearance()
    s = float(strength)
    apply_lighting(world, world.config.lighting.scaled(s).sample(rng))
    m = world.model
    for name in ("table", "floor", "backdrop"):
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
        if g >= 0:
            m.geom_rgba[g, :3] = np.clip(m.geom_rgba[g, :3] + rng.uniform(-0.08 * s, 0.08 * s, 3), 0, 1)

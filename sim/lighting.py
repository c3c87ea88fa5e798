"""The scene's lights (docs/design.md §4): a key spot light (the shadow caster), a fill light and the
headlight's ambient, at the nominal lighting or at a seeded draw within declared ranges
(:class:`LightingConfig`, :class:`LightDraw`); :func:`deployment_scene` gives a deployment trial a
draw different from its collection's; :func:`apply_lighting` changes a built world's lights at run
time; :func:`add_lights` puts them in a spec (called by :func:`skilladapt.sim.scene.build_world`).
Re-exported by :mod:`skilladapt.sim.scene`."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.types import F64

if TYPE_CHECKING:
    from skilladapt.sim.scene_config import SceneConfig
    from skilladapt.sim.world import SimWorld


#: salts of the lighting draws' random streams: a draw index or a trial seed never shares a stream
#: with any other seeded thing in the rig
_LIGHTING_STREAM = 0x4C49_4748
_DEPLOYMENT_STREAM = 0x4445_504C


@dataclass(frozen=True)
class LightDraw:
    """One concrete lighting of the scene (what a :class:`LightingConfig` resolves to).

    ``key_intensity``: factor on the key light's nominal diffuse and specular. ``key_tilt_deg`` /
    ``key_azimuth_deg``: the key lamp moved on a sphere about its aim point (the point of its beam
    at the reference EEF height), so its direction turns by ``key_tilt_deg`` (degrees) towards the
    azimuth ``key_azimuth_deg`` (degrees, about the nominal beam). ``colour_temperature_k``: the
    correlated colour temperature (kelvin) of every light, the headlight's ambient included.
    ``ambient``: factor on the headlight's ambient (the room's bounce light)."""

    key_intensity: float = 1.0
    key_tilt_deg: float = 0.0
    key_azimuth_deg: float = 0.0
    colour_temperature_k: float = 5250.0
    ambient: float = 1.0


def _check_range(name: str, r: tuple[float, float], lo: float, hi: float, unit: str) -> None:
    if len(r) != 2 or not (lo <= float(r[0]) <= float(r[1]) <= hi):
        raise InvalidInputError(
            f"LightingConfig.{name} must be (low, high) with {lo} <= low <= high <= {hi} {unit}; got {r}"
        )


@dataclass(frozen=True)
class LightingConfig:
    """The scene's lights and how they vary (on by default; each part has a switch for ablations).

    Set-up: a key spot light above the workspace on the camera's side (the only shadow caster by
    default), a weak fill light from behind the robot, and MuJoCo's headlight as the room's ambient
    light. ``shadow_map_size`` is MuJoCo's ``visual.quality.shadowsize`` (texels per side of the
    shadow map: the key's cone spans about ±1.45 m at the tool, so 512 texels are ~6 mm there,
    about three image pixels at 256², edges softened by the 2x2 shadow filtering; 256 is visibly
    blocky); ``shadow_lights`` 1 = the key casts shadows, 2 = key and fill. Shadows themselves are
    switched by :attr:`SceneConfig.shadows`. Why this set-up: with software rendering each caster
    adds a depth pass and a second colour pass of the whole scene (the robot's meshes dominate),
    so one caster costs ~2.5-3.5x a shadowless frame and two ~4-5x, and maps above 1024² add
    steeply on top; one caster at 512² is the cheapest set-up whose edges are not blocky (1024²
    cost another 15-50 % per frame in our runs, for edges a 256² image barely resolves: margin
    that self-supervised collection needs to stay near 15 samples/s on two cores); the fill's
    shadows would be faint anyway (it is 40 % of the key).
    Render cost per set-up: ``python -m skilladapt.sim.bench``.

    Variation: ``draw`` None is the nominal lighting (:class:`LightDraw` ()); an integer is a seeded
    draw, uniform in the declared ranges: ``key_intensity_range`` (factor), ``key_tilt_max_deg``
    (direction perturbation, uniform over the spherical cap), ``colour_temperature_range_k``
    (kelvin, mapped to RGB by :func:`colour_temperature_rgb` relative to ``white_point_k``: the
    colour the camera is white-balanced for and the nominal lighting's, by default the range's
    middle, so a draw is as likely warmer as cooler), ``ambient_range`` (factor). Collection runs
    under the scene's draw; :func:`deployment_scene` gives the scene a different draw for a trial
    unless ``change_at_deployment`` is False.
    """

    key_intensity_range: tuple[float, float] = (0.75, 1.25)
    key_tilt_max_deg: float = 15.0
    colour_temperature_range_k: tuple[float, float] = (4000.0, 6500.0)
    ambient_range: tuple[float, float] = (0.8, 1.2)
    white_point_k: float = 5250.0
    shadow_map_size: int = 512
    shadow_lights: int = 1
    draw: int | None = None
    change_at_deployment: bool = True

    def __post_init__(self) -> None:
        _check_range("key_intensity_range", self.key_intensity_range, 1e-3, 10.0, "(factor)")
        _check_range("ambient_range", self.ambient_range, 0.0, 10.0, "(factor)")
        _check_range("colour_temperature_range_k", self.colour_temperature_range_k, 1000.0, 40000.0, "K")
        if not 0.0 <= float(self.key_tilt_max_deg) < 90.0:
            raise InvalidInputError(
                f"LightingConfig.key_tilt_max_deg must be in [0, 90) degrees; got {self.key_tilt_max_deg}"
            )
        if not 1000.0 <= float(self.white_point_k) <= 40000.0:
            raise InvalidInputError(
                f"LightingConfig.white_point_k must be in [1000, 40000] K; got {self.white_point_k}"
            )
        if (
            isinstance(self.shadow_map_size, bool)
            or not isinstance(self.shadow_map_size, int)
            or not (16 <= self.shadow_map_size <= 16384)
        ):
            raise InvalidInputError(
                f"LightingConfig.shadow_map_size must be an int in [16, 16384] texels; got {self.shadow_map_size!r}"
            )
        if self.shadow_lights not in (1, 2):
            raise InvalidInputError(
                f"LightingConfig.shadow_lights must be 1 (key) or 2 (key and fill); got {self.shadow_lights!r}"
            )
        if self.draw is not None and (isinstance(self.draw, bool) or not isinstance(self.draw, int) or self.draw < 0):
            raise InvalidInputError(f"LightingConfig.draw must be None (nominal) or an int >= 0; got {self.draw!r}")

    def sample(self, rng: np.random.Generator) -> LightDraw:
        """A draw from the declared ranges (uniform; the tilt uniform over the spherical cap)."""
        cos_max = np.cos(np.radians(self.key_tilt_max_deg))
        return LightDraw(
            key_intensity=float(rng.uniform(*self.key_intensity_range)),
            key_tilt_deg=float(np.degrees(np.arccos(np.clip(rng.uniform(cos_max, 1.0), -1.0, 1.0)))),
            key_azimuth_deg=float(rng.uniform(0.0, 360.0)),
            colour_temperature_k=float(rng.uniform(*self.colour_temperature_range_k)),
            ambient=float(rng.uniform(*self.ambient_range)),
        )

    def resolve(self) -> LightDraw:
        """The lighting this config stands for: nominal (``draw`` None) or the seeded draw ``draw``."""
        if self.draw is None:
            return LightDraw(colour_temperature_k=float(self.white_point_k))
        return self.sample(np.random.default_rng([_LIGHTING_STREAM, int(self.draw)]))

    def scaled(self, strength: float) -> LightingConfig:
        """The same config with every range shrunk (``strength`` < 1) or widened towards / away from
        the nominal lighting: ``strength`` 0 is the nominal lighting only, 1 the declared ranges."""
        s = float(strength)
        if not 0.0 <= s <= 2.0:
            raise InvalidInputError(f"strength must be in [0, 2]; got {strength}")

        def about(r: tuple[float, float], c: float) -> tuple[float, float]:
            return (c + s * (float(r[0]) - c), c + s * (float(r[1]) - c))

        lo_k, hi_k = about(self.key_intensity_range, 1.0)
        lo_t, hi_t = about(self.colour_temperature_range_k, float(self.white_point_k))
        lo_a, hi_a = about(self.ambient_range, 1.0)
        return replace(
            self,
            key_intensity_range=(max(1e-3, lo_k), hi_k),
            key_tilt_max_deg=min(89.0, s * float(self.key_tilt_max_deg)),
            colour_temperature_range_k=(max(1000.0, lo_t), min(40000.0, hi_t)),
            ambient_range=(max(0.0, lo_a), hi_a),
        )


#: the nominal light set-up (W, metres; intensities at the white point): a key spot light above
#: the workspace on the camera's side, aimed at the tool, a weak fill light from behind the robot
_KEY_POS = (0.8, -0.6, 2.6)
_KEY_DIR = (-0.1, 0.3, -1.0)
_KEY_DIFFUSE, _KEY_SPECULAR = 0.6, 0.3
_FILL_POS = (-0.5, 0.8, 2.2)
_FILL_DIR = (0.5, -0.3, -1.0)
_FILL_DIFFUSE = 0.25
_HEADLIGHT_AMBIENT, _HEADLIGHT_DIFFUSE, _HEADLIGHT_SPECULAR = 0.35, 0.35, 0.1


def _blackbody_rgb(temperature_k: float) -> F64:
    """Tanner Helland's fit to the blackbody colour (sRGB 0-255) for 1000-40000 K."""
    t = float(temperature_k) / 100.0
    if t <= 66.0:
        r = 255.0
        g = 99.4708025861 * np.log(t) - 161.1195681661
    else:
        r = 329.698727446 * (t - 60.0) ** -0.1332047592
        g = 288.1221695283 * (t - 60.0) ** -0.0755148492
    if t >= 66.0:
        b = 255.0
    elif t <= 19.0:
        b = 0.0
    else:
        b = 138.5177312231 * np.log(t - 10.0) - 305.0447927307
    return np.clip(np.array([r, g, b], float), 1.0, 255.0)


def colour_temperature_rgb(temperature_k: float, white_point_k: float = 6500.0) -> F64:
    """RGB factors (largest channel 1) of a light of colour temperature ``temperature_k`` (kelvin) as a
    camera white-balanced for ``white_point_k`` (kelvin) sees it: the blackbody colour divided
    channel-wise by the white point's (Helland's fit, 1000-40000 K). 4000 K at a 6500 K white point:
    about (1.0, 0.81, 0.66), a warm lamp."""
    for name, v in (("temperature_k", temperature_k), ("white_point_k", white_point_k)):
        if not 1000.0 <= float(v) <= 40000.0:
            raise InvalidInputError(f"{name} must be in [1000, 40000] K; got {v}")
    rgb = _blackbody_rgb(temperature_k) / _blackbody_rgb(white_point_k)
    return np.asarray(rgb / rgb.max(), float)


def _light_values(draw: LightDraw, white_point_k: float, z_ref: float) -> dict[str, F64]:
    """The values of the lights (key_pos/dir/diffuse/specular, fill_diffuse, headlight_*) for ``draw``."""
    c = colour_temperature_rgb(draw.colour_temperature_k, white_point_k)
    pos = np.asarray(_KEY_POS, float)
    d = np.asarray(_KEY_DIR, float) / np.linalg.norm(_KEY_DIR)
    aim = pos + d * (pos[2] - z_ref) / -d[2]  # where the nominal beam crosses the reference height
    e1 = np.cross(d, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    az = np.radians(draw.key_azimuth_deg)
    R = se3.so3_exp((np.cos(az) * e1 + np.sin(az) * e2) * np.radians(draw.key_tilt_deg))
    k = float(draw.key_intensity)
    return {
        "key_pos": aim + R @ (pos - aim),
        "key_dir": R @ d,
        "key_diffuse": _KEY_DIFFUSE * k * c,
        "key_specular": _KEY_SPECULAR * k * c,
        "fill_diffuse": _FILL_DIFFUSE * c,
        "headlight_ambient": _HEADLIGHT_AMBIENT * float(draw.ambient) * c,
        "headlight_diffuse": _HEADLIGHT_DIFFUSE * c,
        "headlight_specular": _HEADLIGHT_SPECULAR * c,
    }


def light_values(config: SceneConfig, draw: LightDraw | None = None) -> dict[str, F64]:
    """What the scene's lights are set to for ``draw`` (default: the scene's own,
    ``config.lighting.resolve()``): key light position / direction (W) and colours, fill colour,
    headlight colours (linear RGB factors)."""
    lighting = config.lighting
    draw = lighting.resolve() if draw is None else draw
    return _light_values(draw, lighting.white_point_k, float(config.T_world_ref[2, 3]))


def apply_lighting(world: SimWorld, draw: LightDraw) -> None:
    """Set ``world``'s lights to ``draw`` at run time (the values :func:`build_world` gives a scene whose
    lighting resolves to ``draw``); :meth:`SimWorld.reset_appearance` returns to the scene's own."""
    m = world.model
    v = light_values(world.config, draw)
    key = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_LIGHT, "key"))
    fill = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_LIGHT, "fill"))
    if key < 0 or fill < 0:
        raise InvalidInputError(
            "this world has no 'key' and 'fill' lights (not built by skilladapt.sim.scene.build_world)"
        )
    m.light_pos[key] = v["key_pos"]
    m.light_dir[key] = v["key_dir"]
    m.light_diffuse[key] = v["key_diffuse"]
    m.light_specular[key] = v["key_specular"]
    m.light_diffuse[fill] = v["fill_diffuse"]
    m.vis.headlight.ambient[:] = v["headlight_ambient"]
    m.vis.headlight.diffuse[:] = v["headlight_diffuse"]
    m.vis.headlight.specular[:] = v["headlight_specular"]
    mujoco.mj_camlight(m, world.data)  # the renderer reads the lights' world poses from the data


def deployment_scene(scene: SceneConfig, trial_seed: int) -> SceneConfig:
    """The scene a deployment trial runs in: ``scene`` with a lighting draw derived from
    ``trial_seed`` (an int >= 0) and different from the collection's (``scene.lighting.draw``), the
    rest unchanged; ``scene`` itself when ``scene.lighting.change_at_deployment`` is False."""
    if isinstance(trial_seed, bool) or not isinstance(trial_seed, (int, np.integer)) or int(trial_seed) < 0:
        raise InvalidInputError(f"trial_seed must be an int >= 0; got {trial_seed!r}")
    lighting = scene.lighting
    if not lighting.change_at_deployment:
        return scene
    draw = int(np.random.SeedSequence([_DEPLOYMENT_STREAM, int(trial_seed)]).generate_state(1)[0])
    if draw == lighting.draw:
        draw = (draw + 1) % 2**32
    return replace(scene, lighting=replace(lighting, draw=draw))


def add_lights(spec: mujoco.MjSpec, config: SceneConfig) -> None:
    """The key and fill lights and the headlight at the scene's lighting draw; shadows per
    ``config.shadows`` and ``config.lighting`` (map size, which lights cast them)."""
    v = light_values(config)
    lighting = config.lighting
    spec.visual.headlight.ambient = v["headlight_ambient"].tolist()
    spec.visual.headlight.diffuse = v["headlight_diffuse"].tolist()
    spec.visual.headlight.specular = v["headlight_specular"].tolist()
    spec.visual.quality.shadowsize = int(lighting.shadow_map_size)
    spec.worldbody.add_light(
        name="key",
        pos=v["key_pos"].tolist(),
        dir=v["key_dir"].tolist(),
        diffuse=v["key_diffuse"].tolist(),
        specular=v["key_specular"].tolist(),
        castshadow=bool(config.shadows),
    )
    spec.worldbody.add_light(
        name="fill",
        pos=list(_FILL_POS),
        dir=list(_FILL_DIR),
        diffuse=v["fill_diffuse"].tolist(),
        specular=[0.0, 0.0, 0.0],
        castshadow=bool(config.shadows) and lighting.shadow_lights == 2,
    )

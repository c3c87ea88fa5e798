"""The paper's grasped objects as MuJoCo primitives: peg, hammer, screwdriver, bread, spoon, wrench, wine glass.

Every object is described in its own frame O (docs/CONTRACTS.md): the origin is the nominal grasp point
on the handle, x runs along the handle towards the functional end (peg tip, hammer head, screwdriver
tip, bread's far end, spoon bowl, wrench head, the glass's bowl), and the fingers close along O's y at
the canonical grasp (``T_eef_obj = I``). Sizes are those of the real (plastic/metal/glass) objects.

:meth:`ObjectModel.add_to_body` adds the object's geoms, all named ``<object>_<part>``, to a body
whose frame is O (the sim core makes that body a rigid child of the grip site). Collision geometry is
made of convex primitives only (boxes, cylinders, capsules, ellipsoids). Masses come from per-part
densities (MuJoCo infers the body's inertia from the geoms). Every geom that should be seen is in
geom group 1 (robosuite's visual group), whether it collides or not; purely decorative parts do not
collide and carry no mass. Parts are coloured so that RGB alone tells the object's orientation (a
stripe on one face, a differently coloured end, a bright hammer face, ...).

``surface`` tells the depth-sensor model how the object looks to a time-of-flight camera:
``"matte"``, ``"specular"`` (metal spoon: missing/wrong depth) or ``"transparent"`` (wine glass).

Appearance. Parts carry a :class:`~skilladapt.sim.textures.Finish` (wood grain and a printed brand on
the hammer's handle, scuffs and scratches on metal, crumb on the bread, a faint print on the glass,
...): :meth:`ObjectModel.add_assets` puts one material per part into the spec, textured (the
default) or plain (``textured=False``, the flat colours, for ablations; the scene's switch is
``SceneConfig.object_textures``). A textured part's mean colour is its plain colour (the texture is
generated around it), so colour cues stay those of the plain object.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal

import mujoco
import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import InvalidInputError, UnknownObjectError
from skilladapt.sim.textures import Finish, add_rgb_texture, part_texture
from skilladapt.types import F64

Surface = Literal["matte", "specular", "transparent"]

_GEOM_TYPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
}

#: Contact parameters of every object (and fixture) geom: stiffer than MuJoCo's default (0.02 s) so that
#: millimetre fits (screw slot, 2 mm peg hole) do not leak through soft contacts. 0.004 s is the
#: stiffest time constant MuJoCo accepts at its default 2 ms time step.
CONTACT_SOLREF = (0.004, 1.0)
CONTACT_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)
#: Geom group of everything visible (robosuite's visual group).
VISUAL_GROUP = 1

#: Surface kind -> the scene's standard material (skilladapt.sim.scene adds ``sa_matte``, ``sa_metal``,
#: ``sa_glass`` to every spec); geom rgba sets the colour.
SURFACE_MATERIAL: dict[str, str] = {"matte": "sa_matte", "specular": "sa_metal", "transparent": "sa_glass"}
#: (rgba, specular, shininess, reflectance) of those materials, for specs built without the scene
_MATERIAL_LOOK: dict[str, tuple[tuple[float, float, float, float], float, float, float]] = {
    "sa_matte": ((0.8, 0.55, 0.3, 1.0), 0.1, 0.1, 0.0),
    "sa_metal": ((0.75, 0.75, 0.78, 1.0), 1.0, 0.9, 0.3),
    "sa_glass": ((0.75, 0.85, 0.9, 0.35), 0.9, 0.95, 0.0),
}


def add_standard_materials(spec: mujoco.MjSpec) -> None:
    """Add ``sa_matte``, ``sa_metal``, ``sa_glass`` to ``spec`` where missing (the scene has them)."""
    for name, (rgba, specular, shininess, reflectance) in _MATERIAL_LOOK.items():
        if spec.material(name) is None:
            spec.add_material(
                name=name, rgba=list(rgba), specular=specular, shininess=shininess, reflectance=reflectance
            )


@functools.lru_cache(maxsize=128)
def _part_texture(object_name: str, part: Part) -> NDArray[np.uint8]:
    """The generated texture of ``part`` (cached: the same part always gets the same image)."""
    if part.finish is None:
        raise InvalidInputError(f"{object_name}_{part.name} has no finish to texture")
    img = part_texture(part.finish, part.type, part.size, part.rgba[:3], key=f"{object_name}_{part.name}")
    img.setflags(write=False)
    return img


# quaternions (w, x, y, z) turning a primitive's local z axis onto O's x / y axis
Z_TO_X = (np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0)
Z_TO_Y = (np.sqrt(0.5), -np.sqrt(0.5), 0.0, 0.0)
IDENTITY_QUAT = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Part:
    """One geom of an object, in frame O. ``size`` are MuJoCo half-sizes; ``quat`` is (w, x, y, z)."""

    name: str
    type: str
    size: tuple[float, ...]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = IDENTITY_QUAT
    rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.6, 1.0)
    density: float = 1000.0  # kg/m^3 (ignored for decorative parts)
    collide: bool = True
    friction: float = 0.6
    #: the surface texture (None: plain colour even when textures are on)
    finish: Finish | None = None

    def __post_init__(self) -> None:
        if self.type not in _GEOM_TYPES:
            raise InvalidInputError(f"part {self.name!r}: geom type {self.type!r} not in {sorted(_GEOM_TYPES)}")


def _freeze_points(points: dict[str, object]) -> MappingProxyType[str, F64]:
    out = {}
    for k, v in points.items():
        a = np.array(v, dtype=np.float64).reshape(3)
        a.setflags(write=False)
        out[k] = a
    return MappingProxyType(out)


@dataclass(frozen=True, eq=False)
class ObjectModel:
    """A graspable object: geometry, look, grasp constraints and named functional points (frame O).

    Attributes:
        name: registry key and prefix of every geom name (``<name>_<part>``).
        parts: the geoms.
        surface: ``"matte" | "specular" | "transparent"`` (what a depth camera makes of it).
        grasp_half_width_m: half the object's thickness across the fingers (along O's y) at the grasp point.
        grasp_slide_range_m: the grasp may slide ± this much along O's x (the handle) and still hold it.
        symmetry_axis: unit vector in O of a continuous rotational symmetry, or None.
        points: named functional points in O, e.g. ``tip``, ``head_face``; read-only arrays.
        description: one line for humans.
    """

    name: str
    parts: tuple[Part, ...]
    surface: Surface
    grasp_half_width_m: float
    grasp_slide_range_m: float
    symmetry_axis: F64 | None
    points: MappingProxyType[str, F64] = field(default_factory=lambda: MappingProxyType({}))
    description: str = ""

    def __post_init__(self) -> None:
        if self.surface not in SURFACE_MATERIAL:
            raise InvalidInputError(f"{self.name}: surface {self.surface!r} not in {sorted(SURFACE_MATERIAL)}")
        if not isinstance(self.points, MappingProxyType):
            object.__setattr__(self, "points", _freeze_points(dict(self.points)))
        if self.symmetry_axis is not None:
            ax = np.asarray(self.symmetry_axis, dtype=np.float64).reshape(3)
            ax = ax / np.linalg.norm(ax)
            ax.setflags(write=False)
            object.__setattr__(self, "symmetry_axis", ax)
        names = [p.name for p in self.parts]
        if len(set(names)) != len(names):
            raise InvalidInputError(f"{self.name}: duplicate part names {names}")

    # ----------------------------------------------------------------------------------------
    @property
    def geom_names(self) -> tuple[str, ...]:
        """Names of every geom :meth:`add_to_body` creates."""
        return tuple(f"{self.name}_{p.name}" for p in self.parts)

    @property
    def collision_geom_names(self) -> tuple[str, ...]:
        return tuple(f"{self.name}_{p.name}" for p in self.parts if p.collide)

    @property
    def material_name(self) -> str:
        return SURFACE_MATERIAL[self.surface]

    def point(self, name: str) -> F64:
        """A functional point in O; raises :class:`UnknownObjectError` listing the known ones."""
        try:
            return self.points[name]
        except KeyError:
            raise UnknownObjectError(
                f"object {self.name!r} has no point {name!r}; known points: {sorted(self.points)}"
            ) from None

    def part_material_name(self, part: Part) -> str:
        """Name of the material :meth:`add_assets` makes for ``part``: ``<object>_<part>_mat``."""
        return f"{self.name}_{part.name}_mat"

    def add_assets(self, spec: mujoco.MjSpec, *, textured: bool = True) -> None:
        """Add the object's materials (one per part) and textures to ``spec``; call before :meth:`add_to_body`.

        Each part's material has the optical properties of the object's surface material (specular,
        shininess, reflectance of ``sa_matte`` / ``sa_metal`` / ``sa_glass``). With ``textured`` a part
        with a ``finish`` gets its generated texture (a white material, the colour in the texture; its
        mean colour is the part's ``rgba``); otherwise the material's colour is the part's ``rgba``.
        Materials already in ``spec`` are left alone (so a second call is harmless)."""
        add_standard_materials(spec)
        _, specular, shininess, reflectance = _MATERIAL_LOOK[self.material_name]
        for p in self.parts:
            mat_name = self.part_material_name(p)
            if spec.material(mat_name) is not None:
                continue
            kw: dict[str, object] = {}
            rgba = list(p.rgba)
            if textured and p.finish is not None:
                tex = add_rgb_texture(spec, f"{self.name}_{p.name}_tex", _part_texture(self.name, p))
                kw = {"textures": ["", tex], "texuniform": False, "texrepeat": [1.0, 1.0]}
                rgba = [1.0, 1.0, 1.0, p.rgba[3]]
            spec.add_material(
                name=mat_name, rgba=rgba, specular=specular, shininess=shininess, reflectance=reflectance, **kw
            )

    def add_to_body(self, body: mujoco.MjsBody, spec: mujoco.MjSpec | None = None, *, textured: bool = True) -> None:
        """Add the object's geoms to ``body``, whose frame is O.

        Each geom uses its part's material (:meth:`part_material_name`), which carries its colour
        (and texture): :func:`skilladapt.sim.scene.build_world` calls :meth:`add_assets` first; pass
        ``spec`` (and ``textured``) to have them added when building a spec of your own.
        """
        if spec is not None:
            self.add_assets(spec, textured=textured)
        for p in self.parts:
            g = body.add_geom()
            g.name = f"{self.name}_{p.name}"
            g.type = _GEOM_TYPES[p.type]
            size = list(p.size) + [0.0] * (3 - len(p.size))
            g.size = size
            g.pos = list(p.pos)
            g.quat = list(p.quat)
            # geom rgba stays MuJoCo's default, so the material's colour (and texture) shows
            g.group = VISUAL_GROUP
            g.material = self.part_material_name(p)
            if p.collide:
                g.contype = 1
                g.conaffinity = 1
                g.density = p.density
                g.friction = [p.friction, 0.005, 0.0001]
                g.solref = list(CONTACT_SOLREF)
                g.solimp = list(CONTACT_SOLIMP)
            else:
                g.contype = 0
                g.conaffinity = 0
                g.density = 0.0
                g.mass = 0.0

    def standalone_spec(self, free: bool = True) -> mujoco.MjSpec:
        """A spec holding only this object in a body named ``<name>`` (with a free joint by default)."""
        spec = mujoco.MjSpec()
        spec.modelname = self.name
        body = spec.worldbody.add_body(name=self.name, pos=[0.0, 0.0, 0.5])
        if free:
            body.add_freejoint()
        self.add_to_body(body, spec)
        return spec

    def mass_kg(self) -> float:
        """Total mass (compiles a standalone model)."""
        m = self.standalone_spec().compile()
        return float(m.body_mass[1])


# --------------------------------------------------------------------------------------------
# the objects
# --------------------------------------------------------------------------------------------

PLASTIC = 1100.0
WOOD = 650.0
STEEL = 7800.0


def _peg() -> ObjectModel:
    # 30 mm square plastic peg, 120 mm long; grasped 30 mm from its top end; the tip is 90 mm away.
    h = 0.015
    orange = (0.95, 0.5, 0.1, 1.0)
    return ObjectModel(
        name="peg",
        parts=(
            Part(
                "body",
                "box",
                (0.06, h, h),
                pos=(0.03, 0.0, 0.0),
                rgba=orange,
                density=900.0,
                finish=Finish("plastic", label="PEG 30"),
            ),
            # black stripe on the +z face, red tip band, white top cap: orientation from RGB
            Part(
                "stripe", "box", (0.055, 0.004, 0.0006), pos=(0.03, 0.0, h), rgba=(0.05, 0.05, 0.05, 1.0), collide=False
            ),
            Part(
                "tip_band",
                "box",
                (0.007, h + 0.0004, h + 0.0004),
                pos=(0.082, 0.0, 0.0),
                rgba=(0.8, 0.1, 0.1, 1.0),
                collide=False,
                finish=Finish("plastic"),
            ),
            Part(
                "top_cap",
                "box",
                (0.003, h + 0.0004, h + 0.0004),
                pos=(-0.028, 0.0, 0.0),
                rgba=(0.95, 0.95, 0.95, 1.0),
                collide=False,
            ),
        ),
        surface="matte",
        grasp_half_width_m=h,
        grasp_slide_range_m=0.025,
        symmetry_axis=None,
        points=_freeze_points({"tip": (0.09, 0.0, 0.0), "top": (-0.03, 0.0, 0.0)}),
        description="30 mm square plastic peg, 120 mm long (peg-in-hole)",
    )


PEG_HALF_WIDTH_M = 0.015


def _hammer() -> ObjectModel:
    # wooden handle 280 mm x 28 x 22 mm; plastic head: a cylinder across the handle (axis O z), the
    # striking face pointing along +z, a peen block on the -z side.
    head_x = 0.165
    return ObjectModel(
        name="hammer",
        parts=(
            Part(
                "handle",
                "box",
                (0.14, 0.014, 0.011),
                pos=(0.01, 0.0, 0.0),
                rgba=(0.72, 0.52, 0.3, 1.0),
                density=WOOD,
                finish=Finish("wood", label="FORGE 16oz"),
            ),
            Part(
                "grip",
                "box",
                (0.04, 0.0143, 0.0113),
                pos=(-0.09, 0.0, 0.0),
                rgba=(0.55, 0.08, 0.08, 1.0),
                collide=False,
                finish=Finish("rubber", label="GRIP"),
            ),
            Part(
                "head",
                "cylinder",
                (0.016, 0.042),
                pos=(head_x, 0.0, 0.0),
                rgba=(0.25, 0.25, 0.28, 1.0),
                density=3000.0,
                finish=Finish("metal", label="DROP FORGED"),
            ),
            Part(
                "face",
                "cylinder",
                (0.0163, 0.003),
                pos=(head_x, 0.0, 0.042),
                rgba=(0.95, 0.8, 0.15, 1.0),
                density=3000.0,
                finish=Finish("metal"),
            ),
            Part(
                "peen",
                "box",
                (0.009, 0.012, 0.012),
                pos=(head_x, 0.0, -0.052),
                rgba=(0.25, 0.25, 0.28, 1.0),
                density=3000.0,
                finish=Finish("metal"),
            ),
        ),
        surface="matte",
        grasp_half_width_m=0.014,
        grasp_slide_range_m=0.08,
        symmetry_axis=None,
        points=_freeze_points(
            {"head_face": (head_x, 0.0, 0.045), "head": (head_x, 0.0, 0.0), "handle_end": (-0.13, 0.0, 0.0)}
        ),
        description="hammer: 280 mm wooden handle, plastic head with a yellow striking face (+z)",
    )


def _screwdriver() -> ObjectModel:
    # flat-head screwdriver: handle r 14 mm x 100 mm, shaft r 3 mm to x = 0.17, blade 6 mm wide
    # (along O z) x 0.8 mm thick (along O y) x 8 mm long; tip at x = 0.178.
    return ObjectModel(
        name="screwdriver",
        parts=(
            Part(
                "handle",
                "cylinder",
                (0.014, 0.05),
                pos=(0.0, 0.0, 0.0),
                quat=Z_TO_X,
                rgba=(0.85, 0.12, 0.1, 1.0),
                density=PLASTIC,
                finish=Finish("plastic", label="SL 6x150"),
            ),
            Part(
                "stripe",
                "box",
                (0.045, 0.003, 0.0015),
                pos=(0.0, 0.0, 0.0128),
                rgba=(0.98, 0.85, 0.1, 1.0),
                collide=False,
            ),
            Part(
                "ferrule",
                "cylinder",
                (0.007, 0.005),
                pos=(0.055, 0.0, 0.0),
                quat=Z_TO_X,
                rgba=(0.1, 0.1, 0.1, 1.0),
                density=PLASTIC,
            ),
            Part(
                "shaft",
                "cylinder",
                (0.003, 0.055),
                pos=(0.115, 0.0, 0.0),
                quat=Z_TO_X,
                rgba=(0.78, 0.78, 0.8, 1.0),
                density=STEEL,
                finish=Finish("metal"),
            ),
            Part(
                "blade", "box", (0.004, 0.0004, 0.003), pos=(0.174, 0.0, 0.0), rgba=(0.7, 0.7, 0.72, 1.0), density=STEEL
            ),
        ),
        surface="matte",
        grasp_half_width_m=0.014,
        grasp_slide_range_m=0.04,
        symmetry_axis=None,
        points=_freeze_points({"tip": (0.178, 0.0, 0.0), "handle_end": (-0.05, 0.0, 0.0)}),
        description="flat-head screwdriver, red handle with a yellow stripe on +z, 0.8 mm blade",
    )


SCREWDRIVER_BLADE = {"half_width": 0.003, "half_thickness": 0.0004, "half_length": 0.004}


def _bread() -> ObjectModel:
    # a slice of (plastic) bread 110 mm (O x) x 100 mm (O z) x 16 mm (O y), grasped near a corner: 25 mm
    # from its top crust (x = -0.025) and 20 mm from its side (z = -0.02), so that the canonical grasp
    # leaves the palm free. The far end's centre is at (0.085, 0, 0.03).
    crust = (0.55, 0.32, 0.12, 1.0)
    zc = 0.03
    return ObjectModel(
        name="bread",
        parts=(
            Part(
                "slice",
                "box",
                (0.055, 0.008, 0.05),
                pos=(0.03, 0.0, zc),
                rgba=(0.96, 0.87, 0.66, 1.0),
                density=250.0,
                finish=Finish("bread"),
            ),
            Part(
                "top_crust",
                "box",
                (0.006, 0.0085, 0.0505),
                pos=(-0.019, 0.0, zc),
                rgba=(0.4, 0.22, 0.08, 1.0),
                collide=False,
                finish=Finish("crust"),
            ),
            Part(
                "bottom_crust",
                "box",
                (0.003, 0.0085, 0.0505),
                pos=(0.082, 0.0, zc),
                rgba=crust,
                collide=False,
                finish=Finish("crust", seed=1),
            ),
            Part(
                "side_crust_pos",
                "box",
                (0.055, 0.0085, 0.003),
                pos=(0.03, 0.0, zc + 0.047),
                rgba=crust,
                collide=False,
                finish=Finish("crust", seed=2),
            ),
            Part(
                "side_crust_neg",
                "box",
                (0.055, 0.0085, 0.003),
                pos=(0.03, 0.0, zc - 0.047),
                rgba=(0.7, 0.45, 0.2, 1.0),
                collide=False,
                finish=Finish("crust", seed=3),
            ),
        ),
        surface="matte",
        grasp_half_width_m=0.008,
        grasp_slide_range_m=0.015,
        symmetry_axis=None,
        points=_freeze_points(
            {
                "far_end": (0.085, 0.0, zc),
                "far_corner_pos": (0.085, 0.0, zc + 0.05),
                "far_corner_neg": (0.085, 0.0, zc - 0.05),
                "near_end": (-0.025, 0.0, zc),
            }
        ),
        description="slice of plastic bread 110 x 100 x 16 mm held near a corner, dark top crust at the grasp end",
    )


def _spoon() -> ObjectModel:
    # stainless spoon lying in O's x-y plane: handle 130 x 16 x 4 mm, neck, ellipsoidal bowl at x = 0.1.
    steel = (0.8, 0.82, 0.85, 1.0)
    return ObjectModel(
        name="spoon",
        parts=(
            Part(
                "handle",
                "box",
                (0.065, 0.008, 0.002),
                pos=(-0.005, 0.0, 0.0),
                rgba=steel,
                density=STEEL,
                finish=Finish("metal", label="18/10 INOX"),
            ),
            Part("neck", "box", (0.009, 0.004, 0.002), pos=(0.068, 0.0, -0.001), rgba=steel, density=STEEL),
            Part(
                "bowl",
                "ellipsoid",
                (0.028, 0.019, 0.007),
                pos=(0.1, 0.0, -0.004),
                rgba=steel,
                density=2500.0,
                finish=Finish("metal", seed=1),
            ),
            Part(
                "mark",
                "box",
                (0.006, 0.004, 0.0003),
                pos=(-0.058, 0.0, 0.002),
                rgba=(0.15, 0.15, 0.2, 1.0),
                collide=False,
            ),
        ),
        surface="specular",
        grasp_half_width_m=0.008,
        grasp_slide_range_m=0.04,
        symmetry_axis=None,
        points=_freeze_points(
            {"bowl": (0.1, 0.0, -0.004), "bowl_tip": (0.128, 0.0, -0.004), "handle_end": (-0.07, 0.0, 0.0)}
        ),
        description="metal spoon, 200 mm, bowl at +x (specular: poor depth)",
    )


#: Horizontal half-extent of the spoon's bowl across the handle (O y).
SPOON_BOWL_HALF_WIDTH_M = 0.019


def _wrench() -> ObjectModel:
    # open-end plastic wrench lying in O's x-y plane (6 mm thick along O z); the jaws open towards +x
    # with a 27 mm gap for a 24 mm nut (1.5 mm per side).
    gap = 0.027
    jaw_w = 0.01
    root_x = 0.103
    return ObjectModel(
        name="wrench",
        parts=(
            Part(
                "handle",
                "box",
                (0.0875, 0.01, 0.003),
                pos=(-0.0025, 0.0, 0.0),
                rgba=(0.12, 0.3, 0.75, 1.0),
                density=PLASTIC,
                finish=Finish("plastic", label="CR-V  24"),
            ),
            Part(
                "label",
                "box",
                (0.03, 0.006, 0.0004),
                pos=(-0.05, 0.0, 0.003),
                rgba=(0.95, 0.95, 0.95, 1.0),
                collide=False,
                finish=Finish("plastic", label="24 mm"),
            ),
            Part(
                "head",
                "box",
                (0.009, 0.026, 0.003),
                pos=(root_x - 0.009, 0.0, 0.0),
                rgba=(0.5, 0.52, 0.55, 1.0),
                density=PLASTIC,
                finish=Finish("metal", label="24"),
            ),
            Part(
                "jaw_pos",
                "box",
                (0.017, jaw_w / 2, 0.003),
                pos=(root_x + 0.017, gap / 2 + jaw_w / 2, 0.0),
                rgba=(0.5, 0.52, 0.55, 1.0),
                density=PLASTIC,
                finish=Finish("metal", seed=1),
            ),
            Part(
                "jaw_neg",
                "box",
                (0.017, jaw_w / 2, 0.003),
                pos=(root_x + 0.017, -gap / 2 - jaw_w / 2, 0.0),
                rgba=(0.35, 0.37, 0.4, 1.0),
                density=PLASTIC,
                finish=Finish("metal", seed=2),
            ),
        ),
        surface="matte",
        grasp_half_width_m=0.01,
        grasp_slide_range_m=0.06,
        symmetry_axis=None,
        points=_freeze_points(
            {"jaw_centre": (root_x + 0.016, 0.0, 0.0), "jaw_root": (root_x, 0.0, 0.0), "jaw_tips": (0.137, 0, 0)}
        ),
        description="open-end plastic wrench, 27 mm jaw gap, blue handle with a white label on +z",
    )


WRENCH_JAW_GAP_M = 0.027


def _glass() -> ObjectModel:
    # wine glass: stem r 8 mm (grasped mid-stem), foot r 36 mm at x = -0.05, bowl an ellipsoid up to x = 0.15.
    clear = (0.8, 0.9, 1.0, 0.35)
    return ObjectModel(
        name="glass",
        parts=(
            Part("stem", "cylinder", (0.008, 0.045), quat=Z_TO_X, rgba=clear, density=2500.0),
            Part(
                "foot",
                "cylinder",
                (0.036, 0.0025),
                pos=(-0.0475, 0.0, 0.0),
                quat=Z_TO_X,
                rgba=clear,
                density=2500.0,
                finish=Finish("glass"),
            ),
            Part(
                "bowl",
                "ellipsoid",
                (0.055, 0.04, 0.04),
                pos=(0.095, 0.0, 0.0),
                rgba=clear,
                density=250.0,
                finish=Finish("glass", label="CRISTAL", label_mm=7.0),
            ),
            Part(
                "rim",
                "cylinder",
                (0.0302, 0.0015),
                pos=(0.145, 0.0, 0.0),
                quat=Z_TO_X,
                rgba=(0.9, 0.95, 1.0, 0.6),
                collide=False,
            ),
        ),
        surface="transparent",
        grasp_half_width_m=0.008,
        grasp_slide_range_m=0.025,
        symmetry_axis=np.array((1.0, 0.0, 0.0)),
        points=_freeze_points({"foot": (-0.05, 0.0, 0.0), "rim": (0.15, 0.0, 0.0), "bowl": (0.095, 0.0, 0.0)}),
        description="semi-transparent wine glass, 200 mm, symmetric about its stem (O x)",
    )


GLASS_FOOT_RADIUS_M = 0.036

OBJECTS: MappingProxyType[str, ObjectModel] = MappingProxyType(
    {o.name: o for o in (_peg(), _hammer(), _screwdriver(), _bread(), _spoon(), _wrench(), _glass())}
)


#: objects registered at run time (a user's tools: :func:`register_object`, tool files)
_REGISTERED: dict[str, ObjectModel] = {}


def register_object(obj: ObjectModel, *, replace: bool = False) -> None:
    """Make ``obj`` known to :func:`get_object` (and so to every command that takes an object name).

    The built-in objects cannot be shadowed; registering another object under a registered name
    needs ``replace=True``."""
    if not isinstance(obj, ObjectModel):
        raise InvalidInputError(f"register_object takes a skilladapt.sim.objects.ObjectModel; got {type(obj).__name__}")
    if obj.name in OBJECTS:
        raise InvalidInputError(f"{obj.name!r} is a built-in object; give your tool another name")
    if obj.name in _REGISTERED and _REGISTERED[obj.name] is not obj and not replace:
        raise InvalidInputError(f"an object called {obj.name!r} is registered already (pass replace=True)")
    _REGISTERED[obj.name] = obj


#: entry-point group through which an installed package provides tools: each entry point names a
#: callable returning an ObjectModel or an iterable of them (loaded at the first unknown name)
ENTRY_POINT_GROUP = "skilladapt.objects"
_ENTRY_POINTS_LOADED = False


def _load_entry_points() -> None:
    """Register the tools of every installed package's ``skilladapt.objects`` entry points (once)."""
    global _ENTRY_POINTS_LOADED
    if _ENTRY_POINTS_LOADED:
        return
    _ENTRY_POINTS_LOADED = True
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        try:
            provided = ep.load()()
        except Exception as exc:  # a broken plug-in must say which one it is
            where = f"the {ENTRY_POINT_GROUP} entry point {ep.name!r} ({ep.value})"
            raise InvalidInputError(f"{where} failed: {exc}") from exc
        for obj in [provided] if isinstance(provided, ObjectModel) else list(provided):
            register_object(obj, replace=True)


def get_object(name: str) -> ObjectModel:
    """The object called ``name`` (built in, registered, or from an installed package's
    ``skilladapt.objects`` entry point); :class:`UnknownObjectError` lists the known names."""
    if isinstance(name, str) and name not in OBJECTS and name not in _REGISTERED:
        _load_entry_points()
    try:
        return OBJECTS[name] if name in OBJECTS else _REGISTERED[name]
    except (KeyError, TypeError):
        known = ", ".join(sorted([*OBJECTS, *_REGISTERED]))
        raise UnknownObjectError(f"unknown object {name!r}; known objects: {known}") from None


__all__ = [
    "CONTACT_SOLIMP",
    "CONTACT_SOLREF",
    "OBJECTS",
    "ObjectModel",
    "Part",
    "add_standard_materials",
    "get_object",
    "register_object",
]

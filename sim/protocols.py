"""The hooks the object and task code implements for the scene (docs/design.md §4): :class:`ObjectModel`
(a graspable tool: its geoms on the object body) and :class:`Task` (fixtures on the table), and the
surface kinds a depth camera tells apart. Re-exported by :mod:`skilladapt.sim.scene`."""

from __future__ import annotations

from typing import Any, Literal, Protocol, runtime_checkable

import mujoco
import numpy as np
from numpy.typing import NDArray

Surface = Literal["matte", "specular", "transparent"]
SURFACES: tuple[str, ...] = ("matte", "specular", "transparent")
#: per-geom surface codes in :attr:`SimWorld.geom_surface` (-1 = not part of the grasped object)
SURFACE_CODE = {"matte": 0, "specular": 1, "transparent": 2}


@runtime_checkable
class ObjectModel(Protocol):
    """A graspable object (a tool). Geometry in the object frame O: origin at the nominal handle
    grasp point (the centre of the handle's cross-section), x along the handle towards the
    functional end.

    ``surface``: how the object looks to a depth camera ("matte", "specular" = metal,
    "transparent" = glass); an optional attribute ``geom_surfaces: Mapping[str, Surface]``
    overrides it per geom name. ``grasp_half_width_m``: half the handle's thickness across the
    fingers at the nominal grasp. ``grasp_slide_range_m``: how far (±, metres, along O x) the
    fingers may slide along the handle. ``symmetry_axis``: None or a unit vector in O about
    which the object is rotationally symmetric. An optional attribute ``round_handle: bool``
    says the handle may be grasped at any roll about O x (default: ``symmetry_axis`` is ±O x).
    """

    # read-only members (properties), so a frozen dataclass implements them; isinstance checks the same names

    @property
    def name(self) -> str: ...

    @property
    def surface(self) -> Surface: ...

    @property
    def grasp_half_width_m(self) -> float: ...

    @property
    def grasp_slide_range_m(self) -> float: ...

    @property
    def symmetry_axis(self) -> NDArray[np.float64] | None: ...

    def add_to_body(self, body: mujoco.MjsBody) -> None:
        """Add the object's geoms (positions in O) to ``body``, the object body under the grip site.

        An optional method ``add_assets(spec, *, textured: bool)`` is called first: it adds the
        object's own materials and textures to the spec (``textured`` is ``SceneConfig.object_textures``).

        Geom names must be unique in the scene (prefix them with the object name). Geoms in
        groups 0-2 are drawn; put collision-only proxies in group 3. Geoms may use the materials
        ``sa_matte``, ``sa_metal``, ``sa_glass``. Give a mass (``mass`` or ``density``).
        """
        ...


@runtime_checkable
class Task(Protocol):
    """A task's fixtures (holes, nails, toaster, ...) on the table.

    ``add_fixtures(spec, layout)`` adds bodies/geoms to ``spec.worldbody`` before compile.
    ``layout`` is what was passed to :func:`build_world` as ``task_layout`` (for example a fixture
    pose), or, when that was None, a :class:`numpy.random.Generator` seeded from
    ``SceneConfig.seed`` for a randomised layout. The table top centre is the site
    ``table_top`` (``spec.site("table_top").pos``). An optional method
    ``after_compile(world: SimWorld)`` is called once the world exists.
    """

    @property
    def name(self) -> str: ...

    def add_fixtures(self, spec: mujoco.MjSpec, layout: Any) -> None: ...

"""Fixtures for the simulation-core tests: small test objects of each surface kind and worlds.

The objects here are deliberately simple (boxes, a cylinder) so these tests do not depend on the
task engineer's object library (``skilladapt.sim.objects``).
"""

from __future__ import annotations

import importlib.util
import os
from dataclasses import dataclass

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import pytest

_HAVE_ASSETS = importlib.util.find_spec("robosuite") is not None or bool(os.environ.get("SKILLADAPT_ROBOSUITE_ASSETS"))
_MATERIAL = {"matte": "sa_matte", "specular": "sa_metal", "transparent": "sa_glass"}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    here = os.path.dirname(__file__)
    for item in items:
        if str(item.fspath).startswith(here):
            item.add_marker(pytest.mark.sim)
            if not _HAVE_ASSETS:
                item.add_marker(pytest.mark.skip(reason="robosuite assets not installed"))


@dataclass
class BoxTool:
    """A flat stick handle (20 mm across the fingers, 24 mm deep, 18 cm long) with a 6 cm cube head at +x."""

    name: str = "boxtool"
    surface: str = "matte"
    grasp_half_width_m: float = 0.01
    grasp_slide_range_m: float = 0.06
    symmetry_axis: np.ndarray | None = None

    def add_to_body(self, body: mujoco.MjsBody) -> None:
        mat = _MATERIAL[self.surface]
        body.add_geom(name=f"{self.name}_handle", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.09, 0.01, 0.012],
                      material=mat, density=600, group=1)
        body.add_geom(name=f"{self.name}_head", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0.12, 0.0, 0.0],
                      size=[0.03, 0.03, 0.03], material=mat, density=600, group=1)


@dataclass
class RodTool:
    """A round rod (radius 12 mm, 20 cm long) along O x: symmetric about O x, any roll is a valid grasp."""

    name: str = "rod"
    surface: str = "matte"
    grasp_half_width_m: float = 0.012
    grasp_slide_range_m: float = 0.07
    symmetry_axis: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.symmetry_axis = np.array([1.0, 0.0, 0.0])

    def add_to_body(self, body: mujoco.MjsBody) -> None:
        body.add_geom(name=f"{self.name}_rod", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.012, 0.1, 0.0],
                      quat=[np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0], material=_MATERIAL[self.surface],
                      rgba=[0.2, 0.5, 0.8, 1.0] if self.surface == "matte" else [0.8, 0.8, 0.8, 0.4],
                      density=800, group=1)


@pytest.fixture(scope="session")
def box_world():
    """A world with the matte box tool at the canonical grasp, EEF at the reference pose (shared:
    tests that change it must restore the grasp and the posture)."""
    from skilladapt.sim import SimRobot, build_world

    world = build_world(obj=BoxTool())
    SimRobot(world).teleport_eef_to(world.T_world_ref)
    yield world
    world.close()


@pytest.fixture()
def fresh_box_world():
    from skilladapt.sim import SimRobot, build_world

    world = build_world(obj=BoxTool())
    SimRobot(world).teleport_eef_to(world.T_world_ref)
    yield world
    world.close()


@pytest.fixture(scope="session")
def rod_world():
    from skilladapt.sim import SimRobot, build_world

    world = build_world(obj=RodTool())
    SimRobot(world).teleport_eef_to(world.T_world_ref)
    yield world
    world.close()


@pytest.fixture(scope="session")
def tools():
    """The test object classes: ``tools.BoxTool``, ``tools.RodTool``."""

    class _Tools:
        pass

    t = _Tools()
    t.BoxTool = BoxTool  # type: ignore[attr-defined]
    t.RodTool = RodTool  # type: ignore[attr-defined]
    return t

"""What every task shares: the fixture frame, scripted tool paths, physical success tests.

Frames. F = the fixture frame: origin at the fixture's base, z up, placed at ``T_world_fixture`` (a
yaw about z and a position on the table, see :meth:`Task.sample_fixture_pose`). The base is the table
top, or for the tasks whose fixture sits on a stand (:attr:`Task.stand_height_m`: a narrow post that
leaves room for the wrist and forearm below the work, where a tilted deployment grasp puts them) the
top of the stand, ``stand_height_m`` above the table.
O = the tool's object frame (:mod:`skilladapt.sim.objects`).

A task:

* adds its fixtures (bodies and geoms named ``<task>_...``, a static root body ``<task>_fixture``)
  with :meth:`Task.add_fixtures` — the :class:`skilladapt.sim.scene.Task` hook: ``layout`` is a
  fixture pose ``T_world_fixture`` or a :class:`numpy.random.Generator` to sample one;
* moves them in a compiled model without recompiling (:meth:`Task.place_fixture`);
* scripts the tool's path ``T_world_obj(t)`` (:meth:`Task.tool_path`): an approach from above to the
  *bottleneck* pose (index :attr:`Task.bottleneck_index`), then the interaction, sampled every
  :attr:`Task.dt` seconds with minimum-jerk timing;
* judges success from physics state only (fixture and tool body poses, contacts, joint positions):
  :meth:`Task.success` on the final state, or a :class:`Monitor` updated every control step for tasks
  whose test needs the history (stirring, peak contact forces).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.geometry.timing import min_jerk as min_jerk  # the one minimum-jerk profile (also used by replay)
from skilladapt.sim.objects import CONTACT_SOLIMP, CONTACT_SOLREF, ObjectModel, get_object
from skilladapt.types import F64

#: Default fixture position (x, y, z = table top) in the world of :mod:`skilladapt.sim.scene`: the table
#: top is at 0.8 m and the robot base at the origin; 0.62 m in front of the base is comfortably reachable.
DEFAULT_FIXTURE_XYZ = (0.62, 0.0, 0.8)
FIXTURE_GROUP = 1


def on_stand(height_m: float, xy: tuple[float, float] = DEFAULT_FIXTURE_XYZ[:2]) -> F64:
    """The nominal ``T_world_fixture`` of a fixture on a stand ``height_m`` tall (F on the stand's top)."""
    return fixture_pose(xy[0], xy[1], DEFAULT_FIXTURE_XYZ[2] + height_m)


WOOD = (0.62, 0.45, 0.27, 1.0)
DARK_WOOD = (0.45, 0.3, 0.17, 1.0)
METAL = (0.7, 0.7, 0.73, 1.0)
PLASTIC_GREY = (0.55, 0.57, 0.6, 1.0)


def fixture_pose(x: float, y: float, z: float, yaw: float = 0.0) -> F64:
    """``T_world_fixture`` from a table position and a yaw about world z (radians)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return se3.make(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), [x, y, z])


def rot_y(angle: float) -> F64:
    c, s = np.cos(angle), np.sin(angle)
    return se3.make(np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]), np.zeros(3))


def trans(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> F64:
    return se3.make(np.eye(3), [x, y, z])


class PathBuilder:
    """Accumulates poses ``(4, 4)`` sampled every ``dt`` seconds."""

    def __init__(self, T_start: F64, dt: float) -> None:
        self.dt = float(dt)
        self.poses: list[F64] = [np.asarray(T_start, float)]

    @property
    def last(self) -> F64:
        return self.poses[-1]

    def __len__(self) -> int:
        return len(self.poses)

    def move_to(self, T: F64, duration_s: float) -> PathBuilder:
        """Minimum-jerk move (translation linear, rotation geodesic) to ``T`` in ``duration_s``."""
        n = max(1, round(duration_s / self.dt))
        s = min_jerk(np.arange(1, n + 1) / n)
        self.poses.extend(se3.interpolate(self.last, T, s))
        return self

    def hold(self, duration_s: float) -> PathBuilder:
        n = max(1, round(duration_s / self.dt))
        self.poses.extend([self.last.copy() for _ in range(n)])
        return self

    def extend(self, poses: F64) -> PathBuilder:
        self.poses.extend(np.asarray(poses, float))
        return self

    def array(self) -> F64:
        return np.stack(self.poses)


def pose_at_point(R_fixture_obj: ArrayLike, p_obj: ArrayLike, target_fixture: ArrayLike) -> F64:
    """``T_fixture_obj`` with orientation ``R`` that puts the object point ``p_obj`` at ``target``."""
    R = np.asarray(R_fixture_obj, float)
    return se3.make(R, np.asarray(target_fixture, float) - R @ np.asarray(p_obj, float))


# --------------------------------------------------------------------------------------------
# fixture geometry helpers
# --------------------------------------------------------------------------------------------


def add_geom(
    body: mujoco.MjsBody,
    name: str,
    kind: str,
    size: tuple[float, ...],
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0),
    rgba: tuple[float, float, float, float] = WOOD,
    *,
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
    collide: bool = True,
    friction: float = 0.6,
    material: str | None = "sa_matte",
) -> mujoco.MjsGeom:
    types = {
        "box": mujoco.mjtGeom.mjGEOM_BOX,
        "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
        "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
        "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    }
    g = body.add_geom()
    g.name = name
    g.type = types[kind]
    g.size = [*size, *([0.0] * (3 - len(size)))]
    g.pos = list(pos)
    g.quat = list(quat)
    g.rgba = list(rgba)
    g.group = FIXTURE_GROUP
    if material is not None:
        g.material = material
    if collide:
        g.contype, g.conaffinity = 1, 1
        g.friction = [friction, 0.005, 0.0001]
        g.solref = list(CONTACT_SOLREF)
        g.solimp = list(CONTACT_SOLIMP)
        g.density = 700.0
    else:
        g.contype, g.conaffinity = 0, 0
        g.density = 0.0
        g.mass = 0.0
    return g


def box_between(
    body: mujoco.MjsBody,
    name: str,
    lo: tuple[float, float, float],
    hi: tuple[float, float, float],
    rgba: Any = WOOD,
    **kw: Any,
) -> mujoco.MjsGeom:
    """An axis-aligned box (fixture frame) spanning the corners ``lo`` .. ``hi``."""
    lo_a, hi_a = np.asarray(lo, float), np.asarray(hi, float)
    if np.any(hi_a <= lo_a):
        raise InvalidInputError(f"box {name}: hi {hi} must exceed lo {lo} on every axis")
    return add_geom(body, name, "box", tuple((hi_a - lo_a) / 2), tuple((hi_a + lo_a) / 2), rgba, **kw)


# --------------------------------------------------------------------------------------------
# physics-state queries
# --------------------------------------------------------------------------------------------


def body_pose(data: mujoco.MjData, body_id: int) -> F64:
    return se3.make(data.xmat[body_id].reshape(3, 3), data.xpos[body_id])


def subtree_geoms(model: mujoco.MjModel, root_body: int) -> NDArray[np.int_]:
    bodies = {root_body}
    for b in range(root_body + 1, model.nbody):
        if model.body_parentid[b] in bodies:
            bodies.add(b)
    return np.array([g for g in range(model.ngeom) if model.geom_bodyid[g] in bodies], dtype=int)


def contact_normal_force(model: mujoco.MjModel, data: mujoco.MjData, geoms_a: Any, geoms_b: Any) -> float:
    """Sum of the normal forces (N) of the active contacts between a geom of ``a`` and one of ``b``."""
    a, b = set(map(int, geoms_a)), set(map(int, geoms_b))
    total = 0.0
    f6 = np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        g1, g2 = int(c.geom1), int(c.geom2)
        if (g1 in a and g2 in b) or (g1 in b and g2 in a):
            mujoco.mj_contactForce(model, data, i, f6)
            total += abs(float(f6[0]))
    return total


def in_contact(model: mujoco.MjModel, data: mujoco.MjData, geoms_a: Any, geoms_b: Any) -> bool:
    a, b = set(map(int, geoms_a)), set(map(int, geoms_b))
    for i in range(data.ncon):
        c = data.contact[i]
        g1, g2 = int(c.geom1), int(c.geom2)
        if ((g1 in a and g2 in b) or (g1 in b and g2 in a)) and c.dist <= 1e-4:
            return True
    return False


@dataclass
class TaskResult:
    """Outcome of one run: ``success`` and the measurements behind it (mm, degrees, N)."""

    success: bool
    info: dict[str, float] = field(default_factory=dict)


class Monitor:
    """Follows one run: call :meth:`update` after every control step and :meth:`result` at the end.

    Records the peak contact force between the tool and the fixtures; tasks with history-dependent
    success (the stir) extend it through :meth:`Task._monitor_sample` and :meth:`Task._monitor_result`.
    """

    def __init__(self, task: Task, model: mujoco.MjModel) -> None:
        self.task = task
        self.model = model
        self.tool_geoms = task.tool_geom_ids(model)
        self.fixture_geoms = task.fixture_geom_ids(model)
        self.times: list[float] = []
        self.samples: list[dict[str, float]] = []
        self.peak_force_n = 0.0

    def update(self, data: mujoco.MjData) -> None:
        f = contact_normal_force(self.model, data, self.tool_geoms, self.fixture_geoms)
        self.peak_force_n = max(self.peak_force_n, f)
        self.times.append(float(data.time))
        self.samples.append(self.task._monitor_sample(self.model, data))

    def result(self, data: mujoco.MjData) -> TaskResult:
        r = self.task.evaluate(self.model, data)
        r.info["peak_force_n"] = self.peak_force_n
        limit = self.task.max_contact_force_n
        if limit is not None and self.peak_force_n > limit:
            r.success = False
            r.info["force_exceeded"] = 1.0
        return self.task._monitor_result(self, data, r)


# --------------------------------------------------------------------------------------------
# the task base class
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Task:
    """Base class of the tasks (see the module docstring). Subclasses implement ``_build_fixture``,
    ``_path_fixture_obj`` and ``_evaluate``."""

    name: str = "task"
    object_name: str = "peg"
    description: str = ""
    #: the skill grasp ``S_eef_obj`` the scripted demonstration is recorded with
    skill_grasp: F64 = field(default_factory=lambda: np.eye(4))
    #: how the demonstration is stored and replayed: "pose" (a PoseTrajectory) or "dome" (bottleneck + twists)
    skill_kind: str = "dome"
    nominal_T_world_fixture: F64 = field(default_factory=lambda: fixture_pose(*DEFAULT_FIXTURE_XYZ))
    fixture_xy_range_m: float = 0.05
    fixture_yaw_range_rad: float = float(np.radians(15.0))
    dt: float = 0.02
    #: peak tool-fixture contact force (N) above which a run fails ("without hitting hard"); None: no limit
    max_contact_force_n: float | None = None
    #: a tool displacement ``T_obj_obj'`` (applied in O at every step) that must make the task fail
    misalignment: F64 = field(default_factory=lambda: trans(0.0, 0.0, 0.02))
    #: height (m) of the stand the fixture sits on (0: on the table); F's origin is on its top
    stand_height_m: float = 0.0
    #: half-extents (m, F x and y) of the stand's post; the stand's foot on the table is 2.5x as wide
    stand_half_xy: tuple[float, float] = (0.02, 0.02)

    # ---- identity ------------------------------------------------------------------------------
    @property
    def obj(self) -> ObjectModel:
        return get_object(self.object_name)

    @property
    def fixture_body_name(self) -> str:
        return f"{self.name}_fixture"

    def geom_name(self, part: str) -> str:
        return f"{self.name}_{part}"

    # ---- fixtures ------------------------------------------------------------------------------
    def sample_fixture_pose(self, rng: np.random.Generator, nominal: F64 | None = None) -> F64:
        """A random fixture pose: ``nominal`` (default :attr:`nominal_T_world_fixture`) shifted by up to
        ±``fixture_xy_range_m`` in x and y and turned by up to ±``fixture_yaw_range_rad`` about z."""
        T0 = self.nominal_T_world_fixture if nominal is None else se3.check_rigid(nominal, "nominal")
        dx, dy = rng.uniform(-self.fixture_xy_range_m, self.fixture_xy_range_m, 2)
        yaw = rng.uniform(-self.fixture_yaw_range_rad, self.fixture_yaw_range_rad)
        return trans(dx, dy) @ T0 @ fixture_pose(0.0, 0.0, 0.0, yaw)

    def add_fixtures(self, spec: mujoco.MjSpec, layout: Any = None) -> mujoco.MjsBody:
        """Add the fixtures to ``spec.worldbody``; ``layout``: ``T_world_fixture`` (4x4), a Generator
        (sampled around the scene's ``table_top`` site when the spec has one) or None (nominal)."""
        if isinstance(layout, np.random.Generator):
            nominal = None
            site = spec.site("table_top")
            if site is not None:
                nominal = self.nominal_T_world_fixture.copy()
                nominal[2, 3] = float(site.pos[2]) + self.stand_height_m
            T = self.sample_fixture_pose(layout, nominal)
        elif layout is None:
            T = self.nominal_T_world_fixture
        else:
            T = se3.check_rigid(layout, "T_world_fixture")
        if spec.material("sa_matte") is None:
            from skilladapt.sim.objects import add_standard_materials

            add_standard_materials(spec)
        quat, pos = se3.to_quat_xyz(T)
        root = spec.worldbody.add_body(name=self.fixture_body_name, pos=pos.tolist(), quat=quat.tolist())
        if self.stand_height_m > 0:
            self._build_stand(root)
        self._build_fixture(spec, root)
        return root

    def _build_stand(self, root: mujoco.MjsBody) -> None:
        """A post of :attr:`stand_half_xy` from the table (``z = -stand_height_m`` in F) up to F, on a
        10 mm foot plate."""
        h = self.stand_height_m
        hx, hy = self.stand_half_xy
        foot = 0.01
        box_between(
            root,
            self.geom_name("stand_foot"),
            (-2.5 * hx, -2.5 * hy, -h),
            (2.5 * hx, 2.5 * hy, -h + foot),
            PLASTIC_GREY,
        )
        box_between(root, self.geom_name("stand_post"), (-hx, -hy, -h + foot), (hx, hy, 0.0), PLASTIC_GREY)

    def place_fixture(self, model: mujoco.MjModel, data: mujoco.MjData, T_world_fixture: F64) -> None:
        """Move the (static) fixture root body of a compiled model to ``T_world_fixture``; resets the
        fixture's own joints (:meth:`reset`) and runs ``mj_forward``."""
        T = se3.check_rigid(T_world_fixture, "T_world_fixture")
        bid = self.fixture_body_id(model)
        if model.body_parentid[bid] != 0:
            raise InvalidInputError(f"{self.fixture_body_name} must be a child of the world body")
        quat, pos = se3.to_quat_xyz(T)
        model.body_pos[bid] = pos
        model.body_quat[bid] = quat
        self.reset(model, data)
        mujoco.mj_forward(model, data)

    def fixture_body_id(self, model: mujoco.MjModel) -> int:
        bid = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, self.fixture_body_name))
        if bid < 0:
            raise InvalidInputError(f"the model has no body {self.fixture_body_name!r}: call add_fixtures first")
        return bid

    def fixture_pose(self, data: mujoco.MjData, model: mujoco.MjModel) -> F64:
        """``T_world_fixture`` of the simulated state."""
        return body_pose(data, self.fixture_body_id(model))

    def fixture_geom_ids(self, model: mujoco.MjModel) -> NDArray[np.int_]:
        return subtree_geoms(model, self.fixture_body_id(model))

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Reset the fixture's own state (e.g. pull the nail back out). Default: nothing to reset."""

    # ---- the tool ------------------------------------------------------------------------------
    def tool_body_id(self, model: mujoco.MjModel) -> int:
        """The body carrying the tool's geoms (its frame is O)."""
        name = self.obj.collision_geom_names[0]
        gid = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name))
        if gid < 0:
            raise InvalidInputError(f"the model has no geom {name!r}: the {self.object_name} is not in this world")
        return int(model.geom_bodyid[gid])

    def tool_geom_ids(self, model: mujoco.MjModel) -> NDArray[np.int_]:
        ids = [int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n)) for n in self.obj.collision_geom_names]
        return np.array([i for i in ids if i >= 0], dtype=int)

    def tool_pose(self, model: mujoco.MjModel, data: mujoco.MjData) -> F64:
        """``T_world_obj`` of the simulated state."""
        return body_pose(data, self.tool_body_id(model))

    def tool_in_fixture(self, model: mujoco.MjModel, data: mujoco.MjData) -> F64:
        """``T_fixture_obj`` of the simulated state."""
        return se3.inverse(self.fixture_pose(data, model)) @ self.tool_pose(model, data)

    def point_in_fixture(self, model: mujoco.MjModel, data: mujoco.MjData, point: str) -> F64:
        """A functional point of the tool, in the fixture frame."""
        return se3.transform_points(self.tool_in_fixture(model, data), self.obj.point(point))

    # ---- the scripted path -----------------------------------------------------------------------
    def tool_path(self, T_world_fixture: F64) -> F64:
        """The scripted tool trajectory ``T_world_obj`` ``(N, 4, 4)``, one pose every :attr:`dt`."""
        T = se3.check_rigid(T_world_fixture, "T_world_fixture")
        poses, _ = self._path_fixture_obj()
        return T @ poses

    @property
    def bottleneck_index(self) -> int:
        """Index in :meth:`tool_path` of the bottleneck (first pose of the interaction)."""
        return self._path_fixture_obj()[1]

    def _path_fixture_obj(self) -> tuple[F64, int]:
        raise NotImplementedError

    # ---- success -------------------------------------------------------------------------------
    def evaluate(self, model: mujoco.MjModel, data: mujoco.MjData) -> TaskResult:
        """Success test on the current physics state, with the measurements behind it."""
        return self._evaluate(model, data)

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        """Whether the current physics state shows the task done."""
        return bool(self.evaluate(model, data).success)

    def monitor(self, model: mujoco.MjModel) -> Monitor:
        """A :class:`Monitor` for one run in ``model``."""
        return Monitor(self, model)

    def _evaluate(self, model: mujoco.MjModel, data: mujoco.MjData) -> TaskResult:
        raise NotImplementedError

    def _monitor_sample(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, float]:
        return {}

    def _monitor_result(self, monitor: Monitor, data: mujoco.MjData, result: TaskResult) -> TaskResult:
        return result

    def _build_fixture(self, spec: mujoco.MjSpec, root: mujoco.MjsBody) -> None:
        raise NotImplementedError


# The orientation shared by the tools that point straight down into their fixture (peg, screwdriver,
# bread, spoon): O x = -F z (functional end down), O y = -F y, O z = -F x. With the skill grasp
# GRASP_ALONG_APPROACH the gripper then points down with E x = F x, E y = -F y, as at the scene's
# reference pose.
R_DOWN = np.array([[0.0, 0.0, -1.0], [0.0, -1.0, 0.0], [-1.0, 0.0, 0.0]])
#: Tools held flat with the gripper pointing down (hammer, wrench): O x = F x, O y = -F y, O z = -F z.
R_FLAT = np.diag([1.0, -1.0, -1.0])
#: Tools hanging straight down from a side grasp (screwdriver, spoon; canonical grasp, the gripper horizontal
#: and pointing along F x): O x = -F z, O y = F y, O z = F x.
R_SIDE_DOWN = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
#: Skill grasp of the tools that point along the approach axis: O x = E z (rotation of -90° about E y).
GRASP_ALONG_APPROACH = rot_y(-np.pi / 2)

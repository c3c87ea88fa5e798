"""Grasps: set the rigid ``T_eef_obj`` at run time, close the fingers on the object, validate it,
and sample deployment grasps around a skill grasp (docs/design.md §4).

A grasp is valid when

* the finger closing axis (E y) is perpendicular to the handle (O x), within ``axis_tol_deg``;
* the handle axis passes between the pads: centred across the fingers (|offset along E y| ≤
  ``centre_tol_m``) and within the pads' height (the "depth" offset perpendicular to the handle
  in the E x-z plane ≤ ``max_depth_m``, default the pads' half-height);
* the fingers grasp the handle within its allowed range (|position along O x| ≤
  ``obj.grasp_slide_range_m``);
* the fingers can close on it (pads touch within the finger travel) and no object geom
  penetrates the palm, the fingers or the wrist by more than ``penetration_tol_m``.

Fingers close "until contact": the finger joints start at the object's ``grasp_half_width_m``
and are refined with signed geom distances (``mj_geomDistance``) so the pads touch the actual
geometry at the grasp point. Invalid grasps raise :class:`~skilladapt.errors.InvalidInputError`
saying which condition failed.

Slip under load (:class:`GraspSlip`, on by default through ``SceneConfig.robot.slip``). The grasp is
a weld, so nothing in the physics lets the object move in the fingers; a real pinch grasp creeps
when a task loads it (a hammer strike, a peg pushed into its hole). After every control cycle the
simulated robot sums the contact forces on the grasped object; each time the sum rises above
``slip_force_n`` (default 15 N: a firm push, well above the weight of the tools) the grasp
``T_eef_obj`` shifts by one random slip, drawn in the object frame: along the handle (O x) std
0.3 mm, across it std 0.05 mm, and a rotation of std 0.15° per axis. One slip per loading event,
not per cycle; drawn from the robot's seeded generator, so a run is deterministic per seed. The
slipped grasp is the true grasp from then on (:func:`get_grasp`, what the oracle and the scoring
read). Measured on the tasks' scripted runs (10 seeds x skill / no-adapt / oracle runs): peak
contact forces 17 N (screwdriver) to 150-400 N (pegs, bread, spoon, wrench) and kN impulses (the
hammer's strikes); 0.03 (screwdriver) to 4.5 (hammer) slips per run.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.sim.scene import ObjectModel, RobotRealism, SimWorld
from skilladapt.types import F64


@dataclass(frozen=True)
class GraspLimits:
    axis_tol_deg: float = 3.0
    centre_tol_m: float = 1e-3
    max_depth_m: float | None = None  # None: the pads' half-height
    penetration_tol_m: float = 1.5e-3
    contact_tol_m: float = 1e-3


@dataclass(frozen=True)
class GraspCheck:
    """Result of :func:`check_grasp`: finger joint targets and where the fingers hold the handle."""

    finger_qpos: F64
    slide_m: float  # position of the grasp along the handle (O x)
    depth_m: float  # handle axis offset from the grip point, perpendicular to the handle (E x-z)
    roll_rad: float  # rotation of the object about its handle axis relative to the canonical grasp
    pitch_rad: float  # rotation of the handle about the closing axis E y


def is_symmetric_about_handle(obj: ObjectModel) -> bool:
    """Whether the object's symmetry axis is its handle axis (O x): a roll about the handle is then a
    rotation no image can observe and no task feels (the glass about its stem)."""
    ax = getattr(obj, "symmetry_axis", None)
    if ax is None:
        return False
    a = np.asarray(ax, float)
    return bool(abs(abs(a[0]) / max(np.linalg.norm(a), 1e-12) - 1.0) < 1e-6)


def is_round_handle(obj: ObjectModel) -> bool:
    """Whether any roll about O x is a valid grasp (``obj.round_handle`` or symmetry about O x)."""
    rh = getattr(obj, "round_handle", None)
    if rh is not None:
        return bool(rh)
    return is_symmetric_about_handle(obj)


def grasp_geometry(T_eef_obj: F64) -> dict[str, float]:
    """Slide, lateral offset, depth, pitch, roll and axis misalignment of a grasp (no world needed)."""
    R = T_eef_obj[:3, :3]
    t = T_eef_obj[:3, 3]
    ox = R[:, 0]  # handle axis in E
    T_obj_eef = se3.inverse(T_eef_obj)
    slide = float(T_obj_eef[0, 3])  # grip point along the handle
    closest = t + slide * ox  # point of the handle axis nearest the grip point, in E
    lateral = float(closest[1])
    depth = float(np.hypot(closest[0], closest[2]) * np.sign(-closest[2] if abs(closest[2]) > 1e-12 else 1.0))
    misalign = float(np.degrees(np.arcsin(min(1.0, abs(ox[1])))))
    pitch = float(np.arctan2(-ox[2], ox[0]))  # rotation of the handle about E y (0 = along E x)
    # roll: angle of O y about O x relative to where the canonical grasp (after pitch) puts it
    c, s = np.cos(pitch), np.sin(pitch)
    Ry = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    Rrel = Ry.T @ R  # remove the pitch; what remains should be a rotation about x
    roll = float(np.arctan2(Rrel[2, 1], Rrel[1, 1]))
    return {"slide": slide, "lateral": lateral, "depth": depth, "misalign_deg": misalign, "pitch": pitch, "roll": roll}


def _place_object(world: SimWorld, T_eef_obj: F64) -> None:
    m = world.model
    b = world.object_body
    m.body_pos[b] = T_eef_obj[:3, 3]
    m.body_quat[b] = se3.matrix_to_quat(T_eef_obj[:3, :3])


def _min_distance(
    world: SimWorld, geoms_a: NDArray[np.int_], geoms_b: NDArray[np.int_], distmax: float
) -> tuple[float, int, int]:
    best, ga, gb = distmax, -1, -1
    m, d = world.model, world.scratch
    for a in geoms_a:
        for b in geoms_b:
            dist = mujoco.mj_geomDistance(m, d, int(a), int(b), distmax, None)
            if dist < best:
                best, ga, gb = dist, int(a), int(b)
    return best, ga, gb


def check_grasp(world: SimWorld, T_eef_obj: NDArray[np.float64], limits: GraspLimits | None = None) -> GraspCheck:
    """Validate a grasp without changing the live state; returns the finger targets.

    Raises :class:`InvalidInputError` for an invalid grasp (see the module docstring)."""
    T = se3.check_rigid(T_eef_obj, "T_eef_obj")
    lim = limits or GraspLimits()
    obj = world.obj
    if obj is None:
        raise InvalidInputError("cannot set a grasp: this world has no object (build_world(..., obj=...))")
    g = grasp_geometry(T)
    if g["misalign_deg"] > lim.axis_tol_deg:
        raise InvalidInputError(
            f"invalid grasp of {obj.name!r}: the handle (O x) is {g['misalign_deg']:.1f}° off perpendicular to the "
            f"finger closing axis (E y); expected ≤ {lim.axis_tol_deg}° (rotate only about E y, or about O x)"
        )
    if abs(g["lateral"]) > lim.centre_tol_m:
        raise InvalidInputError(
            f"invalid grasp of {obj.name!r}: the handle axis is {g['lateral'] * 1e3:.1f} mm off centre between the "
            f"fingers (along E y); expected ≤ {lim.centre_tol_m * 1e3:.1f} mm (the fingers centre what they pinch)"
        )
    z0, z1 = world.pad_z_range
    max_depth = lim.max_depth_m if lim.max_depth_m is not None else 0.5 * (z1 - z0)
    if abs(g["depth"]) > max_depth + 1e-12:
        raise InvalidInputError(
            f"invalid grasp of {obj.name!r}: the handle axis is {g['depth'] * 1e3:.1f} mm from the grip point "
            f"(depth, perpendicular to the handle); the finger pads reach ±{max_depth * 1e3:.1f} mm"
        )
    rng_m = float(obj.grasp_slide_range_m)
    if abs(g["slide"]) > rng_m + 1e-9:
        raise InvalidInputError(
            f"invalid grasp of {obj.name!r}: the fingers are {g['slide'] * 1e2:.1f} cm along the handle from its "
            f"nominal grasp point; the handle allows ±{rng_m * 1e2:.1f} cm (grasp_slide_range_m)"
        )
    if not is_round_handle(obj):
        r = abs(np.angle(np.exp(2j * g["roll"])) / 2.0)  # 0 and 180° rolls pinch the same flats
        if np.degrees(r) > lim.axis_tol_deg:
            raise InvalidInputError(
                f"invalid grasp of {obj.name!r}: rolled {np.degrees(g['roll']):.1f}° about its handle axis, but the "
                "handle is not round (the fingers must pinch its flats: roll 0° or 180°)"
            )

    m, d = world.model, world.scratch
    saved_pos, saved_quat = m.body_pos[world.object_body].copy(), m.body_quat[world.object_body].copy()
    try:
        _place_object(world, T)
        d.qpos[:] = world.data.qpos
        h = float(obj.grasp_half_width_m)
        lo_h, hi_h = world.half_width_range()
        if not (0.0 < h <= hi_h):
            raise InvalidInputError(
                f"object {obj.name!r}: grasp_half_width_m = {h * 1e3:.1f} mm, the fingers pinch "
                f"{lo_h * 1e3:.1f}-{hi_h * 1e3:.1f} mm"
            )
        q = world.finger_qpos_for_half_width(h)
        q = np.clip(q, world.finger_limits[:, 0], world.finger_limits[:, 1])
        pads = world.finger_pad_geoms
        # close until contact: move each finger by its pad's signed distance to the object
        for _ in range(4):
            d.qpos[world.finger_qpos_adr] = q
            mujoco.mj_kinematics(m, d)
            dl, _, _ = _min_distance(world, pads[:1], world.object_geoms, 0.05)
            dr, _, _ = _min_distance(world, pads[1:], world.object_geoms, 0.05)
            if abs(dl) < 1e-5 and abs(dr) < 1e-5:
                break
            q = np.clip(q + np.array([-dl, dr]), world.finger_limits[:, 0], world.finger_limits[:, 1])
        d.qpos[world.finger_qpos_adr] = q
        mujoco.mj_kinematics(m, d)
        dl, _, _ = _min_distance(world, pads[:1], world.object_geoms, 0.05)
        dr, _, _ = _min_distance(world, pads[1:], world.object_geoms, 0.05)
        if max(dl, dr) > lim.contact_tol_m:
            raise InvalidInputError(
                f"invalid grasp of {obj.name!r}: the fingers cannot close onto it (pad gaps {dl * 1e3:.1f} / "
                f"{dr * 1e3:.1f} mm at the travel limit); expected the handle between the finger pads"
            )
        others = np.array([gg for gg in world.robot_geoms if gg not in pads and _collides(m, int(gg))], dtype=int)
        pen, ga, _ = _min_distance(world, others, world.object_geoms, 0.02)
        pen_pad = min(dl, dr)
        if pen < -lim.penetration_tol_m or pen_pad < -lim.penetration_tol_m:
            if pen_pad < pen:
                what, depth_m = "a finger pad", -pen_pad
            else:
                what = f"{mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, ga)!r}"
                depth_m = -pen
            raise InvalidInputError(
                f"invalid grasp of {obj.name!r}: the object penetrates the gripper ({what}) by {depth_m * 1e3:.1f} mm; "
                f"expected ≤ {lim.penetration_tol_m * 1e3:.1f} mm (move it out along E z or slide it along the handle)"
            )
    finally:
        m.body_pos[world.object_body] = saved_pos
        m.body_quat[world.object_body] = saved_quat
    return GraspCheck(q, g["slide"], g["depth"], g["roll"], g["pitch"])


def _collides(m: mujoco.MjModel, g: int) -> bool:
    return bool(m.geom_contype[g] or m.geom_conaffinity[g])


def set_grasp(
    world: SimWorld, T_eef_obj: NDArray[np.float64], *, validate: bool = True, limits: GraspLimits | None = None
) -> GraspCheck | None:
    """Set the rigid grasp ``T_eef_obj`` (object pose in E) in the model and close the fingers on it.

    With ``validate`` (default) the grasp is checked first and an invalid grasp raises
    :class:`InvalidInputError` leaving the world unchanged; without it the fingers go to the
    object's nominal half-width. Calls ``mj_forward``; the arm's state is untouched."""
    T = se3.check_rigid(T_eef_obj, "T_eef_obj")
    if world.obj is None:
        raise InvalidInputError("cannot set a grasp: this world has no object (build_world(..., obj=...))")
    check = check_grasp(world, T, limits) if validate else None
    if check is not None:
        q = check.finger_qpos
    else:
        q = np.clip(
            world.finger_qpos_for_half_width(world.obj.grasp_half_width_m),
            world.finger_limits[:, 0],
            world.finger_limits[:, 1],
        )
    _place_object(world, T)
    world.finger_target = q
    world.data.qpos[world.finger_qpos_adr] = q
    world.data.qvel[_finger_dofs(world)] = 0.0
    world.data.ctrl[world.finger_actuators] = q
    world.T_eef_obj_current = T.copy()
    mujoco.mj_forward(world.model, world.data)
    return check


def _finger_dofs(world: SimWorld) -> NDArray[np.int_]:
    m = world.model
    jids = [int(np.where(m.jnt_qposadr == a)[0][0]) for a in world.finger_qpos_adr]
    return m.jnt_dofadr[jids]


def get_grasp(world: SimWorld) -> F64:
    """The grasp ``T_eef_obj`` currently set (from the model)."""
    m = world.model
    b = world.object_body
    return se3.make(se3.quat_to_matrix(m.body_quat[b]), m.body_pos[b])


class GraspSampler:
    """Seeded deployment grasps around a skill grasp, on the axes the fingers do not constrain.

    Each sample composes, relative to the skill grasp ``S`` (``T_eef_obj``):
    a slide along the handle (O x, ±``max_slide_m``), a roll about the handle axis
    (±``max_rot_deg``, round handles only, see :func:`is_round_handle`), a rotation about the
    closing axis E y (±``max_rot_deg``), and a depth shift along E z (±``max_depth_m``)::

        D = Tz(depth) · Ry(pitch) · S · Tx(slide) · Rx(roll)

    and keeps it if :func:`check_grasp` accepts it (rejection sampling, ``max_tries``).
    Defaults follow the paper: up to ~10 cm and ~90°.
    """

    def __init__(
        self,
        world: SimWorld,
        skill_grasp: NDArray[np.float64] | None = None,
        *,
        seed: int = 0,
        max_slide_m: float = 0.10,
        max_rot_deg: float = 90.0,
        max_depth_m: float = 0.008,
        min_change: tuple[float, float] = (0.0, 0.0),
        max_tries: int = 200,
        limits: GraspLimits | None = None,
    ) -> None:
        if world.obj is None:
            raise InvalidInputError("GraspSampler needs a world with an object")
        self.world = world
        self.S = se3.check_rigid(se3.identity() if skill_grasp is None else skill_grasp, "skill_grasp")
        self.rng = np.random.default_rng(seed)
        self.max_slide_m = float(max_slide_m)
        self.max_rot = np.radians(max_rot_deg)
        self.max_depth_m = float(max_depth_m)
        self.min_change = min_change  # (metres, degrees) a sample must differ from S by, at least
        self.max_tries = int(max_tries)
        self.limits = limits
        self.round = is_round_handle(world.obj)

    def propose(self) -> F64:
        r = self.rng
        slide = r.uniform(-self.max_slide_m, self.max_slide_m)
        roll = r.uniform(-self.max_rot, self.max_rot) if self.round else 0.0
        pitch = r.uniform(-self.max_rot, self.max_rot)
        depth = r.uniform(-self.max_depth_m, self.max_depth_m)
        Tz = se3.make(np.eye(3), [0.0, 0.0, depth])
        Ry = se3.make(se3.so3_exp([0.0, pitch, 0.0]), np.zeros(3))
        Tx = se3.make(se3.so3_exp([roll, 0.0, 0.0]), [slide, 0.0, 0.0])
        return Tz @ Ry @ self.S @ Tx

    def sample(self) -> F64:
        """One valid deployment grasp ``T_eef_obj``."""
        last: Exception | None = None
        for _ in range(self.max_tries):
            D = self.propose()
            C = self.S @ se3.inverse(D)
            if np.linalg.norm(C[:3, 3]) < self.min_change[0] or np.degrees(se3.geodesic_angle(C)) < self.min_change[1]:
                continue
            try:
                check_grasp(self.world, D, self.limits)
            except InvalidInputError as exc:
                last = exc
                continue
            return D
        raise InvalidInputError(
            f"GraspSampler found no valid grasp of {self.world.obj.name!r} in {self.max_tries} tries "  # type: ignore[union-attr]
            f"(last rejection: {last})"
        )

    def samples(self, n: int) -> list[F64]:
        return [self.sample() for _ in range(n)]


def object_contact_force(world: SimWorld) -> float:
    """Sum of the contact force magnitudes (N) on the grasped object's geoms in the live state."""
    m, d = world.model, world.data
    if d.ncon == 0 or len(world.object_geoms) == 0:
        return 0.0
    lut = _object_lut(world)
    g1, g2 = d.contact.geom1[: d.ncon], d.contact.geom2[: d.ncon]
    idx = np.nonzero(lut[g1] | lut[g2])[0]
    total = 0.0
    f = np.zeros(6)
    for i in idx:
        mujoco.mj_contactForce(m, d, int(i), f)
        total += float(np.linalg.norm(f[:3]))
    return total


def _object_lut(world: SimWorld) -> NDArray[np.bool_]:
    lut = getattr(world, "_object_geom_lut", None)
    if lut is None:
        lut = np.zeros(world.model.ngeom, dtype=bool)
        lut[world.object_geoms] = True
        world._object_geom_lut = lut  # type: ignore[attr-defined]
    return lut


class GraspSlip:
    """The grasped object creeping in the fingers under load (see the module docstring).

    ``update()`` after every control cycle: when the object's contact force rises above
    ``realism.slip_force_n`` the grasp shifts by one random slip from ``rng``. ``slips`` counts them;
    ``last_force_n`` is the force seen by the last update."""

    def __init__(self, world: SimWorld, realism: RobotRealism, rng: np.random.Generator) -> None:
        self.world = world
        self.realism = realism
        self.rng = rng
        self.loaded = False
        self.slips = 0
        self.last_force_n = 0.0

    def update(self) -> bool:
        """Check the load once; returns whether the grasp slipped."""
        if self.world.obj is None:
            return False
        f = object_contact_force(self.world)
        self.last_force_n = f
        loaded = f > self.realism.slip_force_n
        rising = loaded and not self.loaded
        self.loaded = loaded
        if not rising:
            return False
        self.slip()
        return True

    def draw(self) -> F64:
        """One random slip ``T_obj_obj'`` in the object frame (metres, radians)."""
        r, g = self.realism, self.rng
        t = g.normal(0.0, [r.slip_along_handle_std_m, r.slip_across_std_m, r.slip_across_std_m])
        w = g.normal(0.0, np.radians(r.slip_rotation_std_deg), 3)
        return se3.make(se3.so3_exp(w), t)

    def slip(self) -> F64:
        """Shift the grasp by one slip now; returns the new ``T_eef_obj``."""
        w = self.world
        T = get_grasp(w) @ self.draw()
        _place_object(w, T)
        w.T_eef_obj_current = T.copy()
        mujoco.mj_kinematics(w.model, w.data)
        self.slips += 1
        return T

"""The MuJoCo scene: Sawyer + Rethink gripper, a table, one fixed external camera (docs/design.md §4).

Everything is composed in code with :class:`mujoco.MjSpec` from robosuite's MJCF assets
(:mod:`skilladapt.sim.assets`); :func:`build_world` returns a :class:`SimWorld` holding the
compiled model and its state.

Frames (docs/CONTRACTS.md): W world (z up, robot base on a pedestal at the origin, table in +x);
E = site ``eef`` between the finger pads, z = approach (out of the palm), y = finger closing
direction, x = y × z; O = object frame, origin at the nominal handle grasp point, x along the
handle. The grasped object is a body ``object`` rigidly attached to E at ``T_eef_obj``
(change it at run time with :func:`skilladapt.sim.grasp.set_grasp`).

Control. robosuite's torque motors are replaced by joint *position* actuators
(``kp`` per joint, critically damped via ``dampratio``) on top of MuJoCo's body gravity
compensation (``gravcomp=1`` on every robot body and on the grasped object: the stand-in for
the real arm's gravity model, applied as a passive force). With gravity cancelled a P-D servo
holds any pose with zero steady-state error in free space, and its finite stiffness makes
contact tasks (insertion, hammering) compliant and stable instead of explosive. The torque
limits are the Sawyer's (80/80/40/40/9/9/9 N·m). Motor armature is added so the wrist joints,
whose links are very light, stay stable at ``timestep = 2 ms`` with the ``implicitfast``
integrator (which integrates the actuator damping implicitly).

The gripper's two fingers keep robosuite's position actuators; their travel is extended inwards
so thin handles (a spoon, a wrench) can be pinched. Contacts between the grasped object and the
robot are excluded: the grasp is rigid by construction (a weld, not friction), so finger-object
contact forces would only fight the weld. The grasp validator (:mod:`skilladapt.sim.grasp`)
checks instead that the object does not penetrate the palm or fingers.

Hooks for objects and tasks: :class:`ObjectModel` adds geoms to the object body;
:class:`Task` adds fixtures to the world body before compile. Materials ``sa_matte``,
``sa_metal`` and ``sa_glass`` exist in every spec for geoms that want a standard look.

Lighting (:class:`LightingConfig`, ``SceneConfig.lighting``): a key spot light (the shadow caster;
shadows on by default, ``SceneConfig.shadows``), a fill light and the headlight's ambient, at the
nominal lighting or at a seeded draw within declared ranges (intensity, direction, colour
temperature, ambient), applied when the world is built; :func:`deployment_scene` gives a
deployment trial a draw different from its collection's; :func:`apply_lighting` changes it at
run time.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Literal, Protocol, runtime_checkable

import mujoco
import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.sim import assets
from skilladapt.sim.rgb_sensor import RGBSensorModel
from skilladapt.types import F64

Surface = Literal["matte", "specular", "transparent"]
SURFACES: tuple[str, ...] = ("matte", "specular", "transparent")
#: per-geom surface codes in :attr:`SimWorld.geom_surface` (-1 = not part of the grasped object)
SURFACE_CODE = {"matte": 0, "specular": 1, "transparent": 2}

#: name prefixes of the attached robot models in the compiled scene
ARM_PREFIX = "sawyer/"
GRIPPER_PREFIX = ARM_PREFIX + "gripper/"
ARM_JOINTS = tuple(f"{ARM_PREFIX}right_j{i}" for i in range(7))
#: robosuite's Sawyer "init_qpos" (a comfortable posture, gripper pointing down in front)
SAWYER_HOME_QPOS = (0.0, -1.18, 0.0, 2.18, 0.0, 0.57, 3.3161)
#: geom group for collision-only geoms of the robot (hidden from every render)
COLLISION_GROUP = 3
#: geom group the transparent geoms of the object are moved to (shown in RGB, hidden in the
#: "see-through" depth pass of the time-of-flight model)
TRANSPARENT_GROUP = 4
VISIBLE_GROUPS = (0, 1, 2, TRANSPARENT_GROUP)
#: the values of ``SceneConfig.backdrop``
BACKDROPS: tuple[str, ...] = ("plain", "textured", "cluttered")


# --------------------------------------------------------------------------------------------
# protocols the object and task code implements
# --------------------------------------------------------------------------------------------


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

    name: str
    surface: Surface
    grasp_half_width_m: float
    grasp_slide_range_m: float
    symmetry_axis: NDArray[np.float64] | None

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

    name: str

    def add_fixtures(self, spec: mujoco.MjSpec, layout: Any) -> None: ...


# --------------------------------------------------------------------------------------------
# configuration
# --------------------------------------------------------------------------------------------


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


def default_reference_pose() -> F64:
    """Default reference EEF pose ``T_world_eef``: 0.6 m in front of the base, 1.15 m high, gripper
    pointing down (E z = -W z), the canonical handle (E x) pointing away from the robot (+W x),
    fingers closing along W y, i.e. along the default camera's optical axis."""
    R = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    return se3.make(R, [0.6, 0.0, 1.15])


@dataclass(frozen=True)
class CameraConfig:
    """The fixed external camera. ``pos`` and ``lookat`` in W (metres), ``up`` the world direction
    that appears up in the image, ``fovy`` vertical field of view in degrees, ``resolution`` (H, W).

    The default stands 0.6 m from the default reference pose, on the robot's right (-W y), 20°
    below it and 20° towards the robot, looking up and forward: it sees the held object obliquely
    (all three of its dimensions, not edge-on along the closing axis) against the plain backdrop,
    with no table in view; a ~25 cm tool fills about half the frame."""

    pos: tuple[float, float, float] = (0.467, -0.530, 0.955)
    lookat: tuple[float, float, float] = (0.66, 0.0, 1.16)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    fovy: float = 40.0
    resolution: tuple[int, int] = (256, 256)
    name: str = "external"

    def T_world_cam_mujoco(self) -> F64:
        """Camera pose in MuJoCo's convention (looks along -z, y up)."""
        pos = np.asarray(self.pos, float)
        fwd = np.asarray(self.lookat, float) - pos
        if np.linalg.norm(fwd) < 1e-9:
            raise InvalidInputError("CameraConfig.lookat must differ from CameraConfig.pos")
        z = -fwd / np.linalg.norm(fwd)
        x = np.cross(np.asarray(self.up, float), z)
        if np.linalg.norm(x) < 1e-9:
            raise InvalidInputError("CameraConfig.up must not be parallel to the viewing direction")
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        return se3.make(np.stack([x, y, z], axis=1), pos)


#: Sawyer joint speed / acceleration limits (rad/s, rad/s²) a planned collection move is timed at:
#: Rethink's own ``sawyer_moveit_config/config/joint_limits.yaml`` (the hardware allows more,
#: 1.74-4.55 rad/s, but a planned move uses these)
SAWYER_PLANNED_JOINT_SPEED = (0.75, 0.75, 0.75, 0.75, 1.0, 1.0, 1.0)
SAWYER_PLANNED_JOINT_ACCEL = (2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0)


@dataclass(frozen=True)
class RobotRealism:
    """How the simulated Sawyer departs from a perfect arm (:class:`skilladapt.sim.robot.SimRobot`;
    levels justified there). On by default; :meth:`off` for a perfect arm (ablations, exact tests).

    ``calibration``: a fixed joint zero offset per joint (std ``joint_offset_std_deg``), drawn once
    from ``calibration_seed`` (the arm's identity: the same in every world built from this config), in
    the kinematics the controller believes. ``encoder_noise``: per-reading joint noise (std
    ``encoder_noise_std_deg``). ``repeatability``: every arrival (teleport or move) lands off its
    command by a random joint error (std ``repeatability_std_deg``). ``slip``: the grasped object
    shifts in the fingers when its contact force exceeds ``slip_force_n`` (see
    :mod:`skilladapt.sim.grasp`). ``robot_time``: a teleport advances the robot's clock by the time
    the move would take at ``joint_speed_rad_s`` / ``joint_accel_rad_s2`` plus ``settle_s``.
    """

    calibration: bool = True
    joint_offset_std_deg: float = 0.06
    calibration_seed: int = 0
    encoder_noise: bool = True
    encoder_noise_std_deg: float = 0.002
    repeatability: bool = True
    repeatability_std_deg: float = 0.0022
    slip: bool = True
    slip_force_n: float = 15.0
    slip_along_handle_std_m: float = 3e-4
    slip_across_std_m: float = 5e-5
    slip_rotation_std_deg: float = 0.15
    robot_time: bool = True
    settle_s: float = 0.3
    joint_speed_rad_s: tuple[float, ...] = SAWYER_PLANNED_JOINT_SPEED
    joint_accel_rad_s2: tuple[float, ...] = SAWYER_PLANNED_JOINT_ACCEL

    @classmethod
    def off(cls) -> RobotRealism:
        """A perfect arm: exact kinematics and encoders, exact arrivals, a weld grasp, no robot time for teleports."""
        return cls(calibration=False, encoder_noise=False, repeatability=False, slip=False, robot_time=False)


@dataclass(frozen=True)
class SceneConfig:
    """Everything about the scene that is not the object or the task. Lengths in metres."""

    camera: CameraConfig = field(default_factory=CameraConfig)
    reference_eef_pose: tuple[tuple[float, ...], ...] = field(
        default_factory=lambda: tuple(map(tuple, default_reference_pose()))
    )
    timestep: float = 0.002
    control_dt: float = 0.02
    robot_base_pos: tuple[float, float, float] = (0.0, 0.0, 0.9)
    table_center: tuple[float, float] = (0.72, 0.0)  # x, y of the table top centre
    table_half_size: tuple[float, float] = (0.35, 0.45)
    table_height: float = 0.8
    #: position-servo stiffness per arm joint (N·m/rad) and motor armature (kg·m²)
    arm_kp: tuple[float, ...] = (1500.0, 1500.0, 800.0, 800.0, 300.0, 300.0, 150.0)
    arm_armature: tuple[float, ...] = (0.2, 0.2, 0.1, 0.1, 0.05, 0.05, 0.05)
    arm_damping_ratio: float = 1.0
    arm_torque_limit: tuple[float, ...] = (80.0, 80.0, 40.0, 40.0, 9.0, 9.0, 9.0)
    home_qpos: tuple[float, ...] = SAWYER_HOME_QPOS
    #: shadows (on by default; map size and casters in ``lighting``); False for the shadowless ablation
    shadows: bool = True
    #: the lights, their seeded variation and shadow set-up (:class:`LightingConfig`)
    lighting: LightingConfig = field(default_factory=LightingConfig)
    #: the camera's colour stream: sensor noise and exposure / white-balance drift per capture
    #: (:mod:`skilladapt.sim.rgb_sensor`; its ``noise`` / ``drift`` switch each off); None: the ideal render
    rgb_noise: RGBSensorModel | None = field(default_factory=RGBSensorModel)
    #: vertex-clustering cell for the robot's visual meshes (0 = the original 250k-triangle meshes)
    mesh_cell_m: float = assets.DEFAULT_MESH_CELL_M
    backdrop_rgba: tuple[float, float, float, float] = (0.55, 0.6, 0.65, 1.0)
    #: "plain" (uniform colour), "textured" (a random-speckled checker: gives a camera-moved check
    #: static features to register) or "cluttered" (a generated wall of shelves, boxes and cables,
    #: :func:`skilladapt.sim.textures.cluttered_backdrop`, drawn from ``seed``)
    backdrop: str = "plain"
    #: the objects' generated textures (wood grain, print, scuffs: :mod:`skilladapt.sim.textures`);
    #: False: the flat colours (ablations)
    object_textures: bool = True
    table_rgba: tuple[float, float, float, float] = (0.45, 0.36, 0.28, 1.0)
    floor_rgba: tuple[float, float, float, float] = (0.3, 0.3, 0.32, 1.0)
    seed: int = 0
    #: the arm's departures from a perfect one (calibration, encoders, repeatability, slip, robot time)
    robot: RobotRealism = field(default_factory=RobotRealism)

    @property
    def T_world_ref(self) -> F64:
        return se3.check_rigid(np.array(self.reference_eef_pose, float), "SceneConfig.reference_eef_pose")


# --------------------------------------------------------------------------------------------
# the compiled world
# --------------------------------------------------------------------------------------------


class SimWorld:
    """A compiled scene: ``model``, ``data`` and the indices the other sim modules need.

    Built by :func:`build_world`. ``data`` is the live simulation state; ``scratch`` is a second
    :class:`mujoco.MjData` for IK and grasp checks, so they never disturb the live state.
    """

    def __init__(
        self,
        config: SceneConfig,
        spec: mujoco.MjSpec,
        model: mujoco.MjModel,
        obj: ObjectModel | None,
        task: Task | None,
    ) -> None:
        self.config = config
        self.spec = spec
        self.model = model
        self.data = mujoco.MjData(model)
        self.scratch = mujoco.MjData(model)
        self.obj = obj
        self.task = task
        m = model

        def jid(name: str) -> int:
            return int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name))

        self.arm_joint_ids = np.array([jid(n) for n in ARM_JOINTS])
        self.arm_qpos_adr = m.jnt_qposadr[self.arm_joint_ids].copy()
        self.arm_dof_adr = m.jnt_dofadr[self.arm_joint_ids].copy()
        self.arm_limits = m.jnt_range[self.arm_joint_ids].copy()
        self.arm_actuators = np.array(
            [
                mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "servo_" + n.removeprefix(ARM_PREFIX))
                for n in ARM_JOINTS
            ]
        )
        fl, fr = jid(GRIPPER_PREFIX + "l_finger_joint"), jid(GRIPPER_PREFIX + "r_finger_joint")
        self.finger_qpos_adr = m.jnt_qposadr[[fl, fr]].copy()
        self.finger_limits = m.jnt_range[[fl, fr]].copy()
        self.finger_actuators = np.array(
            [
                mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, GRIPPER_PREFIX + "gripper_l_finger_joint"),
                mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, GRIPPER_PREFIX + "gripper_r_finger_joint"),
            ]
        )
        self.eef_site = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "eef"))
        self.grip_body = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "grip"))
        self.object_body = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object"))
        self.camera_id = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, config.camera.name))
        robot_root = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, ARM_PREFIX + "base"))
        gripper_root = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, GRIPPER_PREFIX + "gripper_base"))
        self.robot_bodies = _subtree(m, robot_root) - _subtree(m, self.object_body)
        self.gripper_bodies = _subtree(m, gripper_root) - _subtree(m, self.object_body)
        self.object_bodies = _subtree(m, self.object_body) if obj is not None else set()
        bodies = m.geom_bodyid
        self.object_geoms = np.array([g for g in range(m.ngeom) if bodies[g] in self.object_bodies], dtype=int)
        self.gripper_geoms = np.array([g for g in range(m.ngeom) if bodies[g] in self.gripper_bodies], dtype=int)
        self.robot_geoms = np.array([g for g in range(m.ngeom) if bodies[g] in self.robot_bodies], dtype=int)
        self.finger_pad_geoms = np.array(
            [
                mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, GRIPPER_PREFIX + "l_fingerpad_g0"),
                mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, GRIPPER_PREFIX + "r_fingerpad_g0"),
            ]
        )
        #: per geom: -1 not the grasped object, else SURFACE_CODE of its surface
        self.geom_surface = np.full(m.ngeom, -1, dtype=np.int8)
        if obj is not None:
            overrides: Mapping[str, str] = getattr(obj, "geom_surfaces", None) or {}
            for g in self.object_geoms:
                name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(g)) or ""
                self.geom_surface[g] = SURFACE_CODE[overrides.get(name, obj.surface)]
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self._default_appearance: dict[str, np.ndarray] = {
            "light_diffuse": m.light_diffuse.copy(),
            "light_pos": m.light_pos.copy(),
            "light_dir": m.light_dir.copy(),
            "light_specular": m.light_specular.copy(),
            "geom_rgba": m.geom_rgba.copy(),
            "mat_rgba": m.mat_rgba.copy(),
            "headlight_diffuse": m.vis.headlight.diffuse.copy(),
            "headlight_ambient": m.vis.headlight.ambient.copy(),
            "headlight_specular": m.vis.headlight.specular.copy(),
        }
        self.T_eef_obj_current: F64 = se3.identity()
        #: finger joint targets (left, right) the grasp holds; set by skilladapt.sim.grasp.set_grasp
        self.finger_target: F64 = np.zeros(2)
        self._pad_geometry()
        self.reset()

    # ---- geometry of the fingers -----------------------------------------------------------

    def _pad_geometry(self) -> None:
        """Inner pad faces (E y) at finger joint 0, and the pads' extent along E z."""
        m, d = self.model, self.scratch
        d.qpos[:] = m.qpos0
        d.qpos[self.finger_qpos_adr] = 0.0
        mujoco.mj_kinematics(m, d)
        T_world_eef = self._site_pose(d)
        faces, z_ranges = [], []
        for g in self.finger_pad_geoms:
            corners = _box_corners(d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3), m.geom_size[g])
            local = se3.transform_points(se3.inverse(T_world_eef), corners)
            faces.append(local[:, 1].min() if len(faces) == 0 else local[:, 1].max())
            z_ranges.append((local[:, 2].min(), local[:, 2].max()))
        #: y (in E) of the left pad's inner face and of the right pad's inner face at joint 0
        self.pad_face_y0 = np.array(faces)
        #: z range (in E) the pads cover
        self.pad_z_range = (max(z[0] for z in z_ranges), min(z[1] for z in z_ranges))

    def finger_qpos_for_half_width(self, half_width_m: float) -> F64:
        """Finger joint positions (left, right) that put the pad faces at ``±half_width_m`` (E y)."""
        h = float(half_width_m)
        return np.array([h - self.pad_face_y0[0], -h - self.pad_face_y0[1]])

    def half_width_range(self) -> tuple[float, float]:
        """Smallest and largest half-width the fingers can pinch."""
        lo = max(self.finger_limits[0, 0] + self.pad_face_y0[0], -(self.finger_limits[1, 1] + self.pad_face_y0[1]))
        hi = min(self.finger_limits[0, 1] + self.pad_face_y0[0], -(self.finger_limits[1, 0] + self.pad_face_y0[1]))
        return float(lo), float(hi)

    # ---- state -----------------------------------------------------------------------------

    def reset(self) -> None:
        """Home posture, zero velocity, time 0, actuators holding the home posture."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self.arm_qpos_adr] = np.clip(self.config.home_qpos, self.arm_limits[:, 0], self.arm_limits[:, 1])
        d.ctrl[self.arm_actuators] = d.qpos[self.arm_qpos_adr]
        d.qpos[self.finger_qpos_adr] = self.finger_target
        d.ctrl[self.finger_actuators] = self.finger_target
        mujoco.mj_forward(m, d)

    def forward(self) -> None:
        mujoco.mj_forward(self.model, self.data)

    def step(self, n: int = 1) -> None:
        """Advance the physics by ``n`` timesteps with the current controls."""
        mujoco.mj_step(self.model, self.data, nstep=int(n))

    @property
    def arm_qpos(self) -> F64:
        return self.data.qpos[self.arm_qpos_adr].copy()

    def set_arm_qpos(self, q: NDArray[np.float64], *, forward: bool = True) -> None:
        """Kinematically place the arm at ``q`` (zero velocity, actuators commanded to ``q``)."""
        d = self.data
        d.qpos[self.arm_qpos_adr] = q
        d.qvel[self.arm_dof_adr] = 0.0
        d.ctrl[self.arm_actuators] = q
        if forward:
            mujoco.mj_forward(self.model, d)

    # ---- poses -----------------------------------------------------------------------------

    def _site_pose(self, d: mujoco.MjData) -> F64:
        return se3.make(d.site_xmat[self.eef_site].reshape(3, 3), d.site_xpos[self.eef_site])

    def eef_pose(self) -> F64:
        """``T_world_eef`` of the live state."""
        return self._site_pose(self.data)

    def object_pose(self) -> F64:
        """``T_world_obj`` of the live state (the object body frame)."""
        if self.obj is None:
            raise InvalidInputError("this world has no grasped object (build_world(..., obj=None))")
        b = self.object_body
        return se3.make(self.data.xmat[b].reshape(3, 3), self.data.xpos[b])

    @property
    def T_world_ref(self) -> F64:
        return self.config.T_world_ref

    def set_grasp(self, T_eef_obj: NDArray[np.float64], *, validate: bool = True) -> None:
        """Shortcut for :func:`skilladapt.sim.grasp.set_grasp`."""
        from skilladapt.sim.grasp import set_grasp

        set_grasp(self, T_eef_obj, validate=validate)

    # ---- rendering ---------------------------------------------------------------------------

    def renderer(self, height: int, width: int) -> mujoco.Renderer:
        """A cached offscreen renderer of this model (one GL context per resolution)."""
        key = (int(height), int(width))
        r = self._renderers.get(key)
        if r is None:
            try:
                r = mujoco.Renderer(self.model, height=key[0], width=key[1])
            except mujoco.FatalError as exc:
                raise InvalidInputError(
                    f"cannot create an offscreen OpenGL context ({exc}); on a headless machine set "
                    "MUJOCO_GL=egl (or osmesa) before mujoco is first imported, e.g. import skilladapt.sim first"
                ) from exc
            self._renderers[key] = r
        return r

    def scene_option(self, *, see_through: bool = False) -> mujoco.MjvOption:
        """Render options: only visual groups, no sites; ``see_through`` hides transparent geoms."""
        opt = mujoco.MjvOption()
        opt.geomgroup[:] = 0
        for g in VISIBLE_GROUPS:
            opt.geomgroup[g] = 1
        if see_through:
            opt.geomgroup[TRANSPARENT_GROUP] = 0
        opt.sitegroup[:] = 0
        return opt

    def reset_appearance(self) -> None:
        m = self.model
        a = self._default_appearance
        m.light_diffuse[:] = a["light_diffuse"]
        m.light_pos[:] = a["light_pos"]
        m.light_dir[:] = a["light_dir"]
        m.light_specular[:] = a["light_specular"]
        m.geom_rgba[:] = a["geom_rgba"]
        m.mat_rgba[:] = a["mat_rgba"]
        m.vis.headlight.diffuse[:] = a["headlight_diffuse"]
        m.vis.headlight.ambient[:] = a["headlight_ambient"]
        m.vis.headlight.specular[:] = a["headlight_specular"]
        mujoco.mj_camlight(m, self.data)  # the renderer reads the lights' world poses from the data

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()

    def __enter__(self) -> SimWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _subtree(m: mujoco.MjModel, root: int) -> set[int]:
    if root < 0:
        return set()
    out = {root}
    for b in range(root + 1, m.nbody):
        if m.body_parentid[b] in out:
            out.add(b)
    return out


def _box_corners(pos: F64, R: F64, half: F64) -> F64:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    return pos + (signs * half) @ R.T


# --------------------------------------------------------------------------------------------
# lighting
# --------------------------------------------------------------------------------------------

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


def _add_lights(spec: mujoco.MjSpec, config: SceneConfig) -> None:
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


# --------------------------------------------------------------------------------------------
# composition
# --------------------------------------------------------------------------------------------


def _add_materials(spec: mujoco.MjSpec) -> None:
    spec.add_material(name="sa_matte", rgba=[0.8, 0.55, 0.3, 1.0], specular=0.1, shininess=0.1)
    spec.add_material(name="sa_metal", rgba=[0.75, 0.75, 0.78, 1.0], specular=1.0, shininess=0.9, reflectance=0.3)
    spec.add_material(name="sa_glass", rgba=[0.75, 0.85, 0.9, 0.35], specular=0.9, shininess=0.95)


def _add_environment(spec: mujoco.MjSpec, config: SceneConfig) -> None:
    wb = spec.worldbody
    H, W = config.camera.resolution
    spec.visual.global_.offwidth = max(640, int(W))
    spec.visual.global_.offheight = max(480, int(H))
    _add_lights(spec, config)
    wb.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3.0, 3.0, 0.05], rgba=list(config.floor_rgba))
    tx, ty = config.table_center
    hx, hy = config.table_half_size
    th = config.table_height
    wb.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=[tx, ty, th / 2.0],
        size=[hx, hy, th / 2.0],
        rgba=list(config.table_rgba),
        friction=[1.0, 0.005, 0.0001],
    )
    wb.add_site(name="table_top", pos=[tx, ty, th], size=[0.01, 0.01, 0.01], group=COLLISION_GROUP)
    bx, by, bz = config.robot_base_pos
    wb.add_geom(
        name="pedestal",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        pos=[bx, by, bz / 2.0],
        size=[0.12, bz / 2.0],
        rgba=[0.2, 0.2, 0.22, 1.0],
    )
    # plain static backdrop behind the workspace, opposite the camera (visual only)
    cam = config.camera
    T_cam = cam.T_world_cam_mujoco()
    view = -T_cam[:3, 2]
    centre = np.asarray(cam.lookat) + 1.1 * view / np.linalg.norm(view)
    R = T_cam[:3, :3]
    if config.backdrop not in BACKDROPS:
        raise InvalidInputError(f"SceneConfig.backdrop must be one of {BACKDROPS}; got {config.backdrop!r}")
    material = ""
    if config.backdrop == "cluttered":
        from skilladapt.sim.textures import add_rgb_texture, cluttered_backdrop

        add_rgb_texture(spec, "backdrop_tex", cluttered_backdrop(config.seed, config.backdrop_rgba))
        spec.add_material(name="backdrop_mat", textures=["", "backdrop_tex"], texrepeat=[1, 1])
        material = "backdrop_mat"
    if config.backdrop == "textured":
        rgb = np.asarray(config.backdrop_rgba[:3])
        spec.add_texture(
            name="backdrop_tex",
            type=mujoco.mjtTexture.mjTEXTURE_2D,
            builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
            width=512,
            height=512,
            rgb1=(rgb * 1.15).clip(0, 1).tolist(),
            rgb2=(rgb * 0.85).tolist(),
            mark=mujoco.mjtMark.mjMARK_RANDOM,
            random=0.08,
            markrgb=[0.15, 0.15, 0.18],
        )
        spec.add_material(name="backdrop_mat", textures=["", "backdrop_tex"], texrepeat=[6, 6])
        material = "backdrop_mat"
    wb.add_geom(
        name="backdrop",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=centre.tolist(),
        quat=se3.matrix_to_quat(R).tolist(),
        size=[3.0, 3.0, 0.01],
        rgba=[1.0, 1.0, 1.0, 1.0] if material else list(config.backdrop_rgba),
        material=material,
        contype=0,
        conaffinity=0,
    )
    wb.add_camera(name=cam.name, pos=list(cam.pos), quat=se3.matrix_to_quat(T_cam[:3, :3]).tolist(), fovy=cam.fovy)


def _prepare_robot(arm: mujoco.MjSpec, gripper: mujoco.MjSpec, config: SceneConfig) -> None:
    for act in list(arm.actuators):
        arm.delete(act)
    # collision bits: robot geoms contype 2 / conaffinity 1 touch the environment (default 1/1) but
    # not each other (no self-collision: the arm's coarse proxies overlap near the base)
    for g in list(arm.geoms) + list(gripper.geoms):
        if g.contype or g.conaffinity:
            g.group = COLLISION_GROUP
            g.contype, g.conaffinity = 2, 1
    for s in list(arm.sites) + list(gripper.sites):
        s.group = 5
    for cam in list(arm.cameras):
        arm.delete(cam)
    for b in list(arm.bodies) + list(gripper.bodies):
        b.gravcomp = 1.0
    for name, armature in zip(ARM_JOINTS, config.arm_armature, strict=True):
        arm.joint(name.removeprefix(ARM_PREFIX)).armature = armature
    # finger travel: let the pads meet at the centre (robosuite stops them 14 mm apart)
    lj, rj = gripper.joint("l_finger_joint"), gripper.joint("r_finger_joint")
    lj.range = [-0.0183, float(lj.range[1])]
    rj.range = [float(rj.range[0]), 0.0183]
    for act in gripper.actuators:
        if "l_finger" in act.name:
            act.ctrlrange = [-0.0183, float(act.ctrlrange[1])]
        else:
            act.ctrlrange = [float(act.ctrlrange[0]), 0.0183]


def build_world(
    config: SceneConfig | None = None,
    obj: ObjectModel | None = None,
    task: Task | None = None,
    *,
    task_layout: Any = None,
    T_eef_obj: NDArray[np.float64] | None = None,
) -> SimWorld:
    """Compose and compile the scene; returns the world at the home posture.

    ``obj`` is attached at ``T_eef_obj`` (default identity = the canonical grasp), fingers closed on
    it; ``task.add_fixtures(spec, task_layout or rng)`` is called before compile.
    """
    config = config or SceneConfig()
    if obj is not None:
        if not isinstance(obj, ObjectModel):
            raise InvalidInputError(
                f"obj must implement skilladapt.sim.scene.ObjectModel (name, surface, grasp_half_width_m, "
                f"grasp_slide_range_m, symmetry_axis, add_to_body); got {type(obj).__name__}"
            )
        if obj.surface not in SURFACES:
            raise InvalidInputError(f"object {obj.name!r}: surface must be one of {SURFACES}; got {obj.surface!r}")
    spec = mujoco.MjSpec()
    spec.modelname = "skilladapt_sawyer"
    spec.option.timestep = config.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.noslip_iterations = 0
    _add_materials(spec)
    _add_environment(spec, config)

    arm = assets.load_sawyer_spec(config.mesh_cell_m)
    gripper = assets.load_rethink_gripper_spec(config.mesh_cell_m)
    _prepare_robot(arm, gripper, config)
    hand_frame = arm.body("right_hand").add_frame()
    hand_frame.attach_body(gripper.body("gripper_base"), GRIPPER_PREFIX.removeprefix(ARM_PREFIX), "")
    mount = spec.worldbody.add_frame(pos=list(config.robot_base_pos))
    spec.attach(arm, prefix=ARM_PREFIX, frame=mount)
    # grip frame E: between the pads, at the height of the pad centres (gripper-base axes)
    gbase = spec.body(GRIPPER_PREFIX + "gripper_base")
    l_pad = spec.geom(GRIPPER_PREFIX + "l_fingerpad_g0")
    pad_z = float(
        spec.body(GRIPPER_PREFIX + "l_finger").pos[2] + spec.body(GRIPPER_PREFIX + "l_finger_tip").pos[2] + l_pad.pos[2]
    )
    grip = gbase.add_body(name="grip", pos=[0.0, 0.0, pad_z], gravcomp=1.0)
    grip.add_site(name="eef", size=[0.005, 0.005, 0.005], group=5)
    objb = grip.add_body(name="object", gravcomp=1.0)
    if obj is not None:
        add_assets = getattr(obj, "add_assets", None)
        if callable(add_assets):  # optional hook: the object's materials / textures
            add_assets(spec, textured=config.object_textures)
        obj.add_to_body(objb)
        for g in objb.find_all(mujoco.mjtObj.mjOBJ_GEOM):
            surf = (getattr(obj, "geom_surfaces", None) or {}).get(g.name, obj.surface)
            if surf not in SURFACES:
                raise InvalidInputError(f"object {obj.name!r} geom {g.name!r}: unknown surface {surf!r}")
            if surf == "transparent" and g.group in (0, 1, 2):
                g.group = TRANSPARENT_GROUP
        for b in [objb, *objb.find_all(mujoco.mjtObj.mjOBJ_BODY)]:
            b.gravcomp = 1.0
    else:
        objb.add_geom(
            name="object_placeholder",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[0.001, 0, 0],
            contype=0,
            conaffinity=0,
            group=COLLISION_GROUP,
            mass=1e-4,
        )
    # the grasp is a weld: no contacts between the grasped object and its own robot
    robot_body_names = [b.name for b in spec.body(ARM_PREFIX + "base").find_all(mujoco.mjtObj.mjOBJ_BODY)] + [
        ARM_PREFIX + "base"
    ]
    obj_names = [objb.name] + [b.name for b in objb.find_all(mujoco.mjtObj.mjOBJ_BODY)]
    for on in obj_names:
        for rn in robot_body_names:
            if rn not in obj_names and rn != "grip":
                spec.add_exclude(bodyname1=on, bodyname2=rn)

    for name, kp, tau in zip(ARM_JOINTS, config.arm_kp, config.arm_torque_limit, strict=True):
        act = spec.add_actuator(
            name="servo_" + name.removeprefix(ARM_PREFIX), target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT
        )
        act.set_to_position(kp=kp, dampratio=config.arm_damping_ratio)
        act.forcelimited = True
        act.forcerange = [-tau, tau]
        act.ctrllimited = False

    if task is not None:
        layout = task_layout if task_layout is not None else np.random.default_rng(config.seed)
        task.add_fixtures(spec, layout)

    try:
        model = spec.compile()
    except ValueError as exc:
        raise InvalidInputError(f"the scene did not compile: {exc}") from exc
    world = SimWorld(config, spec, model, obj, task)
    if obj is not None:
        world.set_grasp(se3.identity() if T_eef_obj is None else T_eef_obj)
    if task is not None and hasattr(task, "after_compile"):
        task.after_compile(world)
    return world

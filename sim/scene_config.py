"""What a scene is made of, apart from the object and the task (docs/design.md §4): the robot models'
names and render groups, the external camera (:class:`CameraConfig`), the arm's departures from a
perfect one (:class:`RobotRealism`) and :class:`SceneConfig`, which holds them with the lighting
(:class:`skilladapt.sim.lighting.LightingConfig`). Re-exported by :mod:`skilladapt.sim.scene`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.sim import assets
from skilladapt.sim.lighting import LightingConfig
from skilladapt.sim.rgb_sensor import RGBSensorModel
from skilladapt.types import F64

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
#: a field's metadata key: the field enters a config's fingerprint (the key of cached data and
#: models) only when it differs from its default, so that adding a switch whose default keeps
#: today's behaviour leaves every cache valid (``skilladapt.sim.learning.scene_fingerprint``)
FINGERPRINT_OMIT_DEFAULT = "fingerprint_omit_default"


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
    #: every camera draws its depth noise from its own seeded stream (:class:`skilladapt.sim.camera.SimCamera`);
    #: False: every camera in the scene draws it from one fixed stream whatever its seed, so that the
    #: empty-gripper and object collections share their depth noise sample for sample, as the clean rig
    #: did by mistake (ablations only). Left out of the scene's fingerprint while at its default.
    independent_depth_noise: bool = field(default=True, metadata={FINGERPRINT_OMIT_DEFAULT: True})
    table_rgba: tuple[float, float, float, float] = (0.45, 0.36, 0.28, 1.0)
    floor_rgba: tuple[float, float, float, float] = (0.3, 0.3, 0.32, 1.0)
    seed: int = 0
    #: the arm's departures from a perfect one (calibration, encoders, repeatability, slip, robot time)
    robot: RobotRealism = field(default_factory=RobotRealism)

    @property
    def T_world_ref(self) -> F64:
        return se3.check_rigid(np.array(self.reference_eef_pose, float), "SceneConfig.reference_eef_pose")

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

Where the parts live (this module re-exports them, so ``skilladapt.sim.scene`` keeps every name):
:mod:`skilladapt.sim.protocols` (:class:`ObjectModel`, :class:`Task`, surfaces),
:mod:`skilladapt.sim.scene_config` (robot names and render groups, :class:`CameraConfig`,
:class:`RobotRealism`, :class:`SceneConfig`), :mod:`skilladapt.sim.lighting` (:class:`LightingConfig`,
:class:`LightDraw`, :func:`light_values`, :func:`apply_lighting`, :func:`deployment_scene`),
:mod:`skilladapt.sim.world` (:class:`SimWorld`) and :mod:`skilladapt.sim.compose` (:func:`build_world`).
"""

from __future__ import annotations

from skilladapt.sim.compose import build_world
from skilladapt.sim.lighting import (
    LightDraw,
    LightingConfig,
    apply_lighting,
    colour_temperature_rgb,
    deployment_scene,
    light_values,
)
from skilladapt.sim.protocols import SURFACE_CODE, SURFACES, ObjectModel, Surface, Task
from skilladapt.sim.scene_config import (
    ARM_JOINTS,
    ARM_PREFIX,
    BACKDROPS,
    COLLISION_GROUP,
    GRIPPER_PREFIX,
    SAWYER_HOME_QPOS,
    SAWYER_PLANNED_JOINT_ACCEL,
    SAWYER_PLANNED_JOINT_SPEED,
    TRANSPARENT_GROUP,
    VISIBLE_GROUPS,
    CameraConfig,
    RobotRealism,
    SceneConfig,
    default_reference_pose,
)
from skilladapt.sim.world import SimWorld

__all__ = [
    "ARM_JOINTS",
    "ARM_PREFIX",
    "BACKDROPS",
    "COLLISION_GROUP",
    "GRIPPER_PREFIX",
    "SAWYER_HOME_QPOS",
    "SAWYER_PLANNED_JOINT_ACCEL",
    "SAWYER_PLANNED_JOINT_SPEED",
    "SURFACES",
    "SURFACE_CODE",
    "TRANSPARENT_GROUP",
    "VISIBLE_GROUPS",
    "CameraConfig",
    "LightDraw",
    "LightingConfig",
    "ObjectModel",
    "RobotRealism",
    "SceneConfig",
    "SimWorld",
    "Surface",
    "Task",
    "apply_lighting",
    "build_world",
    "colour_temperature_rgb",
    "default_reference_pose",
    "deployment_scene",
    "light_values",
]

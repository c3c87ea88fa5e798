"""Composing the scene in code (docs/design.md §4): :func:`build_world` builds a :class:`mujoco.MjSpec`
from robosuite's Sawyer and Rethink gripper (:mod:`skilladapt.sim.assets`), the table, backdrop,
camera and lights, the grasped object and the task's fixtures, swaps the arm's torque motors for
position servos and compiles it into a :class:`skilladapt.sim.world.SimWorld`. The frames and the
control scheme are described in :mod:`skilladapt.sim.scene`, which re-exports :func:`build_world`."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.sim import assets
from skilladapt.sim.lighting import add_lights
from skilladapt.sim.protocols import SURFACES, ObjectModel, Task
from skilladapt.sim.scene_config import (
    ARM_JOINTS,
    ARM_PREFIX,
    BACKDROPS,
    COLLISION_GROUP,
    GRIPPER_PREFIX,
    TRANSPARENT_GROUP,
    SceneConfig,
)
from skilladapt.sim.world import SimWorld


def _add_materials(spec: mujoco.MjSpec) -> None:
    spec.add_material(name="sa_matte", rgba=[0.8, 0.55, 0.3, 1.0], specular=0.1, shininess=0.1)
    spec.add_material(name="sa_metal", rgba=[0.75, 0.75, 0.78, 1.0], specular=1.0, shininess=0.9, reflectance=0.3)
    spec.add_material(name="sa_glass", rgba=[0.75, 0.85, 0.9, 0.35], specular=0.9, shininess=0.95)


def _add_environment(spec: mujoco.MjSpec, config: SceneConfig) -> None:
    wb = spec.worldbody
    H, W = config.camera.resolution
    spec.visual.global_.offwidth = max(640, int(W))
    spec.visual.global_.offheight = max(480, int(H))
    add_lights(spec, config)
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

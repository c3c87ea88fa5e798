"""The compiled scene (docs/design.md §4): :class:`SimWorld` holds the MuJoCo model and its state, the
indices the other sim modules need, the fingers' geometry, poses, renderers and appearance reset.
Built by :func:`skilladapt.sim.scene.build_world`; re-exported by :mod:`skilladapt.sim.scene`."""

from __future__ import annotations

from collections.abc import Mapping

import mujoco
import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.sim.protocols import SURFACE_CODE, ObjectModel, Task
from skilladapt.sim.scene_config import (
    ARM_JOINTS,
    ARM_PREFIX,
    GRIPPER_PREFIX,
    TRANSPARENT_GROUP,
    VISIBLE_GROUPS,
    SceneConfig,
)
from skilladapt.types import F64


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
        faces: list[float] = []
        z_ranges: list[tuple[float, float]] = []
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

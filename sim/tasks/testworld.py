"""A minimal world for the tasks without the arm: the gripper is a free body pulled by a mocap body.

The "hand" (a proxy of the Rethink gripper: palm, two fingers, a wrist stub; its frame is the grip
site E) has a free joint and is welded to a mocap body that follows the commanded EEF poses
(interpolated every physics step). The weld is a soft constraint, so the hand yields to contacts
like a compliant position-controlled arm. The tool is a rigid child of the hand at ``T_eef_obj``
(as in :func:`skilladapt.sim.scene.build_world`), gravity is compensated, and hand-tool contacts
cannot happen (parent-child). Fast (a few ms per simulated second): used by the tests and by
``python -m skilladapt.sim.tasks.evaluate --world mocap``.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.sim.objects import add_standard_materials
from skilladapt.sim.tasks.base import DEFAULT_FIXTURE_XYZ, Task, TaskResult
from skilladapt.types import F64

TABLE_HALF = (0.35, 0.45)
TABLE_CENTER = (0.72, 0.0)


class MocapWorld:
    """A table, the task's fixtures, and the hand + tool driven through a weld to a mocap body."""

    def __init__(
        self,
        task: Task,
        *,
        grasp: ArrayLike | None = None,
        T_world_fixture: ArrayLike | None = None,
        timestep: float = 0.002,
        control_dt: float | None = None,
        weld_solref: tuple[float, float] = (0.01, 1.0),
        camera: bool = True,
    ) -> None:
        self.task = task
        self.obj = task.obj
        self.control_dt = task.dt if control_dt is None else float(control_dt)
        n = round(self.control_dt / timestep)
        if n < 1 or abs(n * timestep - self.control_dt) > 1e-9:
            raise InvalidInputError(f"control_dt {self.control_dt} must be a multiple of timestep {timestep}")
        self.substeps = n
        spec = mujoco.MjSpec()
        spec.modelname = f"mocap_{task.name}"
        spec.option.timestep = timestep
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        spec.visual.global_.offwidth = 640
        spec.visual.global_.offheight = 480
        add_standard_materials(spec)
        wb = spec.worldbody
        top = DEFAULT_FIXTURE_XYZ[2]
        wb.add_light(name="key", pos=[0.6, -0.6, 2.4], dir=[0.0, 0.4, -1.0], diffuse=[0.7, 0.7, 0.7])
        wb.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3.0, 3.0, 0.05], rgba=[0.3, 0.3, 0.32, 1])
        wb.add_geom(
            name="table",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[*TABLE_CENTER, top / 2],
            size=[*TABLE_HALF, top / 2],
            rgba=[0.45, 0.36, 0.28, 1.0],
        )
        wb.add_site(name="table_top", pos=[*TABLE_CENTER, top], size=[0.01, 0.01, 0.01], group=3)
        if camera:
            fx, fy, _ = DEFAULT_FIXTURE_XYZ
            wb.add_camera(
                name="external",
                pos=[fx + 0.05, fy - 0.62, top + 0.32],
                xyaxes=[1.0, 0.0, 0.0, 0.0, 0.45, 0.9],
                fovy=45.0,
            )
        mocap = wb.add_body(name="target", mocap=True)
        mocap.add_site(name="target_site", size=[0.004, 0.004, 0.004], group=5)
        hand = wb.add_body(name="grip", gravcomp=1.0)
        hand.add_freejoint()
        self._add_gripper_proxy(hand, self.obj.grasp_half_width_m)
        objb = hand.add_body(name="object", gravcomp=1.0)
        self.obj.add_to_body(objb, spec)
        eq = spec.add_equality()
        eq.type = mujoco.mjtEq.mjEQ_WELD
        eq.objtype = mujoco.mjtObj.mjOBJ_BODY
        eq.name1 = "grip"
        eq.name2 = "target"
        eq.data[:] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
        eq.solref = list(weld_solref)
        task.add_fixtures(spec, task.nominal_T_world_fixture if T_world_fixture is None else T_world_fixture)
        self.spec = spec
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.hand_body = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "grip"))
        self.object_body = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object"))
        self.mocap_id = int(m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "target")])
        self.hand_qpos_adr = int(m.jnt_qposadr[m.body_jntadr[self.hand_body]])
        self.hand_dof_adr = int(m.jnt_dofadr[m.body_jntadr[self.hand_body]])
        self._renderer: mujoco.Renderer | None = None
        self.set_grasp(task.skill_grasp if grasp is None else grasp)

    @staticmethod
    def _add_gripper_proxy(hand: mujoco.MjsBody, half_width: float) -> None:
        """Boxes the size of the Rethink gripper's pads, fingers and palm (E frame: z approach, y closing)."""
        col = [0.15, 0.15, 0.17, 1.0]
        for side in (1.0, -1.0):
            hand.add_geom(
                name=f"finger_{'l' if side > 0 else 'r'}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[0.008, 0.005, 0.035],
                pos=[0.0, side * (half_width + 0.005), -0.018],
                rgba=col,
                contype=2,
                conaffinity=1,
                density=2000.0,
                group=1,
            )
        hand.add_geom(
            name="palm",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[0.029, 0.05],
            pos=[0.0, 0.0, -0.062],
            quat=[np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0],
            rgba=col,
            contype=2,
            conaffinity=1,
            density=500.0,
            group=1,
        )
        hand.add_geom(
            name="wrist",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[0.04, 0.04],
            pos=[0.0, 0.0, -0.13],
            rgba=[0.6, 0.1, 0.1, 1.0],
            contype=2,
            conaffinity=1,
            density=300.0,
            group=1,
        )

    # ---- state --------------------------------------------------------------------------------
    def set_grasp(self, T_eef_obj: ArrayLike) -> None:
        """Attach the tool at ``T_eef_obj`` (the tool body's pose in the hand)."""
        T = se3.check_rigid(T_eef_obj, "T_eef_obj")
        quat, pos = se3.to_quat_xyz(T)
        self.model.body_pos[self.object_body] = pos
        self.model.body_quat[self.object_body] = quat
        self.grasp = T.copy()
        mujoco.mj_forward(self.model, self.data)

    def place_fixture(self, T_world_fixture: ArrayLike) -> None:
        self.task.place_fixture(self.model, self.data, se3.check_rigid(T_world_fixture, "T_world_fixture"))

    def reset(self, T_world_eef: ArrayLike) -> None:
        """Time 0, everything at rest, the hand (and the mocap target) at ``T_world_eef``."""
        T = se3.check_rigid(T_world_eef, "T_world_eef")
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        quat, pos = se3.to_quat_xyz(T)
        d.qpos[self.hand_qpos_adr : self.hand_qpos_adr + 7] = [*pos, *quat]
        d.mocap_pos[self.mocap_id] = pos
        d.mocap_quat[self.mocap_id] = quat
        self.task.reset(m, d)
        mujoco.mj_forward(m, d)

    def eef_pose(self) -> F64:
        return se3.make(self.data.xmat[self.hand_body].reshape(3, 3), self.data.xpos[self.hand_body])

    def tool_pose(self) -> F64:
        return se3.make(self.data.xmat[self.object_body].reshape(3, 3), self.data.xpos[self.object_body])

    # ---- running ------------------------------------------------------------------------------
    def run(
        self,
        T_world_eef: ArrayLike,
        *,
        frames: list[np.ndarray] | None = None,
        frame_every: int = 5,
        size: tuple[int, int] = (240, 320),
    ) -> TaskResult:
        """Command the EEF poses ``(N, 4, 4)`` (one per control step) from rest at the first one; returns
        the task's verdict. With ``frames`` a list, appends RGB frames of the external camera."""
        poses = se3.check_rigid(T_world_eef, "T_world_eef", batch=True)
        if poses.ndim != 3 or len(poses) < 2:
            raise InvalidInputError(f"T_world_eef must be (N, 4, 4) with N >= 2; got {poses.shape}")
        m, d = self.model, self.data
        self.reset(poses[0])
        mon = self.task.monitor(m)
        s = np.arange(1, self.substeps + 1) / self.substeps
        for i in range(1, len(poses)):
            sub = se3.interpolate(poses[i - 1], poses[i], s)
            quats, pos = se3.to_quat_xyz(sub)
            for j in range(self.substeps):
                d.mocap_pos[self.mocap_id] = pos[j]
                d.mocap_quat[self.mocap_id] = quats[j]
                mujoco.mj_step(m, d)
            mon.update(d)
            if frames is not None and (i % frame_every == 0 or i == len(poses) - 1):
                frames.append(self.render(*size))
        return mon.result(d)

    def render(self, height: int = 240, width: int = 320) -> np.ndarray:
        if self._renderer is None or (self._renderer.height, self._renderer.width) != (height, width):
            if self._renderer is not None:
                self._renderer.close()
            self._renderer = mujoco.Renderer(self.model, height=height, width=width)
        self._renderer.update_scene(self.data, camera="external")
        return self._renderer.render().copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

"""Ground truth, for evaluation only (docs/design.md §3, §5). The method never uses this module.

:class:`Oracle` knows the true object and EEF poses, the true corrective transform between two
grasps, perfect segmentation masks, the camera's intrinsics and extrinsics (what the ICP-style
baselines are given, as the paper gave them calibration) and point clouds.
:class:`OracleAligner` is the "oracle C" ceiling: it returns the exact alignment with no motion.

Camera conventions here are OpenCV's (x right, y down, z forward, pixel (u, v) = (column, row),
pixel centres at integer coordinates): ``K = [[f, 0, (W-1)/2], [0, f, (H-1)/2], [0, 0, 1]]`` with
``f = (H/2) / tan(fovy/2)``, and ``T_world_cam`` maps camera-frame points to the world.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from skilladapt.adaptation.aligner import Alignment
from skilladapt.geometry import se3
from skilladapt.geometry.correction import corrective_from_grasps
from skilladapt.protocols import Camera, Robot
from skilladapt.sim.camera import SimCamera
from skilladapt.sim.grasp import get_grasp
from skilladapt.sim.scene import SimWorld
from skilladapt.types import F64

_MJ_TO_CV = np.diag([1.0, -1.0, -1.0, 1.0])


def intrinsics(fovy_deg: float, resolution: tuple[int, int]) -> F64:
    """Pinhole ``K`` (OpenCV convention) of a MuJoCo camera with vertical field of view ``fovy_deg``."""
    H, W = resolution
    f = 0.5 * H / np.tan(np.radians(fovy_deg) / 2.0)
    return np.array([[f, 0.0, (W - 1) / 2.0], [0.0, f, (H - 1) / 2.0], [0.0, 0.0, 1.0]])


def depth_to_points(depth: NDArray[np.floating], K: F64, mask: NDArray[np.bool_] | None = None) -> F64:
    """Back-project a depth image (0 = no return) to camera-frame points (N, 3) (OpenCV frame)."""
    z = np.asarray(depth, dtype=np.float64)
    keep = z > 0
    if mask is not None:
        keep &= np.asarray(mask, bool)
    v, u = np.nonzero(keep)
    zz = z[v, u]
    x = (u - K[0, 2]) * zz / K[0, 0]
    y = (v - K[1, 2]) * zz / K[1, 1]
    return np.stack([x, y, zz], axis=1)


class Oracle:
    """Ground truth about ``world`` (and, for images, about ``camera``'s resolution)."""

    def __init__(self, world: SimWorld, camera: SimCamera | None = None) -> None:
        self.world = world
        self.camera = camera or SimCamera(world, "rgb")

    # ---- poses -----------------------------------------------------------------------------

    def T_world_eef(self) -> F64:
        return self.world.eef_pose()

    def T_world_obj(self) -> F64:
        return self.world.object_pose()

    def T_eef_obj(self) -> F64:
        return get_grasp(self.world)

    @staticmethod
    def corrective_transform(S_eef_obj: NDArray[np.float64], D_eef_obj: NDArray[np.float64]) -> F64:
        """True ``C = S · D⁻¹`` for skill grasp S and deployment grasp D."""
        return corrective_from_grasps(S_eef_obj, D_eef_obj)

    def true_alignment(self, R_eef_obj: NDArray[np.float64]) -> F64:
        """``X = R_eef_obj · T_eef_obj⁻¹`` for the grasp held now."""
        return se3.check_rigid(R_eef_obj, "R_eef_obj") @ se3.inverse(self.T_eef_obj())

    # ---- camera ----------------------------------------------------------------------------

    @property
    def resolution(self) -> tuple[int, int]:
        return self.camera.resolution

    def K(self) -> F64:
        m = self.world.model
        return intrinsics(float(m.cam_fovy[self.world.camera_id]), self.resolution)

    def T_world_cam(self) -> F64:
        """Camera pose in the world, OpenCV axes (z along the optical axis, y down)."""
        d, c = self.world.data, self.world.camera_id
        T_mj = se3.make(d.cam_xmat[c].reshape(3, 3), d.cam_xpos[c])
        return T_mj @ _MJ_TO_CV

    def project(self, p_world: NDArray[np.float64]) -> F64:
        """Pixel coordinates (u, v) of world points (N, 3) or (3,)."""
        p_cam = se3.transform_points(se3.inverse(self.T_world_cam()), np.atleast_2d(p_world))
        uvw = p_cam @ self.K().T
        uv = uvw[:, :2] / uvw[:, 2:3]
        return uv[0] if np.ndim(p_world) == 1 else uv

    def masks(self) -> dict[str, NDArray[np.bool_]]:
        """Perfect masks at the camera's resolution: ``object``, ``eef`` (gripper incl. fingers),
        ``robot`` (whole arm incl. the gripper)."""
        ids = self.camera.render_segmentation()
        w = self.world

        def mask(geoms: NDArray[np.int_]) -> NDArray[np.bool_]:
            lut = np.zeros(w.model.ngeom + 1, dtype=bool)
            lut[geoms] = True
            return lut[ids]  # -1 indexes the trailing False

        return {"object": mask(w.object_geoms), "eef": mask(w.gripper_geoms), "robot": mask(w.robot_geoms)}

    def true_depth(self) -> NDArray[np.float32]:
        return self.camera.render_depth_true()

    def point_cloud(
        self,
        depth: NDArray[np.floating] | None = None,
        mask: NDArray[np.bool_] | str | None = "object",
        frame: str = "world",
    ) -> F64:
        """Points (N, 3) from ``depth`` (default: the true depth) inside ``mask`` (a mask or the name
        of one of :meth:`masks`), in the ``world`` or ``camera`` (OpenCV) frame."""
        z = self.true_depth() if depth is None else depth
        if isinstance(mask, str):
            mask = self.masks()[mask]
        pts = depth_to_points(z, self.K(), mask)
        if frame == "camera":
            return pts
        if frame != "world":
            raise ValueError(f"frame must be 'world' or 'camera'; got {frame!r}")
        return se3.transform_points(self.T_world_cam(), pts)


class OracleAligner:
    """The "oracle C" ceiling: the exact ``X = R_eef_obj · T_eef_obj_now⁻¹``, without moving."""

    def __init__(self, world: SimWorld, R_eef_obj: NDArray[np.float64]) -> None:
        self.world = world
        self.R_eef_obj = se3.check_rigid(R_eef_obj, "R_eef_obj")

    def align(self, robot: Robot, camera: Camera) -> Alignment:
        X = self.R_eef_obj @ se3.inverse(get_grasp(self.world))
        return Alignment(X, 1.0, {"aligner": "oracle", "confidence_model": "none (ground truth)"})

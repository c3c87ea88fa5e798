"""A synthetic rig for the learning tests: a kinematic robot and a pinhole camera rendering boxes.

* :class:`SyntheticRobot` implements :class:`skilladapt.protocols.Robot`: the EEF pose is
  integrated on a simulated clock; ``move_eef_to`` arrives exactly (after a duration set by speed
  limits), ``servo_eef`` moves towards its target at most ``v_max·dt`` / ``w_max·dt`` per cycle.
* :class:`SyntheticCamera` implements :class:`skilladapt.protocols.Camera`: a fixed pinhole camera
  renders a "gripper" (palm + two fingers + wrist) at ``T_world_eef`` and a hammer-like object of
  coloured boxes at ``T_world_eef · T_eef_obj`` over a static textured background, with the
  painter's algorithm (faces sorted by depth, back faces culled), Lambertian shading and sensor
  noise. Depth is exact per pixel (plane equation of each face). A few milliseconds per frame.

The rig knows the truth (grasp, masks); the method under test must only use the protocols.
Frames follow docs/CONTRACTS.md: E has z = approach, y = finger closing, x = y × z.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from skilladapt.errors import UnreachablePoseError
from skilladapt.geometry import se3
from skilladapt.protocols import Frame

# --------------------------------------------------------------------------------------------
# geometry
# --------------------------------------------------------------------------------------------

_BOX_FACES = (  # corner indices of the 6 faces, counter-clockwise seen from outside
    (0, 2, 3, 1),  # -x
    (4, 5, 7, 6),  # +x
    (0, 1, 5, 4),  # -y
    (2, 6, 7, 3),  # +y
    (0, 4, 6, 2),  # -z
    (1, 3, 7, 5),  # +z
)
_FACE_NORMALS = np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]], float)


@dataclass(frozen=True)
class Box:
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    colours: tuple[tuple[int, int, int], ...]  # one per face (6) or one for all

    def corners(self) -> np.ndarray:
        lo, hi = np.array(self.lo), np.array(self.hi)
        c = [[(hi if i & 4 else lo)[0], (hi if i & 2 else lo)[1], (hi if i & 1 else lo)[2]] for i in range(8)]
        return np.array(c, float)


GRIPPER_BOXES = (
    Box((-0.02, -0.045, -0.065), (0.02, 0.045, -0.035), ((90, 90, 95),)),  # palm
    Box((-0.012, 0.014, -0.035), (0.012, 0.026, 0.012), ((60, 60, 70),)),  # finger +y
    Box((-0.012, -0.026, -0.035), (0.012, -0.014, 0.012), ((60, 60, 70),)),  # finger -y
    Box((-0.025, -0.025, -0.14), (0.025, 0.025, -0.065), ((120, 120, 128),)),  # wrist
)

HAMMER_BOXES = (
    Box(  # handle along x, through the fingers
        (-0.07, -0.011, -0.011),
        (0.10, 0.011, 0.011),
        ((200, 120, 40), (180, 100, 30), (230, 170, 60), (150, 80, 20), (210, 140, 50), (240, 190, 90)),
    ),
    Box(  # head, asymmetric in z
        (0.10, -0.016, -0.05),
        (0.135, 0.016, 0.03),
        ((40, 60, 200), (30, 40, 170), (60, 160, 220), (20, 30, 120), (90, 200, 90), (200, 60, 160)),
    ),
    Box(  # a claw sticking out sideways (makes the roll about the handle visible)
        (0.105, 0.016, -0.045),
        (0.13, 0.055, -0.02),
        ((240, 240, 60), (220, 220, 40), (250, 250, 120), (180, 180, 30), (230, 230, 80), (250, 250, 150)),
    ),
    Box(  # a knob at the butt so x is not symmetric
        (-0.09, -0.015, -0.015),
        (-0.07, 0.015, 0.02),
        ((220, 40, 40),),
    ),
)


def _look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """T_world_cam with camera z towards target, y down in the image."""
    z = target - eye
    z = z / np.linalg.norm(z)
    x = np.cross(z, up)
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    return se3.make(np.stack([x, y, z], axis=1), eye)


#: Default reference pose: EEF 0.55 m in front of the camera, viewed obliquely so that every DoF
#: changes the image.
DEFAULT_R_WORLD_EEF = se3.make(se3.euler_xyz_to_matrix(np.deg2rad([-70.0, 15.0, 10.0])), np.array([0.0, 0.0, 0.3]))


class SyntheticScene:
    """Static world: camera pose, background texture, what is attached to the EEF."""

    def __init__(
        self,
        resolution: tuple[int, int] = (96, 96),
        focal_px: float | None = None,
        seed: int = 0,
        T_eef_obj: np.ndarray | None = None,
        with_object: bool = True,
    ) -> None:
        H, W = resolution
        self.resolution = (int(H), int(W))
        f = focal_px if focal_px is not None else 1.25 * W
        self.K = np.array([[f, 0, W / 2.0], [0, f, H / 2.0], [0, 0, 1.0]])
        ref = DEFAULT_R_WORLD_EEF[:3, 3]
        eye = ref + np.array([0.0, -0.42, 0.10])
        self.T_world_cam = _look_at(eye, ref + np.array([0.03, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))
        self.T_cam_world = se3.inverse(self.T_world_cam)
        rng = np.random.default_rng(seed)
        bg = rng.uniform(0, 255, (H // 4 + 1, W // 4 + 1, 3)).astype(np.float32)
        bg = cv2.resize(bg, (W, H), interpolation=cv2.INTER_CUBIC)
        bg = cv2.GaussianBlur(bg, (0, 0), 1.0)
        self.background = np.clip(0.6 * bg + 40, 0, 255).astype(np.uint8)
        self.background_depth = np.full((H, W), 1.2, np.float32)
        self.T_eef_obj = np.eye(4) if T_eef_obj is None else np.array(T_eef_obj, float)
        self.with_object = with_object
        self.light = np.array([0.3, -0.8, 0.5]) / np.linalg.norm([0.3, -0.8, 0.5])
        self.noise_std = 2.0
        self.rng = np.random.default_rng(seed + 1)
        u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
        self._rays = np.stack([(u - self.K[0, 2]) / f, (v - self.K[1, 2]) / f, np.ones_like(u)], axis=-1)

    def render(self, T_world_eef: np.ndarray, noise: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rgb uint8 HxWx3, depth float32 HxW, labels uint8 HxW: 0 background, 1 EEF, 2 object)."""
        H, W = self.resolution
        rgb = self.background.astype(np.float32).copy()
        depth = self.background_depth.copy()
        labels = np.zeros((H, W), np.uint8)
        faces: list[tuple[float, np.ndarray, np.ndarray, np.ndarray, int]] = []
        T_cam_eef = self.T_cam_world @ T_world_eef
        parts: list[tuple[np.ndarray, tuple[Box, ...], int]] = [(T_cam_eef, GRIPPER_BOXES, 1)]
        if self.with_object:
            parts.append((T_cam_eef @ self.T_eef_obj, HAMMER_BOXES, 2))
        for T_cam_part, boxes, label in parts:
            R, t = T_cam_part[:3, :3], T_cam_part[:3, 3]
            for box in boxes:
                P = box.corners() @ R.T + t
                for fi, idx in enumerate(_BOX_FACES):
                    n = R @ _FACE_NORMALS[fi]
                    quad = P[list(idx)]
                    centre = quad.mean(axis=0)
                    if np.dot(n, centre) >= 0 or (quad[:, 2] < 0.05).any():
                        continue  # back face or behind the camera
                    col = np.array(box.colours[fi % len(box.colours)], float)
                    shade = 0.55 + 0.45 * max(0.0, float(-np.dot(n, self.light)))
                    faces.append((float(np.linalg.norm(centre)), quad, n, col * shade, label))
        faces.sort(key=lambda f: -f[0])
        for _, quad, n, col, label in faces:
            uv = quad @ self.K.T
            uv = uv[:, :2] / uv[:, 2:3]
            mask = np.zeros((H, W), np.uint8)
            cv2.fillConvexPoly(mask, np.round(uv * 16).astype(np.int32), 1, lineType=cv2.LINE_8, shift=4)
            m = mask.astype(bool)
            if not m.any():
                continue
            rgb[m] = col
            d = float(np.dot(n, quad[0]))
            denom = self._rays[m] @ n
            depth[m] = np.where(np.abs(denom) > 1e-9, d / np.where(np.abs(denom) > 1e-9, denom, 1.0), 0.0)
            labels[m] = label
        if noise and self.noise_std > 0:
            rgb = rgb + self.rng.normal(0.0, self.noise_std, rgb.shape)
        return np.clip(rgb, 0, 255).astype(np.uint8), depth.astype(np.float32), labels


class SyntheticRobot:
    """Kinematic EEF on a simulated clock (implements :class:`skilladapt.protocols.Robot`)."""

    def __init__(
        self,
        T_world_eef: np.ndarray | None = None,
        control_dt: float = 0.02,
        v_max: float = 0.25,
        w_max: float = 1.5,
        workspace_radius: float = 0.5,
    ) -> None:
        self.T = (DEFAULT_R_WORLD_EEF if T_world_eef is None else np.asarray(T_world_eef, float)).copy()
        self._dt = control_dt
        self._t = 0.0
        self.v_max, self.w_max = v_max, w_max
        self.centre = self.T[:3, 3].copy()
        self.workspace_radius = workspace_radius
        self.servo_commands: list[np.ndarray] = []
        self.n_moves = 0

    @property
    def control_dt(self) -> float:
        return self._dt

    def now(self) -> float:
        return self._t

    def eef_pose(self) -> np.ndarray:
        return self.T.copy()

    def _check(self, T: np.ndarray) -> np.ndarray:
        T = se3.check_rigid(T, "T_world_eef")
        if np.linalg.norm(T[:3, 3] - self.centre) > self.workspace_radius:
            raise UnreachablePoseError(f"pose {T[:3, 3]} is outside the synthetic workspace")
        return T

    def move_eef_to(self, T_world_eef: np.ndarray, *, max_duration_s: float | None = None) -> None:
        T = self._check(T_world_eef)
        dist = float(np.linalg.norm(T[:3, 3] - self.T[:3, 3]))
        ang = float(se3.geodesic_angle(self.T[:3, :3].T @ T[:3, :3]))
        steps = max(1, int(np.ceil(max(dist / self.v_max, ang / self.w_max) / self._dt)))
        if max_duration_s is not None:
            steps = min(steps, max(1, int(np.ceil(max_duration_s / self._dt))))
        self._t += steps * self._dt
        self.T = T.copy()
        self.n_moves += 1

    def servo_eef(self, T_world_eef_target: np.ndarray) -> None:
        T = self._check(T_world_eef_target)
        self.servo_commands.append(T.copy())
        d = se3.inverse(self.T) @ T
        dt = d[:3, 3]
        rv = se3.so3_log(d[:3, :3])
        s = min(
            1.0,
            self.v_max * self._dt / max(np.linalg.norm(dt), 1e-12),
            self.w_max * self._dt / max(np.linalg.norm(rv), 1e-12),
        )
        self.T = se3.interpolate(self.T, T, np.array(s))
        self._t += self._dt


class SyntheticCamera:
    """Fixed pinhole camera over a :class:`SyntheticScene` (implements the Camera protocol).

    ``interrupt_after``: raise KeyboardInterrupt on that capture (tests of resumable collection).
    """

    def __init__(
        self,
        robot: SyntheticRobot,
        scene: SyntheticScene,
        modality: str = "rgb",
        interrupt_after: int | None = None,
    ) -> None:
        self.robot = robot
        self.scene = scene
        self.modality = modality
        self.interrupt_after = interrupt_after
        self.n_captures = 0
        self.last_labels: np.ndarray | None = None

    @property
    def resolution(self) -> tuple[int, int]:
        return self.scene.resolution

    def capture(self) -> Frame:
        self.n_captures += 1
        if self.interrupt_after is not None and self.n_captures > self.interrupt_after:
            raise KeyboardInterrupt("synthetic interruption")
        rgb, depth, labels = self.scene.render(self.robot.eef_pose())
        self.last_labels = labels
        return Frame(
            rgb=rgb if self.modality in ("rgb", "rgbd") else None,
            depth=depth if self.modality in ("depth", "rgbd") else None,
            timestamp=self.robot.now(),
        )

    def true_masks(self, T_world_eef: np.ndarray | None = None) -> np.ndarray:
        """Ground-truth labels at a pose (default: the robot's current pose). Evaluation only."""
        T = self.robot.eef_pose() if T_world_eef is None else T_world_eef
        return self.scene.render(T, noise=False)[2]


def make_rig(
    resolution: tuple[int, int] = (96, 96),
    T_eef_obj: np.ndarray | None = None,
    with_object: bool = True,
    modality: str = "rgb",
    seed: int = 0,
    interrupt_after: int | None = None,
) -> tuple[SyntheticRobot, SyntheticCamera]:
    robot = SyntheticRobot()
    scene = SyntheticScene(resolution, seed=seed, T_eef_obj=T_eef_obj, with_object=with_object)
    return robot, SyntheticCamera(robot, scene, modality=modality, interrupt_after=interrupt_after)

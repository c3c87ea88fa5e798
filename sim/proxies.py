"""Ground-truth walls: the simulated robot and camera as the method may see them.

:class:`ProtocolRobot` and :class:`ProtocolCamera` wrap a :class:`~skilladapt.sim.robot.SimRobot` and
a :class:`~skilladapt.sim.camera.SimCamera` and expose exactly the members of the
:class:`skilladapt.protocols.Robot` / :class:`~skilladapt.protocols.Camera` protocols (plus the
robot's ``teleport_eef_to``, the kinematic move the simulated collection passes as its ``move``).
Nothing else gets through: no ``world``, no ``true_eef_pose``, no ``render_segmentation`` or
``render_depth_true``, no ``ik``; there is no ``__getattr__`` forwarding, and the wrapped object sits
in a slot the public API never names. The learned path (collection, segmentation, training,
calibration, servoing) receives the rig through these, so reading simulator ground truth there is an
:class:`AttributeError`, not a silent leak. (Python cannot make an object truly opaque; this is a
wall against accidental use, which a test checks, not against deliberate introspection.)
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import InvalidInputError
from skilladapt.protocols import Camera, Frame, Robot
from skilladapt.types import F64

#: the only public members of each proxy
ROBOT_MEMBERS = ("control_dt", "now", "eef_pose", "move_eef_to", "servo_eef", "teleport_eef_to")
CAMERA_MEMBERS = ("resolution", "capture")


class ProtocolRobot:
    """A :class:`skilladapt.protocols.Robot` that forwards only the protocol (and ``teleport_eef_to``)."""

    __slots__ = ("__robot",)
    __robot: Robot

    def __init__(self, robot: Any) -> None:
        if isinstance(robot, ProtocolRobot):
            robot = robot.__robot
        if not isinstance(robot, Robot):
            raise InvalidInputError(
                f"ProtocolRobot wraps a skilladapt.protocols.Robot (control_dt, now, eef_pose, move_eef_to, "
                f"servo_eef); got {type(robot).__name__}"
            )
        self.__robot = robot

    @property
    def control_dt(self) -> float:
        return float(self.__robot.control_dt)

    def now(self) -> float:
        return float(self.__robot.now())

    def eef_pose(self) -> F64:
        return np.array(self.__robot.eef_pose(), dtype=np.float64)

    def move_eef_to(self, T_world_eef: NDArray[np.float64], *, max_duration_s: float | None = None) -> None:
        self.__robot.move_eef_to(T_world_eef, max_duration_s=max_duration_s)

    def servo_eef(self, T_world_eef_target: NDArray[np.float64]) -> None:
        self.__robot.servo_eef(T_world_eef_target)

    def teleport_eef_to(self, T_world_eef: NDArray[np.float64]) -> None:
        """The simulator's kinematic move (what the collection passes as ``move``); returns nothing
        (the joint positions are not part of the protocol)."""
        teleport = getattr(self.__robot, "teleport_eef_to", None)
        if teleport is None:
            raise InvalidInputError(f"{type(self.__robot).__name__} has no kinematic teleport_eef_to")
        teleport(T_world_eef)

    def __repr__(self) -> str:
        return "ProtocolRobot(<Robot protocol only>)"


class ProtocolCamera:
    """A :class:`skilladapt.protocols.Camera` that forwards only ``resolution`` and ``capture()``."""

    __slots__ = ("__camera",)
    __camera: Camera

    def __init__(self, camera: Any) -> None:
        if isinstance(camera, ProtocolCamera):
            camera = camera.__camera
        if not isinstance(camera, Camera):
            raise InvalidInputError(
                f"ProtocolCamera wraps a skilladapt.protocols.Camera (resolution, capture); got {type(camera).__name__}"
            )
        self.__camera = camera

    @property
    def resolution(self) -> tuple[int, int]:
        H, W = self.__camera.resolution
        return (int(H), int(W))

    def capture(self) -> Frame:
        return self.__camera.capture()

    def __repr__(self) -> str:
        return "ProtocolCamera(<Camera protocol only>)"


def protocol_rig(robot: Any, camera: Any) -> tuple[ProtocolRobot, ProtocolCamera]:
    """Both walls at once: ``(ProtocolRobot(robot), ProtocolCamera(camera))``."""
    return ProtocolRobot(robot), ProtocolCamera(camera)

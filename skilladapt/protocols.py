"""What a real rig implements: a robot that moves its end-effector and one fixed camera.

The method talks to the world only through these two protocols, so the same code runs on the
MuJoCo simulation (``skilladapt.sim``) and on a real robot. Poses are 4x4 float64 homogeneous
matrices named by their frames (``T_world_eef`` = pose of the EEF frame in the world frame).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Frame:
    """One capture of the external camera.

    ``rgb``: (H, W, 3) uint8, or None when the camera has no colour stream.
    ``depth``: (H, W) float32 metric depth along the optical axis, 0.0 where the sensor
    returned nothing (as real time-of-flight cameras report it), or None without depth.
    ``timestamp``: seconds on the robot's clock (:meth:`Robot.now`).
    """

    rgb: NDArray[np.uint8] | None
    depth: NDArray[np.float32] | None
    timestamp: float = 0.0
    meta: dict[str, object] = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of whichever stream is present."""
        if self.rgb is not None:
            return (int(self.rgb.shape[0]), int(self.rgb.shape[1]))
        if self.depth is not None:
            return (int(self.depth.shape[0]), int(self.depth.shape[1]))
        raise ValueError("Frame has neither rgb nor depth")


@runtime_checkable
class Robot(Protocol):
    """An arm whose end-effector can be commanded in Cartesian space."""

    @property
    def control_dt(self) -> float:
        """Seconds between two :meth:`servo_eef` cycles."""
        ...

    def now(self) -> float:
        """The robot's clock in seconds (simulated time in the simulator)."""
        ...

    def eef_pose(self) -> NDArray[np.float64]:
        """Measured ``T_world_eef`` (4x4)."""
        ...

    def move_eef_to(self, T_world_eef: NDArray[np.float64], *, max_duration_s: float | None = None) -> None:
        """Move to a pose and return when it is reached (blocking, interpolated).

        Raises :class:`skilladapt.errors.UnreachablePoseError` when the pose cannot be reached.
        """
        ...

    def servo_eef(self, T_world_eef_target: NDArray[np.float64]) -> None:
        """Run one control cycle (``control_dt``) towards a target pose (streaming commands)."""
        ...


@runtime_checkable
class Camera(Protocol):
    """One fixed, uncalibrated external camera."""

    @property
    def resolution(self) -> tuple[int, int]:
        """(H, W) of every frame it returns."""
        ...

    def capture(self) -> Frame:
        """Capture one frame (RGB and/or depth, as the camera provides)."""
        ...

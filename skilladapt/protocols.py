"""What a real rig implements: a robot that moves its end-effector and one fixed camera.

The method talks to the world only through these two protocols, so the same code runs on the
MuJoCo simulation (``skilladapt.sim``) and on a real robot. Poses are 4x4 float64 homogeneous
matrices named by their frames (``T_world_eef`` = pose of the EEF frame in the world frame).

Beside :class:`Frame` lives its validation: :data:`MODALITIES` (which streams a model eats),
:func:`modality_streams` and :func:`check_frame` (a frame lacking a stream, or of the wrong size or
dtype, is refused with a typed error) — what the dataset writer and every model input check use.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import InvalidInputError, ShapeError

#: the camera streams a model can use: colour, depth, or both
MODALITIES = ("rgb", "depth", "rgbd")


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


def modality_streams(modality: str) -> tuple[bool, bool]:
    """(has_rgb, has_depth) of a modality name; raises InvalidInputError for an unknown one."""
    if modality not in MODALITIES:
        raise InvalidInputError(f"modality must be one of {MODALITIES}; got {modality!r}")
    return modality in ("rgb", "rgbd"), modality in ("depth", "rgbd")


def check_frame(frame: Frame, modality: str, resolution: tuple[int, int] | None, what: str = "frame") -> None:
    """Refuse a frame that lacks a stream the modality needs, or has the wrong size or dtype."""
    want_rgb, want_depth = modality_streams(modality)
    if want_rgb:
        if frame.rgb is None:
            raise InvalidInputError(f"{what}: modality {modality!r} needs an RGB image but the frame has none")
        rgb = np.asarray(frame.rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ShapeError(f"{what}: rgb must be (H, W, 3) uint8; got {rgb.shape} {rgb.dtype}")
        if resolution is not None and tuple(rgb.shape[:2]) != tuple(resolution):
            raise ShapeError(f"{what}: rgb is {rgb.shape[:2]} but (H, W) = {tuple(resolution)} was expected")
    if want_depth:
        if frame.depth is None:
            raise InvalidInputError(f"{what}: modality {modality!r} needs a depth image but the frame has none")
        d = np.asarray(frame.depth)
        if d.ndim != 2 or not np.issubdtype(d.dtype, np.floating):
            raise ShapeError(f"{what}: depth must be (H, W) float metres; got {d.shape} {d.dtype}")
        if resolution is not None and tuple(d.shape) != tuple(resolution):
            raise ShapeError(f"{what}: depth is {d.shape} but (H, W) = {tuple(resolution)} was expected")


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

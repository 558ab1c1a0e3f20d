"""The small interfaces that one runtime drives, whatever sits behind them.

The simulator (``vfal.sim``) and the hardware drivers implement these; controllers, perception
and the runtime use only these. Nothing here imports MuJoCo or a driver.

Frames: ``base`` is the robot's base frame (z up); ``tool`` is the tool centre point frame at
the tip of the held nut, +z along the insertion direction (see ``vfal.spatial.wrench``).
Time: every time stamp is on the runtime's clock (:class:`Clock`), in seconds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from vfal.spatial import Pose, Wrench

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class ToolState:
    """The robot's measured tool pose.

    Attributes:
        time_s: Measurement time [s].
        T_base_tool: Measured tool pose in the robot base frame.
        twist_base_tool: Measured tool twist [v (3) m/s, w (3) rad/s] in the base frame.
    """

    time_s: float
    T_base_tool: Pose
    twist_base_tool: FloatArray


@runtime_checkable
class RobotMotion(Protocol):
    """A position-controlled arm commanded once per control cycle.

    Each cycle the runtime sends a target tool pose and the tool velocity it should have on
    reaching it (the "terminal velocity" of the cycle); the robot's own controller interpolates
    and tracks. This is what FANUC Stream Motion accepts at 125 Hz.
    """

    @property
    def control_period_s(self) -> float:
        """Command period [s] (0.008 at 125 Hz)."""
        ...

    def command(self, T_base_tool_target: Pose, twist_base_tool_terminal: FloatArray) -> None:
        """Sets this cycle's target pose and terminal twist [v m/s, w rad/s] (6,)."""
        ...

    def tool_state(self) -> ToolState:
        """The latest measured tool pose."""
        ...


@runtime_checkable
class WrenchSource(Protocol):
    """A wrist force/torque sensor in the project's wrench convention."""

    @property
    def sample_rate_hz(self) -> float:
        """Native sample rate [Hz] (250 for the paper's FS-15iA)."""
        ...

    def read(self) -> list[Wrench]:
        """Every sample that became available since the previous call, oldest first."""
        ...

    def zero(self) -> None:
        """Takes the current reading as the new bias (done with the tool out of contact)."""
        ...


@dataclass(frozen=True, eq=False)
class CameraIntrinsics:
    """Pinhole intrinsics.

    Attributes:
        width_px, height_px: Image size [px].
        K: (3, 3) camera matrix [px]; the optical frame has x right, y down, z forward.
    """

    width_px: int
    height_px: int
    K: FloatArray


@dataclass(frozen=True, eq=False)
class RGBDFrame:
    """One registered RGB-D capture.

    Attributes:
        capture_time_s: When the exposure happened [s] (not when it was delivered).
        rgb: (H, W, 3) uint8.
        depth_m: (H, W) float32 depth along the optical axis [m]; 0 or NaN where invalid.
        intrinsics: The camera model of this frame.
    """

    capture_time_s: float
    rgb: NDArray[np.uint8]
    depth_m: NDArray[np.float32]
    intrinsics: CameraIntrinsics


@runtime_checkable
class RGBDCamera(Protocol):
    """A depth camera. Poses it estimates are in its optical frame."""

    @property
    def intrinsics(self) -> CameraIntrinsics: ...

    @property
    def frame_rate_hz(self) -> float: ...

    def capture(self) -> RGBDFrame:
        """Takes a frame now."""
        ...


@dataclass(frozen=True, eq=False)
class TargetObservation:
    """One hole-pose estimate from the vision pipeline.

    Attributes:
        capture_time_s: When the image was exposed [s], runtime clock.
        available_time_s: When the estimate reached the controller [s] (capture + latency).
        T_base_hole: Hole frame in the robot base frame: origin at the centre of the hole's
            entry, +z into the hole. Ignored when ``lost``.
        lost: The estimator lost the object (no usable pose).
    """

    capture_time_s: float
    available_time_s: float
    T_base_hole: Pose
    lost: bool = False


@runtime_checkable
class Clock(Protocol):
    """The runtime's time base.

    In simulation ``sleep_until`` advances the physics to that time (deterministic, faster than
    real time); on hardware it sleeps on a monotonic clock while drivers run in their threads.
    """

    def now_s(self) -> float: ...

    def sleep_until(self, t_s: float) -> None: ...

"""The pose-estimator interface, its result, and the step from a result to a hole observation.

An estimator follows FoundationPose's calls and argument order, so an adapter for it drops in:
``register(K, rgb, depth, mask)`` finds the object from scratch in a frame with a mask of it,
and ``track(K, rgb, depth)`` follows it from the previous frame. Both return a
:class:`PoseEstimate`: the object's pose in the camera's optical frame, a quality score, and a
lost flag with its reason. They never raise on bad input (empty or non-finite depth, a wrong
``K``, an empty mask): that is a lost estimate, and tracking recovers on the next good frame.

Timing: an estimate carries its frame's capture time; it reaches the controller at capture time
plus compute time (:func:`to_observation`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from vfal.interfaces import TargetObservation
from vfal.spatial import Pose


def _no_pose() -> Pose:
    T = Pose(np.full(3, np.nan), np.full((3, 3), np.nan))
    T.position_m.setflags(write=False)
    T.rotation.setflags(write=False)
    return T


NO_POSE = _no_pose()
"""The pose a lost estimate carries: NaN throughout, so that no stale or true pose can pass
for a measurement (the target filter reads no pose from a lost observation, and would count
a non-finite one as invalid)."""


@dataclass(frozen=True, eq=False)
class PoseEstimate:
    """One estimate of the object's pose.

    Attributes:
        capture_time_s: When the frame was exposed [s] (runtime clock); set by the caller
            through ``capture_time_s=`` since images carry no clock.
        T_camera_object: The object frame in the camera's optical frame. When ``lost``: the
            CAD estimator's last good pose (or identity), the fast estimator's
            :data:`NO_POSE`; never a measurement (:func:`to_observation` hands on
            :data:`NO_POSE`).
        score: Quality in [0, 1]: the fraction of the object's measured points that lie on the
            model (1 for a perfect fit); 0 when lost before registration.
        rmse_m: Root mean square distance of those points to the model [m] (inf if none).
        lost: No usable pose in this frame.
        reason: Why it is lost ("" when not lost).
        compute_s: Wall time the estimator spent on this frame [s].
    """

    capture_time_s: float
    T_camera_object: Pose
    score: float
    rmse_m: float
    lost: bool
    reason: str
    compute_s: float


@runtime_checkable
class PoseEstimator(Protocol):
    """A model-based 6D pose estimator and tracker on RGB-D frames (FoundationPose's calls).

    Shapes: ``K`` (3, 3) [px]; ``rgb`` (H, W, 3) uint8; ``depth`` (H, W) float [m] with 0 or NaN
    where invalid; ``mask`` (H, W) bool or 0/1, the object's pixels.
    """

    def register(
        self,
        K: NDArray[np.float64],
        rgb: NDArray[np.uint8],
        depth: NDArray[np.floating],
        mask: NDArray[np.bool_] | NDArray[np.uint8],
        capture_time_s: float = 0.0,
    ) -> PoseEstimate:
        """Finds the object from scratch; resets tracking."""
        ...

    def track(
        self,
        K: NDArray[np.float64],
        rgb: NDArray[np.uint8],
        depth: NDArray[np.floating],
        capture_time_s: float = 0.0,
    ) -> PoseEstimate:
        """Follows the object from the previous frame (re-initialises itself when lost)."""
        ...


def to_observation(
    estimate: PoseEstimate,
    T_base_camera: Pose,
    T_object_hole: Pose,
    latency_s: float | None = None,
) -> TargetObservation:
    """The controller's hole observation from an estimate.

    ``T_base_hole = T_base_camera @ T_camera_object @ T_object_hole``, available at capture
    time plus ``latency_s`` if given (a configured latency for reproducible sweeps), else plus
    the measured compute time. A lost estimate gives a lost observation with :data:`NO_POSE`.

    Args:
        estimate: The estimator's result.
        T_base_camera: The camera in the robot base frame (from the calibration file).
        T_object_hole: The hole frame on the object (``CadModel.T_object_hole``).
        latency_s: Capture-to-availability delay [s]; ``None`` uses ``estimate.compute_s``.
    """
    delay = estimate.compute_s if latency_s is None else latency_s
    if estimate.lost:
        T_base_hole = NO_POSE
    else:
        T_base_hole = T_base_camera @ estimate.T_camera_object @ T_object_hole
    return TargetObservation(
        capture_time_s=estimate.capture_time_s,
        available_time_s=estimate.capture_time_s + delay,
        T_base_hole=T_base_hole,
        lost=estimate.lost,
    )


def check_inputs(
    K: object, rgb: object, depth: object, mask: object | None = None
) -> tuple[str, NDArray[np.float64], NDArray[np.float32]]:
    """Validates a frame; returns ``(reason, K, depth)`` with ``reason`` "" when usable.

    Depth comes back as float32 with every invalid value (NaN, inf, <= 0) set to 0.
    """
    empty_K = np.zeros((3, 3))
    empty_d = np.zeros((0, 0), dtype=np.float32)
    Ka = np.asarray(K, dtype=np.float64) if K is not None else empty_K
    if Ka.shape != (3, 3) or not np.all(np.isfinite(Ka)) or Ka[0, 0] <= 0 or Ka[1, 1] <= 0:
        return f"bad K: expected a finite (3, 3) camera matrix, got shape {Ka.shape}", Ka, empty_d
    d = np.asarray(depth, dtype=np.float32) if depth is not None else empty_d
    if d.ndim != 2 or d.size == 0:
        return f"bad depth: expected (H, W), got shape {d.shape}", Ka, empty_d
    im = np.asarray(rgb) if rgb is not None else np.zeros((0,))
    if im.shape[:2] != d.shape:
        return f"bad rgb: shape {im.shape} does not match depth {d.shape}", Ka, empty_d
    if mask is not None:
        m = np.asarray(mask)
        if m.shape != d.shape:
            return f"bad mask: shape {m.shape} does not match depth {d.shape}", Ka, empty_d
    d = np.where(np.isfinite(d) & (d > 0), d, np.float32(0.0)).astype(np.float32)
    if not np.any(d > 0):
        return "no valid depth in the frame", Ka, d
    return "", Ka, d

"""The fast estimator for large sweeps: ground truth plus noise, latency and dropouts.

Parameters are those of ``VisionConfig`` (position_noise_mm, rotation_noise_deg, latency_s,
dropout_probability); benchmarks/perception.py measures them on the CAD estimator
(docs/perception.md gives the figures and the command).
"""

from __future__ import annotations

import numpy as np

from vfal.perception.estimator import PoseEstimate
from vfal.spatial import Pose


class FastPoseEstimator:
    """Perturbs true object poses like the CAD estimator's measured errors.

    Args:
        position_noise_mm: Per-axis std of the position error [mm].
        rotation_noise_deg: Std of the rotation error per axis [deg].
        latency_s: Reported compute time [s] (the estimate's availability delay).
        dropout_probability: Chance a frame gives a lost estimate.
        rng: Random stream (the trial's vision stream, for determinism).
    """

    def __init__(
        self,
        position_noise_mm: float,
        rotation_noise_deg: float,
        latency_s: float,
        dropout_probability: float,
        rng: np.random.Generator,
    ):
        if min(position_noise_mm, rotation_noise_deg, latency_s) < 0:
            raise ValueError("noise and latency must be >= 0")
        if not 0 <= dropout_probability <= 1:
            raise ValueError(f"dropout_probability must be in [0, 1], got {dropout_probability}")
        self._sp = position_noise_mm * 1e-3
        self._sr = np.radians(rotation_noise_deg)
        self._lat = latency_s
        self._drop = dropout_probability
        self._rng = rng

    def estimate(self, T_camera_object_true: Pose, capture_time_s: float) -> PoseEstimate:
        """One estimate of a frame captured at ``capture_time_s`` [s]."""
        # Every frame draws the same random numbers, dropped or not, so the noise stream does
        # not depend on which frames drop (paired trials see the same noise).
        drop = self._rng.random() < self._drop
        dp = self._rng.normal(0.0, self._sp, 3)
        dr = self._rng.normal(0.0, self._sr, 3)
        if drop:
            return PoseEstimate(
                capture_time_s, T_camera_object_true, 0.0, float("inf"), True, "dropout", self._lat
            )
        dR = Pose.from_position_rotvec(np.zeros(3), dr).rotation
        T = Pose(T_camera_object_true.position_m + dp, dR @ T_camera_object_true.rotation)
        return PoseEstimate(capture_time_s, T, 1.0, self._sp, False, "", self._lat)

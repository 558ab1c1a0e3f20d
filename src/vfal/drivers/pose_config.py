"""A pose as it is written in configuration files: position [m] and roll-pitch-yaw [deg]."""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field, field_validator
from scipy.spatial.transform import Rotation

from vfal.config import StrictModel
from vfal.spatial import Pose


class PoseConfig(StrictModel):
    """``T_a_b`` as ``xyz_m`` (origin of b in a [m]) and ``rpy_deg`` (extrinsic x-y-z angles
    [deg], the URDF convention: ``R = Rz(yaw) Ry(pitch) Rx(roll)``)."""

    xyz_m: tuple[float, float, float] = Field(default=(0.0, 0.0, 0.0))
    rpy_deg: tuple[float, float, float] = Field(default=(0.0, 0.0, 0.0))

    @field_validator("xyz_m", "rpy_deg")
    @classmethod
    def _finite(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if not all(math.isfinite(x) for x in v):
            raise ValueError(f"every component must be finite, got {v}")
        return v

    def to_pose(self) -> Pose:
        R = Rotation.from_euler("xyz", self.rpy_deg, degrees=True).as_matrix()
        return Pose(np.array(self.xyz_m, dtype=np.float64), R)

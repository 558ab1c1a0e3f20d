"""FANUC units <-> the project's SI poses, at the Stream Motion boundary only.

FANUC writes a Cartesian pose as X Y Z [mm] and W P R [deg]: fixed-axis rotations about the
user frame's x (W), then y (P), then z (R), so ``R = Rz(R) Ry(P) Rx(W)`` (scipy's extrinsic
``"xyz"`` with angles ``[W, P, R]``). Joint angles are degrees on the wire and radians here.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from vfal.spatial import Pose

FloatArray = NDArray[np.float64]

MM_PER_M = 1000.0


def pose_to_xyzwpr(T: Pose) -> FloatArray:
    """(6,) [X, Y, Z mm, W, P, R deg] of a pose given in metres."""
    wpr = Rotation.from_matrix(T.rotation).as_euler("xyz", degrees=True)
    return np.concatenate([T.position_m * MM_PER_M, wpr])


def xyzwpr_to_pose(xyzwpr: ArrayLike) -> Pose:
    """The pose of (6,) [X, Y, Z mm, W, P, R deg]."""
    v = np.asarray(xyzwpr, dtype=np.float64).reshape(-1)
    if v.shape[0] < 6:
        raise ValueError(f"xyzwpr: expected at least 6 values, got {v.shape[0]}")
    R = Rotation.from_euler("xyz", v[3:6], degrees=True).as_matrix()
    return Pose(v[:3] / MM_PER_M, R)


def joints_deg(q_rad: ArrayLike) -> FloatArray:
    out: FloatArray = np.rad2deg(np.asarray(q_rad, dtype=np.float64))
    return out


def joints_rad(q_deg: ArrayLike) -> FloatArray:
    out: FloatArray = np.deg2rad(np.asarray(q_deg, dtype=np.float64))
    return out

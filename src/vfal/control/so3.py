"""Rotation vector <-> matrix maps for the 125 Hz hot path.

``scipy.spatial.transform.Rotation`` costs ~10-20 us per construction, which would dominate the
control step; these closed forms cost ~2-4 us. Tested against scipy in tests/control/test_so3.py.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

_SMALL_ANGLE_RAD = 1e-6
"""Below this angle the series forms are exact to double precision (next term ~ theta^2/6)."""


def exp_so3(rotvec_rad: FloatArray) -> FloatArray:
    """Rodrigues: rotation matrix (3, 3) of a rotation vector (3,) [rad]."""
    x, y, z = float(rotvec_rad[0]), float(rotvec_rad[1]), float(rotvec_rad[2])
    theta = math.sqrt(x * x + y * y + z * z)
    if theta < _SMALL_ANGLE_RAD:
        a, b = 1.0, 0.5
    else:
        a = math.sin(theta) / theta
        b = (1.0 - math.cos(theta)) / (theta * theta)
    return np.array(
        [
            [1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y],
            [b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x],
            [b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y)],
        ]
    )


def log_so3(R: FloatArray) -> FloatArray:
    """Rotation vector (3,) [rad], angle in [0, pi], of a rotation matrix (3, 3)."""
    tr = float(R[0, 0] + R[1, 1] + R[2, 2])
    c = min(1.0, max(-1.0, 0.5 * (tr - 1.0)))
    theta = math.acos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if theta < _SMALL_ANGLE_RAD:
        out: FloatArray = 0.5 * w
        return out
    if theta < math.pi - 1e-4:
        out = (0.5 * theta / math.sin(theta)) * w
        return out
    # Near pi the antisymmetric part vanishes; the axis is the dominant column of R + I.
    B = 0.5 * (R + np.eye(3))
    k = int(np.argmax(np.diag(B)))
    axis = B[:, k] / math.sqrt(max(B[k, k], 1e-300))
    if float(axis @ w) < 0.0:
        axis = -axis
    out = theta * axis / float(np.linalg.norm(axis))
    return out

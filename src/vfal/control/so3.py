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
_NEAR_PI_RAD = math.pi - 1e-3
"""Above this angle the axis is taken from the symmetric part (the antisymmetric one, ~2 sin
theta, has too few significant digits left)."""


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
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
    wx, wy, wz = r21 - r12, r02 - r20, r10 - r01
    c = 0.5 * (r00 + r11 + r22 - 1.0)
    s = 0.5 * math.sqrt(wx * wx + wy * wy + wz * wz)
    # atan2 keeps theta accurate at both ends, where acos(c) or asin(s) lose digits.
    theta = math.atan2(s, c)
    if theta < _SMALL_ANGLE_RAD:
        return np.array([0.5 * wx, 0.5 * wy, 0.5 * wz])
    if theta < _NEAR_PI_RAD:
        k = 0.5 * theta / s
        return np.array([k * wx, k * wy, k * wz])
    # Near pi the antisymmetric part vanishes; the axis comes from the symmetric part,
    # (R + R')/2 = cos(theta) I + (1 - cos(theta)) a a', and its sign from the remainder of w.
    A = (0.5 * (R + R.T) - c * np.eye(3)) / (1.0 - c)
    j = int(np.argmax(np.diag(A)))
    axis = A[:, j] / math.sqrt(max(float(A[j, j]), 1e-300))
    if axis[0] * wx + axis[1] * wy + axis[2] * wz < 0.0:
        axis = -axis
    out: FloatArray = theta * axis / float(np.linalg.norm(axis))
    return out

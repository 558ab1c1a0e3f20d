"""The project's rotation maths: SO(3) maps and products, quaternions, in plain Python floats.

``scipy.spatial.transform.Rotation`` costs ~10-20 us per construction and every small NumPy call
~1-3 us, which would dominate the control step; on 3-vectors and 3x3 matrices plain floats are
cheaper than any array call. A rotation matrix here is a ``Mat3``: its nine entries row-major,
``(r00, r01, r02, r10, ..., r22)``; chains of rotations use unit quaternions ``Quat`` (a product
is half the arithmetic of a 3x3 one, exp and log a quarter). :func:`exp_so3` and :func:`log_so3`
are the array forms of the same maps, for callers that hold arrays. Tested against scipy in
tests/spatial/test_so3.py.

Who uses what, and why two forms of some maps remain (each result is reproduced bit for bit by
the trials, so a caller keeps the arithmetic it was written with):

* The controller (``vfal.control``: controller, target filter, approach tracker) and the
  Gymnasium environment's actions (``vfal.envs``): :func:`exp3`, :func:`log3`, the products
  and the quaternion maps here.
* The simulator's model text (``vfal.sim.mjcf``): :func:`mat_to_quat` for the tool mount and
  :func:`quat_exp` / :func:`quat_mul` for the chamfer boxes. Printed to nine significant digits
  they give the same MJCF text as scipy's ``Rotation`` did for every built-in scenario and every
  allowed ``hole.ring_segments``, so the simulated cell is unchanged.
* Pose errors (``vfal.spatial.pose_error``: the IK, the safety layer's joint check, the
  simulated position controller) and the environment's action of a command: the acos-based log
  :func:`rotation_log`, with scipy near pi. It differs from the atan2-based :func:`log3` in
  the last bits, which would change the IK iterates and so every trial.
* :class:`vfal.spatial.Pose`'s conversions (``quat_wxyz``, ``rotvec_rad``,
  ``from_position_quat_wxyz``, ``from_position_rotvec``) and ``integrate_twist`` keep scipy's
  ``Rotation``: :func:`mat_to_quat` agrees with it to 2 machine epsilons (4.4e-16) but not bit
  for bit (85% of 20000 random rotations differ), and those results reach recordings, the
  drivers' poses and the simulated trajectories.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

FloatArray = NDArray[np.float64]
Mat3 = tuple[float, ...]
"""A 3x3 matrix as its nine entries, row-major."""
Vec3 = tuple[float, float, float]

_SMALL_ANGLE_RAD = 1e-6
"""Below this angle the series forms are exact to double precision (next term ~ theta^2/6)."""
_NEAR_PI_RAD = math.pi - 1e-3
"""Above this angle the axis is taken from the symmetric part (the antisymmetric one, ~2 sin
theta, has too few significant digits left)."""
FLOAT64 = np.dtype(np.float64)
"""The native float64 dtype: per-cycle code tests ``a.dtype is FLOAT64`` (an identity test,
cheaper than a comparison) and converts any other dtype."""


def exp3(x: float, y: float, z: float) -> Mat3:
    """Rodrigues: rotation matrix of the rotation vector (x, y, z) [rad]."""
    xx, yy, zz = x * x, y * y, z * z
    theta2 = xx + yy + zz
    theta = math.sqrt(theta2)
    if theta < _SMALL_ANGLE_RAD:
        a, b = 1.0, 0.5
    else:
        a = math.sin(theta) / theta
        b = (1.0 - math.cos(theta)) / theta2
    bx, by = b * x, b * y
    bxy, bxz, byz = bx * y, bx * z, by * z
    ax, ay, az = a * x, a * y, a * z
    return (
        1.0 - b * (yy + zz),
        bxy - az,
        bxz + ay,
        bxy + az,
        1.0 - b * (xx + zz),
        byz - ax,
        bxz - ay,
        byz + ax,
        1.0 - b * (xx + yy),
    )


def log3(R: Sequence[float]) -> Vec3:
    """Rotation vector [rad], angle in [0, pi], of a rotation matrix (nine entries, row-major)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    wx, wy, wz = r21 - r12, r02 - r20, r10 - r01
    c = 0.5 * (r00 + r11 + r22 - 1.0)
    s = 0.5 * math.sqrt(wx * wx + wy * wy + wz * wz)
    # atan2 keeps theta accurate at both ends, where acos(c) or asin(s) lose digits.
    theta = math.atan2(s, c)
    if theta < _SMALL_ANGLE_RAD:
        return (0.5 * wx, 0.5 * wy, 0.5 * wz)
    if theta < _NEAR_PI_RAD:
        k = 0.5 * theta / s
        return (k * wx, k * wy, k * wz)
    # Near pi the antisymmetric part vanishes; the axis comes from the symmetric part,
    # (R + R')/2 = cos(theta) I + (1 - cos(theta)) a a', and its sign from the remainder of w.
    d = 1.0 - c
    A = (
        ((r00 - c) / d, 0.5 * (r01 + r10) / d, 0.5 * (r02 + r20) / d),
        (0.5 * (r10 + r01) / d, (r11 - c) / d, 0.5 * (r12 + r21) / d),
        (0.5 * (r20 + r02) / d, 0.5 * (r21 + r12) / d, (r22 - c) / d),
    )
    diag = (A[0][0], A[1][1], A[2][2])
    j = diag.index(max(diag))
    n = math.sqrt(max(diag[j], 1e-300))
    ax, ay, az = A[0][j] / n, A[1][j] / n, A[2][j] / n
    if ax * wx + ay * wy + az * wz < 0.0:
        ax, ay, az = -ax, -ay, -az
    nrm = math.sqrt(ax * ax + ay * ay + az * az)
    return (theta * ax / nrm, theta * ay / nrm, theta * az / nrm)


def mat_mul(A: Sequence[float], B: Sequence[float]) -> Mat3:
    """A B for 3x3 matrices (row-major nine entries)."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = A
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = B
    return (
        a0 * b0 + a1 * b3 + a2 * b6,
        a0 * b1 + a1 * b4 + a2 * b7,
        a0 * b2 + a1 * b5 + a2 * b8,
        a3 * b0 + a4 * b3 + a5 * b6,
        a3 * b1 + a4 * b4 + a5 * b7,
        a3 * b2 + a4 * b5 + a5 * b8,
        a6 * b0 + a7 * b3 + a8 * b6,
        a6 * b1 + a7 * b4 + a8 * b7,
        a6 * b2 + a7 * b5 + a8 * b8,
    )


def mat_mul_tn(A: Sequence[float], B: Sequence[float]) -> Mat3:
    """A' B for 3x3 matrices (row-major nine entries)."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = A
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = B
    return (
        a0 * b0 + a3 * b3 + a6 * b6,
        a0 * b1 + a3 * b4 + a6 * b7,
        a0 * b2 + a3 * b5 + a6 * b8,
        a1 * b0 + a4 * b3 + a7 * b6,
        a1 * b1 + a4 * b4 + a7 * b7,
        a1 * b2 + a4 * b5 + a7 * b8,
        a2 * b0 + a5 * b3 + a8 * b6,
        a2 * b1 + a5 * b4 + a8 * b7,
        a2 * b2 + a5 * b5 + a8 * b8,
    )


def mat_mul_nt(A: Sequence[float], B: Sequence[float]) -> Mat3:
    """A B' for 3x3 matrices (row-major nine entries)."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = A
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = B
    return (
        a0 * b0 + a1 * b1 + a2 * b2,
        a0 * b3 + a1 * b4 + a2 * b5,
        a0 * b6 + a1 * b7 + a2 * b8,
        a3 * b0 + a4 * b1 + a5 * b2,
        a3 * b3 + a4 * b4 + a5 * b5,
        a3 * b6 + a4 * b7 + a5 * b8,
        a6 * b0 + a7 * b1 + a8 * b2,
        a6 * b3 + a7 * b4 + a8 * b5,
        a6 * b6 + a7 * b7 + a8 * b8,
    )


def mat_vec(A: Sequence[float], x: float, y: float, z: float) -> Vec3:
    """A (x, y, z) for a 3x3 matrix (row-major nine entries)."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = A
    return (a0 * x + a1 * y + a2 * z, a3 * x + a4 * y + a5 * z, a6 * x + a7 * y + a8 * z)


def mat_t_vec(A: Sequence[float], x: float, y: float, z: float) -> Vec3:
    """A' (x, y, z) for a 3x3 matrix (row-major nine entries)."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = A
    return (a0 * x + a3 * y + a6 * z, a1 * x + a4 * y + a7 * z, a2 * x + a5 * y + a8 * z)


Quat = tuple[float, float, float, float]
"""A unit quaternion (w, x, y, z), w the scalar part; q and -q are the same rotation."""


def quat_exp(x: float, y: float, z: float) -> Quat:
    """Unit quaternion of the rotation vector (x, y, z) [rad]."""
    theta = math.sqrt(x * x + y * y + z * z)
    if theta < _SMALL_ANGLE_RAD:
        return (1.0, 0.5 * x, 0.5 * y, 0.5 * z)  # sin(t/2)/t = 1/2 - t^2/48: exact here
    k = math.sin(0.5 * theta) / theta
    return (math.cos(0.5 * theta), k * x, k * y, k * z)


def quat_log(q: Quat) -> Vec3:
    """Rotation vector [rad], angle in [0, pi], of a unit quaternion (either sign)."""
    w, x, y, z = q
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    # atan2 keeps the angle accurate at both ends (as in log3).
    theta = 2.0 * math.atan2(s, w)
    if s < _SMALL_ANGLE_RAD:
        k = 2.0 / w  # theta / s = 2 / w (1 + O(s^2)): exact to double precision here
    else:
        k = theta / s
    return (k * x, k * y, k * z)


def quat_mul(a: Quat, b: Quat) -> Quat:
    """The Hamilton product a b (the rotation b, then a)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_mul_conj(a: Quat, b: Quat) -> Quat:
    """a b* (b's inverse on the right)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw + ax * bx + ay * by + az * bz,
        -aw * bx + ax * bw - ay * bz + az * by,
        -aw * by + ax * bz + ay * bw - az * bx,
        -aw * bz - ax * by + ay * bx + az * bw,
    )


def quat_to_mat(q: Quat) -> Mat3:
    """Rotation matrix (nine entries, row-major) of a unit quaternion."""
    w, x, y, z = q
    xx, yy, zz = 2.0 * x * x, 2.0 * y * y, 2.0 * z * z
    xy, xz, yz = 2.0 * x * y, 2.0 * x * z, 2.0 * y * z
    wx, wy, wz = 2.0 * w * x, 2.0 * w * y, 2.0 * w * z
    return (
        1.0 - yy - zz,
        xy - wz,
        xz + wy,
        xy + wz,
        1.0 - xx - zz,
        yz - wx,
        xz - wy,
        yz + wx,
        1.0 - xx - yy,
    )


def mat_to_quat(R: Sequence[float]) -> Quat:
    """Unit quaternion of a rotation matrix (nine entries, row-major), w >= 0. Shepperd's
    method: the largest of the four squared components is taken from the diagonal, the others
    from the off-diagonal sums, so no branch divides by a small number."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    tr = r00 + r11 + r22
    if tr >= r00 and tr >= r11 and tr >= r22:
        w = 0.5 * math.sqrt(max(1.0 + tr, 0.0))
        k = 0.25 / w
        q = (w, k * (r21 - r12), k * (r02 - r20), k * (r10 - r01))
    elif r00 >= r11 and r00 >= r22:
        x = 0.5 * math.sqrt(max(1.0 + r00 - r11 - r22, 0.0))
        k = 0.25 / x
        q = (k * (r21 - r12), x, k * (r01 + r10), k * (r02 + r20))
    elif r11 >= r22:
        y = 0.5 * math.sqrt(max(1.0 - r00 + r11 - r22, 0.0))
        k = 0.25 / y
        q = (k * (r02 - r20), k * (r01 + r10), y, k * (r12 + r21))
    else:
        z = 0.5 * math.sqrt(max(1.0 - r00 - r11 + r22, 0.0))
        k = 0.25 / z
        q = (k * (r10 - r01), k * (r02 + r20), k * (r12 + r21), z)
    if q[0] < 0.0:
        q = (-q[0], -q[1], -q[2], -q[3])
    n = 1.0 / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] * n, q[1] * n, q[2] * n, q[3] * n)


def exp_so3(rotvec_rad: FloatArray) -> FloatArray:
    """Rodrigues: rotation matrix (3, 3) of a rotation vector (3,) [rad]."""
    x, y, z = float(rotvec_rad[0]), float(rotvec_rad[1]), float(rotvec_rad[2])
    return np.array(exp3(x, y, z)).reshape(3, 3)


def log_so3(R: FloatArray) -> FloatArray:
    """Rotation vector (3,) [rad], angle in [0, pi], of a rotation matrix (3, 3)."""
    return np.array(log3(R.ravel().tolist()))


def rotation_log(R: FloatArray) -> FloatArray:
    """Rotation vector (3,) [rad] of a rotation matrix.

    Closed form (angle from the trace, axis from the skew part) for the common case; scipy's
    robust conversion near pi, where the skew part vanishes. Written out because scipy's
    ``Rotation.from_matrix`` costs ~100 us per call, too slow for IK inside the control loop.
    """
    return np.array(rotation_log_floats(R))


def rotation_log_floats(R: FloatArray) -> tuple[float, float, float]:
    """:func:`rotation_log` as three Python floats (the same numbers)."""
    # One conversion to Python floats: indexing a NumPy matrix nine times costs more than the
    # arithmetic (the same IEEE operations either way, so the result is unchanged).
    # (A float64 array as it is: np.asarray's dtype handling costs more than the check.)
    M = R if type(R) is np.ndarray and R.dtype is FLOAT64 else np.asarray(R, dtype=np.float64)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = M.ravel().tolist()
    cos_t = 0.5 * (r00 + r11 + r22 - 1.0)
    cos_t = min(1.0, max(-1.0, cos_t))
    w0, w1, w2 = r21 - r12, r02 - r20, r10 - r01
    if cos_t > 0.99999:
        # theta < 4.5e-3 rad: theta / sin(theta) = 1 + theta^2 / 6 to 1e-11.
        k = 0.5 * (1.0 + (1.0 - cos_t) / 3.0)
        return k * w0, k * w1, k * w2
    if cos_t > -0.999:
        theta = math.acos(cos_t)
        k = 0.5 * theta / math.sin(theta)
        return k * w0, k * w1, k * w2
    v0, v1, v2 = Rotation.from_matrix(R).as_rotvec().tolist()
    return v0, v1, v2

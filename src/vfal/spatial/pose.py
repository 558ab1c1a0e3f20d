"""Rigid transforms. ``T_a_b`` maps coordinates in frame ``b`` to frame ``a``.

Units: metres and radians everywhere in the project's core; FANUC's mm/deg appear only at the
driver boundary. Rotations are held as 3x3 matrices (cheap to compose in the 125 Hz loop);
the rotation maths lives in :mod:`vfal.spatial.so3`, whose docstring says why the conversions
here still go through :class:`scipy.spatial.transform.Rotation`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from vfal.spatial.so3 import FLOAT64, rotation_log_floats

FloatArray = NDArray[np.float64]


def _as_vec(x: ArrayLike, n: int, name: str) -> FloatArray:
    a = np.asarray(x, dtype=np.float64).reshape(-1)
    if a.shape != (n,):
        raise ValueError(f"{name}: expected shape ({n},), got {np.shape(x)}")
    return a


@dataclass(frozen=True, eq=False)
class Pose:
    """A rigid transform ``T_a_b``.

    Attributes:
        position_m: Origin of frame b expressed in frame a, (3,) [m].
        rotation: Rotation matrix R_a_b, (3, 3); columns are b's axes in a.
    """

    position_m: FloatArray
    rotation: FloatArray

    def __post_init__(self) -> None:
        p, r = self.position_m, self.rotation
        if (
            type(p) is np.ndarray
            and type(r) is np.ndarray
            and p.dtype is FLOAT64
            and r.dtype is FLOAT64
            and p.shape == (3,)
            and r.shape == (3, 3)
        ):
            return  # already in shape: the controller's and the simulator's per-cycle path
        p = _as_vec(self.position_m, 3, "position_m")
        r = np.asarray(self.rotation, dtype=np.float64)
        if r.shape != (3, 3):
            raise ValueError(f"rotation: expected shape (3, 3), got {r.shape}")
        object.__setattr__(self, "position_m", p)
        object.__setattr__(self, "rotation", r)

    @staticmethod
    def identity() -> Pose:
        return Pose(np.zeros(3), np.eye(3))

    @staticmethod
    def from_position_quat_wxyz(position_m: ArrayLike, quat_wxyz: ArrayLike) -> Pose:
        q = _as_vec(quat_wxyz, 4, "quat_wxyz")
        return Pose(
            np.asarray(position_m, float), Rotation.from_quat(q, scalar_first=True).as_matrix()
        )

    @staticmethod
    def from_position_rotvec(position_m: ArrayLike, rotvec_rad: ArrayLike) -> Pose:
        rv = _as_vec(rotvec_rad, 3, "rotvec_rad")
        return Pose(np.asarray(position_m, float), Rotation.from_rotvec(rv).as_matrix())

    @staticmethod
    def from_matrix(T: ArrayLike) -> Pose:
        m = np.asarray(T, dtype=np.float64)
        if m.shape != (4, 4):
            raise ValueError(f"T: expected shape (4, 4), got {m.shape}")
        return Pose(m[:3, 3].copy(), m[:3, :3].copy())

    def as_matrix(self) -> FloatArray:
        T = np.eye(4)
        T[:3, :3] = self.rotation
        T[:3, 3] = self.position_m
        return T

    def quat_wxyz(self) -> FloatArray:
        q: FloatArray = Rotation.from_matrix(self.rotation).as_quat(scalar_first=True)
        return q if q[0] >= 0 else -q

    def rotvec_rad(self) -> FloatArray:
        r: FloatArray = Rotation.from_matrix(self.rotation).as_rotvec()
        return r

    def __matmul__(self, other: Pose) -> Pose:
        # Products of poses that passed the checks are in shape: no need to check them again.
        return pose_from_arrays(
            self.rotation @ other.position_m + self.position_m, self.rotation @ other.rotation
        )

    def inverse(self) -> Pose:
        rt = self.rotation.T
        return Pose(-rt @ self.position_m, rt)

    def apply(self, points: ArrayLike) -> FloatArray:
        """Maps points (..., 3) from frame b to frame a."""
        p = np.asarray(points, dtype=np.float64)
        out: FloatArray = p @ self.rotation.T + self.position_m
        return out

    def is_finite(self) -> bool:
        return all_finite(self.position_m) and all_finite(self.rotation)


def all_finite(a: FloatArray) -> bool:
    """``np.isfinite(a).all()`` for the small arrays of the per-cycle paths, where the check on
    Python floats costs a fraction of the two NumPy calls."""
    return all(map(math.isfinite, a.ravel().tolist()))


def pose_from_arrays(position_m: FloatArray, rotation: FloatArray) -> Pose:
    """A :class:`Pose` of arrays the caller built itself in shape (float64, (3,) and (3, 3)),
    without the constructor's checks: for per-cycle code (the controller's output), where the
    frozen dataclass's ``__init__`` and ``__post_init__`` cost more than building the arrays.
    """
    pose = object.__new__(Pose)
    # What the frozen dataclass's __init__ does, minus its per-field object.__setattr__ calls.
    fields = pose.__dict__
    fields["position_m"] = position_m
    fields["rotation"] = rotation
    return pose


def cross3(a: FloatArray, b: FloatArray) -> FloatArray:
    """a x b for 3-vectors; ``np.cross`` costs tens of microseconds per call in NumPy 2, too
    much for the simulator's and the controller's per-cycle paths."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def pose_error(T_a_target: Pose, T_a_current: Pose) -> FloatArray:
    """6-vector [dp (3) m, dtheta (3) rad] taking ``current`` to ``target``, both in frame a.

    The rotational part is the rotation vector of R_target R_current^T (a spatial, world-frame
    error), so that ``current`` rotated by it about its own origin becomes ``target``.
    """
    # In Python floats and one array at the end: this runs in every IK step of the control loop
    # (ndarray.dot: the same BLAS product as matmul's, with less dispatch).
    t0, t1, t2 = T_a_target.position_m.tolist()
    c0, c1, c2 = T_a_current.position_m.tolist()
    w0, w1, w2 = rotation_log_floats(T_a_target.rotation.dot(T_a_current.rotation.T))
    return np.array([t0 - c0, t1 - c1, t2 - c2, w0, w1, w2])


def integrate_twist(T_a_b: Pose, twist_a: ArrayLike, dt_s: float) -> Pose:
    """Moves ``T_a_b`` by a world-frame twist [v (3) m/s, w (3) rad/s] held for ``dt_s``.

    The rotation is applied about the origin of b (so the position moves by v dt only).
    """
    tw = _as_vec(twist_a, 6, "twist_a")
    dR = Rotation.from_rotvec(tw[3:] * dt_s).as_matrix()
    return Pose(T_a_b.position_m + tw[:3] * dt_s, dR @ T_a_b.rotation)

"""Forward kinematics, geometric Jacobian and damped-least-squares IK of a revolute chain.

Pure NumPy, so that the simulator, the fake FANUC controller and the real-robot client all use
the same kinematics of the CRX-10iA/L (``vfal/data/crx10ia_l.yaml``, FANUC's own description).
The MuJoCo model is written from the same numbers; ``tests/sim/test_arm_model.py`` checks that
MuJoCo's forward kinematics and Jacobian agree with these.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any, NamedTuple, Protocol

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from vfal.spatial import Pose, pose_error
from vfal.spatial.pose import pose_from_arrays
from vfal.spatial.so3 import Mat3, mat_mul, mat_vec

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class JointSpec:
    """One revolute joint.

    Attributes:
        name: Joint name (J1..J6).
        origin_m: (3,) joint origin in the parent link frame [m] (rpy = 0 for the CRX).
        axis: (3,) unit rotation axis in the child link frame.
        lower_rad, upper_rad: Position limits [rad].
        velocity_rad_s: Velocity limit [rad/s].
        effort_nm: Torque limit [N m].
    """

    name: str
    origin_m: FloatArray
    axis: FloatArray
    lower_rad: float
    upper_rad: float
    velocity_rad_s: float
    effort_nm: float


@dataclass(frozen=True)
class LinkInertia:
    """Mass [kg], centre of mass (3,) in the link frame [m], inertia about the COM
    [ixx, iyy, izz, ixy, ixz, iyz] [kg m^2]."""

    name: str
    mass_kg: float
    com_m: FloatArray
    inertia_kgm2: FloatArray


@dataclass(frozen=True)
class ArmSpec:
    """The arm's description as read from its YAML file."""

    joints: tuple[JointSpec, ...]
    links: tuple[LinkInertia, ...]  # base_link first, then one per joint's child
    flange_offset_m: FloatArray  # flange origin in the last link frame
    T_flange_toolplate: Pose  # FANUC's tool frame at the flange: +z out of the flange
    acceleration_rad_s2: FloatArray  # (6,) Stream Motion limits
    jerk_rad_s3: FloatArray  # (6,)
    tcp_speed_cap_m_s: float
    cycle_s: float

    @property
    def n(self) -> int:
        return len(self.joints)

    @property
    def lower_rad(self) -> FloatArray:
        return np.array([j.lower_rad for j in self.joints])

    @property
    def upper_rad(self) -> FloatArray:
        return np.array([j.upper_rad for j in self.joints])

    @property
    def velocity_rad_s(self) -> FloatArray:
        return np.array([j.velocity_rad_s for j in self.joints])


def load_crx10ia_l() -> ArmSpec:
    """Reads the CRX-10iA/L description shipped with the package."""
    text = resources.files("vfal.data").joinpath("crx10ia_l.yaml").read_text()
    return arm_spec_from_dict(yaml.safe_load(text))


def arm_spec_from_dict(d: dict[str, Any]) -> ArmSpec:
    deg = np.pi / 180.0
    joints = tuple(
        JointSpec(
            name=j["name"],
            origin_m=np.array(j["xyz"], float),
            axis=np.array(j["axis"], float) / np.linalg.norm(j["axis"]),
            lower_rad=j["lower_deg"] * deg,
            upper_rad=j["upper_deg"] * deg,
            velocity_rad_s=j["velocity_deg_s"] * deg,
            effort_nm=float(j["effort_nm"]),
        )
        for j in d["joints"]
    )
    names = ["base_link"] + [j["child"] for j in d["joints"]]
    links = tuple(
        LinkInertia(
            name=n,
            mass_kg=float(d["links"][n]["mass"]),
            com_m=np.array(d["links"][n]["com"], float),
            inertia_kgm2=np.array(d["links"][n]["inertia"], float),
        )
        for n in names
    )
    lim = d["stream_motion_limits"]
    # FANUC's tool frame at the flange is rpy = (180, -90, 0) deg from the URDF 'flange' frame
    # (crx10ia_l.yaml); URDF rpy is extrinsic x-y-z.
    R_tool = Rotation.from_euler("xyz", [180.0, -90.0, 0.0], degrees=True).as_matrix()
    return ArmSpec(
        joints=joints,
        links=links,
        flange_offset_m=np.array(d["flange"]["xyz"], float),
        T_flange_toolplate=Pose(np.zeros(3), R_tool),
        acceleration_rad_s2=np.array(lim["acceleration_deg_s2"], float) * deg,
        jerk_rad_s3=np.array(lim["jerk_deg_s3"], float) * deg,
        tcp_speed_cap_m_s=float(lim["collaborative_tcp_speed_cap_mm_s"]) / 1000.0,
        cycle_s=float(lim["cycle_s"]),
    )


def _axis_angle(axis: Sequence[float], angle: float) -> Mat3:
    """Rodrigues: the rotation by ``angle`` [rad] about the unit ``axis``, row-major floats."""
    x, y, z = axis
    c, s = math.cos(angle), math.sin(angle)
    C = 1.0 - c
    return (
        c + x * x * C,
        x * y * C - z * s,
        x * z * C + y * s,
        y * x * C + z * s,
        c + y * y * C,
        y * z * C - x * s,
        z * x * C - y * s,
        z * y * C + x * s,
        c + z * z * C,
    )


def _coordinate_axis(axis: FloatArray) -> tuple[int, float] | None:
    """(i, sign) if ``axis`` is exactly sign * e_i (every joint of the CRX), else None."""
    nonzero = [i for i in range(3) if axis[i] != 0.0]
    if len(nonzero) == 1 and abs(axis[nonzero[0]]) == 1.0:
        return nonzero[0], float(axis[nonzero[0]])
    return None


def _turned(R: Mat3, i: int, ss: float, c: float) -> Mat3:
    """R @ R_axis(angle) about sign * e_i (``c``: the angle's cosine, ``ss``: sign times its
    sine), R row-major. Only columns j, k, the cyclic successors of i, change:
    col_j' = c col_j + ss col_k and col_k' = c col_k - ss col_j (Rodrigues' formula with a
    coordinate axis, a third of :func:`vfal.spatial.so3.mat_mul`'s arithmetic)."""
    j, k = (i + 1) % 3, (i + 2) % 3
    out = list(R)
    for r in (0, 3, 6):
        a, b = R[r + j], R[r + k]
        out[r + j] = c * a + ss * b
        out[r + k] = c * b - ss * a
    return tuple(out)


def joint_frames_reference(
    chain: Chain, q: ArrayLike
) -> tuple[list[FloatArray], list[FloatArray], Pose]:
    """:meth:`Chain.joint_frames` as NumPy matrix products, joint by joint: the readable
    statement of the kinematics that the float implementation is tested against."""
    qv = chain._check_q(q)
    R = chain.T_world_base.rotation.copy()
    p = chain.T_world_base.position_m.copy()
    origins, axes = [], []
    for j, qi in zip(chain.spec.joints, qv, strict=True):
        p = p + R @ j.origin_m
        R = R @ np.array(_axis_angle(j.axis.tolist(), float(qi))).reshape(3, 3)
        origins.append(p)
        axes.append(R @ j.axis)
    T_world_flange = Pose(p + R @ chain.spec.flange_offset_m, R)
    return origins, axes, T_world_flange @ chain.T_flange_tool


class Kinematics(Protocol):
    """What IK needs: forward kinematics, the geometric Jacobian and joint limits."""

    @property
    def lower_rad(self) -> FloatArray: ...

    @property
    def upper_rad(self) -> FloatArray: ...

    def fk(self, q: ArrayLike) -> Pose: ...

    def jacobian(self, q: ArrayLike) -> FloatArray: ...

    def fk_jacobian(self, q: ArrayLike) -> tuple[Pose, FloatArray]:
        """Both at once (one kinematics pass)."""
        ...


class Chain:
    """Kinematics of an :class:`ArmSpec` with a fixed tool ``T_flange_tool``.

    Args:
        spec: The arm.
        T_flange_tool: Tool centre point relative to the URDF flange frame.
        T_world_base: Where the robot base sits in the world (identity: world = base).
    """

    def __init__(self, spec: ArmSpec, T_flange_tool: Pose, T_world_base: Pose | None = None):
        self.spec = spec
        self.T_flange_tool = T_flange_tool
        self.T_world_base = T_world_base if T_world_base is not None else Pose.identity()
        # The per-call kinematics run in Python floats (vfal.spatial.so3's; a 3x3 NumPy
        # product costs about a microsecond of dispatch, most of a joint's work): each joint's
        # origin and axis as floats, and whether the axis is a coordinate axis, once.
        self._joint_plan = [
            (tuple(j.origin_m.tolist()), tuple(j.axis.tolist()), _coordinate_axis(j.axis))
            for j in spec.joints
        ]
        self._flange_offset = tuple(spec.flange_offset_m.tolist())

    @property
    def lower_rad(self) -> FloatArray:
        return self.spec.lower_rad

    @property
    def upper_rad(self) -> FloatArray:
        return self.spec.upper_rad

    def _check_q(self, q: ArrayLike) -> FloatArray:
        a = np.asarray(q, dtype=np.float64).reshape(-1)
        if a.shape != (self.spec.n,):
            raise ValueError(f"q: expected shape ({self.spec.n},), got {np.shape(q)}")
        return a

    def _frames_floats(
        self, q: ArrayLike
    ) -> tuple[list[tuple[float, ...]], list[tuple[float, ...]], Mat3, tuple[float, ...]]:
        """Joint origins and axes (world frame), the flange's rotation (row-major) and origin,
        in Python floats (what :func:`joint_frames_reference` computes with matrices)."""
        qv = self._check_q(q).tolist()
        R: Mat3 = tuple(self.T_world_base.rotation.ravel().tolist())
        p: tuple[float, ...] = tuple(self.T_world_base.position_m.tolist())
        origins: list[tuple[float, ...]] = []
        axes: list[tuple[float, ...]] = []
        for (o, axis, plan), qi in zip(self._joint_plan, qv, strict=True):
            dx, dy, dz = mat_vec(R, *o)
            p = (p[0] + dx, p[1] + dy, p[2] + dz)
            origins.append(p)
            if plan is not None:  # R_axis leaves its own axis alone: sign * column i
                i, sign = plan
                R = _turned(R, i, sign * math.sin(qi), math.cos(qi))
                axes.append((sign * R[i], sign * R[3 + i], sign * R[6 + i]))
            else:
                R = mat_mul(R, _axis_angle(axis, qi))
                axes.append(mat_vec(R, *axis))
        fx, fy, fz = mat_vec(R, *self._flange_offset)
        return origins, axes, R, (p[0] + fx, p[1] + fy, p[2] + fz)

    def _tool_pose(self, R: Mat3, p_flange: tuple[float, ...]) -> Pose:
        T_world_flange = pose_from_arrays(np.array(p_flange), np.array(R).reshape(3, 3))
        return T_world_flange @ self.T_flange_tool

    def joint_frames(self, q: ArrayLike) -> tuple[list[FloatArray], list[FloatArray], Pose]:
        """World-frame joint origins (3,), joint axes (3,) and the tool pose."""
        origins, axes, R, p_flange = self._frames_floats(q)
        return (
            [np.array(o) for o in origins],
            [np.array(a) for a in axes],
            self._tool_pose(R, p_flange),
        )

    def fk(self, q: ArrayLike) -> Pose:
        """Tool pose in the world frame."""
        _, _, R, p_flange = self._frames_floats(q)
        return self._tool_pose(R, p_flange)

    def jacobian(self, q: ArrayLike) -> FloatArray:
        """Geometric Jacobian (6, n) of the tool point: rows [v (3); w (3)] in the world frame."""
        return self.fk_jacobian(q)[1]

    def fk_jacobian(self, q: ArrayLike) -> tuple[Pose, FloatArray]:
        origins, axes, R, p_flange = self._frames_floats(q)
        T = self._tool_pose(R, p_flange)
        t0, t1, t2 = T.position_m.tolist()
        rows: list[list[float]] = [[], [], [], [], [], []]
        for o, a in zip(origins, axes, strict=True):
            d0, d1, d2 = t0 - o[0], t1 - o[1], t2 - o[2]  # joint origin to the tool point
            a0, a1, a2 = a
            for r, v in enumerate(
                (a1 * d2 - a2 * d1, a2 * d0 - a0 * d2, a0 * d1 - a1 * d0, a0, a1, a2)
            ):
                rows[r].append(v)
        return T, np.array(rows)


class IKResult(NamedTuple):
    """q (n,) [rad]; the Jacobian (6, n) at the q where convergence was checked."""

    q: FloatArray
    converged: bool
    position_error_m: float
    rotation_error_rad: float
    iterations: int
    jacobian: FloatArray


def solve_ik(
    chain: Kinematics,
    T_world_tool: Pose,
    q_seed: ArrayLike,
    *,
    damping: float = 1e-3,
    tol_position_m: float = 1e-6,
    tol_rotation_rad: float = 1e-5,
    max_iterations: int = 100,
    max_step_rad: float = 0.2,
) -> IKResult:
    """Damped least squares: dq = J^T (J J^T + damping^2 I)^-1 e, clipped to the joint limits.

    Args:
        damping: Levenberg damping [m or rad]; keeps steps bounded near singularities.
        tol_position_m, tol_rotation_rad: Convergence tolerances; 1 um and 10 urad are far
            below the servo's tracking error and the sensor's resolution.
        max_step_rad: Largest joint change per iteration [rad].
    """
    lo, hi = chain.lower_rad, chain.upper_rad
    q = np.asarray(q_seed, dtype=np.float64).reshape(-1).copy()
    if q.shape != lo.shape:
        raise ValueError(f"q_seed: expected shape {lo.shape}, got {np.shape(q_seed)}")
    reg = damping**2 * np.eye(6)
    for it in range(1, max_iterations + 1):
        T, J = chain.fk_jacobian(q)
        e = pose_error(T_world_tool, T)
        ep, er = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
        if ep < tol_position_m and er < tol_rotation_rad:
            return IKResult(q, True, ep, er, it, J)
        dq = J.T @ np.linalg.solve(J @ J.T + reg, e)
        # Bounded steps: an IK call far from its seed must not jump across configurations.
        scale = max(1.0, float(np.max(np.abs(dq))) / max_step_rad)
        q = np.clip(q + dq / scale, lo, hi)
    T, J = chain.fk_jacobian(q)
    e = pose_error(T_world_tool, T)
    ep, er = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
    return IKResult(q, ep < tol_position_m and er < tol_rotation_rad, ep, er, max_iterations, J)

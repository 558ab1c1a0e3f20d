"""Emulation of an industrial position controller behind a 125 Hz streaming interface.

Each control cycle the client sends a target tool pose and the tool velocity it should have
there (Stream Motion style). The controller turns them into joint targets (IK, and the
Jacobian's damped pseudo-inverse for the velocity) and runs a joint-space reference filter,
critically damped with natural frequency ``omega = 2 / response_time_s``:

    qdd_r = omega^2 (q_T - q_r) + 2 omega (qd_T - qd_r)

clamped to the arm's joint velocity, acceleration and jerk limits and to the TCP speed cap.
A target that moves at v is therefore followed with no lag when its velocity is given, and
``v * response_time_s`` behind when it is not: the lag of a stock PD position controller that
the paper measured as 1-2 cm. The joint servo (in the MuJoCo model) tracks this reference.

Pure NumPy: the fake FANUC controller of the hardware tests could reuse it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vfal.kinematics.chain import Kinematics, solve_ik
from vfal.spatial import Pose

FloatArray = NDArray[np.float64]
REACH_M = 1.8  # bound on any joint axis to tool distance of the CRX-10iA/L with its tool [m]


class ReferenceFilter:
    """The controller's joint reference (q_r, qd_r, qdd_r) and its limited second-order filter.

    Args:
        chain: Arm kinematics with the tool (NumPy chain, or the simulator's MuJoCo one).
        response_time_s: Lag time 2/omega [s].
        velocity_limit_rad_s, acceleration_limit_rad_s2, jerk_limit_rad_s3: (6,) limits.
        tcp_speed_cap_m_s: Collaborative TCP speed cap [m/s] (750 mm/s on the CRX).
        q0: (6,) initial joint positions [rad].
    """

    def __init__(
        self,
        chain: Kinematics,
        response_time_s: float,
        velocity_limit_rad_s: FloatArray,
        acceleration_limit_rad_s2: FloatArray,
        jerk_limit_rad_s3: FloatArray,
        tcp_speed_cap_m_s: float,
        q0: FloatArray,
    ):
        if response_time_s <= 0:
            raise ValueError(f"response_time_s must be > 0, got {response_time_s}")
        self.chain = chain
        self.omega = 2.0 / response_time_s
        self.v_max = np.asarray(velocity_limit_rad_s, float)
        self.a_max = np.asarray(acceleration_limit_rad_s2, float)
        self.j_max = np.asarray(jerk_limit_rad_s3, float)
        self.tcp_cap = float(tcp_speed_cap_m_s)
        self.reset(q0)

    def reset(self, q0: FloatArray) -> None:
        self.q = np.array(q0, float)
        self.qd = np.zeros_like(self.q)
        self.qdd = np.zeros_like(self.q)
        self.q_target = self.q.copy()
        self.qd_target = np.zeros_like(self.q)

    def set_target(self, T_world_tool: Pose, twist_world: FloatArray) -> bool:
        """Joint targets from a tool pose and terminal twist; False if IK did not converge
        (the previous target is then kept, as a real controller refuses an unreachable pose)."""
        # Warm-started from the previous target, a few iterations track a smoothly moving pose.
        res = solve_ik(self.chain, T_world_tool, self.q_target, max_iterations=8)
        if not res.converged or not np.all(np.isfinite(res.q)):
            return False
        J = self.chain.jacobian(res.q)
        damp = 1e-4  # [m] keeps the pseudo-inverse bounded near singular poses
        qd = J.T @ np.linalg.solve(J @ J.T + damp**2 * np.eye(6), np.asarray(twist_world, float))
        self.q_target = res.q
        self.qd_target = np.clip(qd, -self.v_max, self.v_max)
        return True

    def advance(self, dt_s: float) -> None:
        """Integrates the reference over ``dt_s`` (one semi-implicit Euler step: at the
        controller's omega of about 10 rad/s and an 8 ms period, omega dt = 0.08)."""
        h = dt_s
        w = self.omega
        jh = self.j_max * h
        a_des = w * w * (self.q_target - self.q) + 2.0 * w * (self.qd_target - self.qd)
        a = self.qdd + np.minimum(np.maximum(a_des - self.qdd, -jh), jh)
        a = np.minimum(np.maximum(a, -self.a_max), self.a_max)
        qd = np.minimum(np.maximum(self.qd + a * h, -self.v_max), self.v_max)
        self.qdd = (qd - self.qd) / h
        self.qd = qd
        self.q = self.q + qd * h
        # TCP cap: scale the joint velocity if the tool would exceed it. No joint is farther
        # than REACH_M from the tool, so below that bound the Jacobian is not needed.
        if float(np.abs(qd).sum()) * REACH_M > self.tcp_cap:
            v_tcp = self.chain.jacobian(self.q)[:3] @ self.qd
            speed = float(np.linalg.norm(v_tcp))
            if speed > self.tcp_cap:
                self.qd *= self.tcp_cap / speed

"""Joint set-points streamed toward a target, within joint and TCP speed limits at every step.

A driver that streams joint angles to a controller which checks their finite differences
(FANUC's Stream Motion alarms on joint velocity, acceleration and jerk, MOTN-609/610/611, and
on the TCP speed, SYST-323) holds one :class:`JointStreamer`. Two threads share it:

* the runtime's thread sets the target: a tool pose and twist (IK seeded at the previous
  target, a damped-least-squares feed-forward joint rate from the twist) or joint angles. A
  non-finite target, or one the IK does not solve, is refused and counted; the previous
  target stays;
* the driver's cycle thread calls :meth:`JointStreamer.advance` once per emitted set-point.
  It moves the set-point toward the latest target with :mod:`vfal.safety.jerk_limiter`, so
  that velocity, acceleration and jerk (as finite differences of the emitted angles) stay
  within the limits, and brakes to rest instead while the caller is stopping or the target is
  older than ``target_timeout_s`` (the runtime went quiet).

The TCP speed cap is held in three layers: the joint velocity limits are scaled so that the
TCP cannot pass the cap in any direction (the TCP speed is at most sum_i |J_v,i| |qdot_i|);
the desired joint velocity is scaled so that the TCP aims at ``TCP_SOFT_CAP_FRACTION`` of the
cap; a step whose TCP displacement would still exceed the cap is replaced by a braking step.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vfal.kinematics import Chain, solve_ik
from vfal.safety.jerk_limiter import (
    AxisLimits,
    TrackerState,
    brake_step,
    desired_velocity,
    velocity_step,
)
from vfal.spatial import Pose

FloatArray = NDArray[np.float64]

TCP_SOFT_CAP_FRACTION = 0.85
"""The tracker aims at this fraction of the TCP cap; the rest absorbs the lag of the
jerk-limited velocity loop and the curvature of the joint-to-TCP map."""

TCP_SCALE_REFRESH_CYCLES = 5
"""Set-points between refreshes of the TCP velocity scale (40 ms at 125 Hz): the Jacobian's
column norms change slowly with the pose."""

IK_MAX_ITERATIONS = 20
"""IK iterations per pose target (~0.7 ms each, in the caller's thread); a target not solved
within them is refused and counted in ``ik_failures``."""

IK_TOL_POSITION_M = 1e-6
IK_TOL_ROTATION_RAD = 1e-5
"""1 um / 10 urad: far below what the arm resolves; each IK iteration costs ~0.7 ms of the
8 ms cycle, so a tighter tolerance would buy nothing but time."""

FEED_FORWARD_DAMPING = 1e-3
"""Damping of the feed-forward's least squares [m or rad], as solve_ik's: bounded joint rates
near singularities."""

AT_REST_RAD_S = 1e-6
"""A stop is done once every joint is slower than this [rad/s]: 0.06 mdeg/s, far below any
threshold table's resolution."""


@dataclass
class JointStreamerStats:
    """Counters of a :class:`JointStreamer` (a driver's session counters may extend them).

    Attributes:
        tcp_speed_interventions: Steps replaced by a braking step at the TCP cap.
        tcp_scaled_cycles: Steps with the joint velocity limits scaled for the TCP cap.
        command_timeouts: Steps braked because the target was stale (not while stopping).
        ik_failures: Pose targets refused because the IK did not converge.
        rejected_targets: Targets refused as non-finite or of the wrong shape.
    """

    tcp_speed_interventions: int = 0
    tcp_scaled_cycles: int = 0
    command_timeouts: int = 0
    ik_failures: int = 0
    rejected_targets: int = 0


class StreamStep(NamedTuple):
    """One emitted set-point: the tracker's ``state`` (position [rad], velocity [rad/s],
    acceleration [rad/s^2], (n,) each), and ``done``: stopping and at rest."""

    state: TrackerState
    done: bool


class JointStreamer:
    """The target, the tracker state and the TCP-scaled limits of one joint stream.

    :meth:`set_pose_target` and :meth:`set_joint_target` may be called from any thread, and
    :meth:`advance` from one other: the target is handed over under a lock. The tracker state
    is the cycle thread's alone.

    Args:
        chain: Arm kinematics with the tool whose speed is capped.
        limits: Joint limits the set-points must stay within (velocity [rad/s], acceleration
            [rad/s^2], jerk [rad/s^3], (n,) each), margins already applied.
        tcp_cap_m_s: TCP speed the set-points must stay under [m/s].
        dt_s: Time between set-points [s].
        q_start_rad: Where the arm rests at the start, (n,) [rad]; also the first target.
        tau_position_s, tau_velocity_s: Tracker time constants [s]
            (:func:`vfal.safety.jerk_limiter.desired_velocity`, ``velocity_step``).
        target_timeout_s: A target older than this is stale: brake to rest [s].
        stats: Counters to count in (a fresh :class:`JointStreamerStats` if None).
        monotonic_s: The time base of the targets' stamps and of ``advance``'s ``now_s`` [s].
    """

    def __init__(
        self,
        chain: Chain,
        limits: AxisLimits,
        tcp_cap_m_s: float,
        dt_s: float,
        q_start_rad: ArrayLike,
        *,
        tau_position_s: float,
        tau_velocity_s: float,
        target_timeout_s: float,
        stats: JointStreamerStats | None = None,
        monotonic_s: Callable[[], float] = time.monotonic,
    ) -> None:
        n = chain.spec.n
        if limits.velocity.shape != (n,):
            raise ValueError(f"limits: expected {n} joints, got {limits.velocity.shape[0]}")
        for name, value in (
            ("tcp_cap_m_s", tcp_cap_m_s),
            ("dt_s", dt_s),
            ("tau_position_s", tau_position_s),
            ("tau_velocity_s", tau_velocity_s),
            ("target_timeout_s", target_timeout_s),
        ):
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"{name}: {value} must be finite and > 0")
        q0 = np.array(q_start_rad, dtype=np.float64).reshape(-1)
        if q0.shape != (n,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"q_start_rad: expected {n} finite angles, got {q0}")
        self.chain = chain
        self.limits = limits
        self.tcp_cap_m_s = float(tcp_cap_m_s)
        self.dt_s = float(dt_s)
        self.tau_position_s = float(tau_position_s)
        self.tau_velocity_s = float(tau_velocity_s)
        self.target_timeout_s = float(target_timeout_s)
        self.stats = stats if stats is not None else JointStreamerStats()
        self._monotonic_s = monotonic_s
        self._n = n
        spec = chain.spec
        # No point of the arm is farther than this from any joint axis: bounds the TCP speed
        # by sum(|qdot_i|) * reach without a Jacobian (a TCP limit that cannot bind is skipped).
        self._reach_bound_m = (
            sum(float(np.linalg.norm(j.origin_m)) for j in spec.joints)
            + float(np.linalg.norm(spec.flange_offset_m))
            + float(np.linalg.norm(chain.T_flange_tool.position_m))
        )
        self._lock = threading.Lock()
        self._q_target: FloatArray = q0.copy()
        self._qdot_ff: FloatArray = np.zeros(n)
        self._target_time_s = monotonic_s()
        self._state = TrackerState.at_rest(q0)
        self._tcp_scale = 1.0
        self._tcp_scale_cycles = 0
        self._lim_tcp: AxisLimits | None = None  # ``limits`` with the TCP velocity scale

    @property
    def state(self) -> TrackerState:
        """The last emitted set-point (the start at rest before the first :meth:`advance`)."""
        return self._state

    def set_pose_target(self, T_base_tool_target: Pose, twist_base_tool: ArrayLike) -> bool:
        """Aims at the joint angles of a tool pose, with the joint rate of its twist as
        feed-forward.

        Args:
            T_base_tool_target: The tool pose in the base frame.
            twist_base_tool: The target's twist (v [m/s], w [rad/s]) in the base frame, (6,).

        Returns:
            False (counted; the previous target stays) if the pose or twist is not finite or
            the twist not (6,) (``rejected_targets``), or the IK did not converge within
            ``IK_MAX_ITERATIONS`` from the previous target (``ik_failures``).
        """
        twist = np.asarray(twist_base_tool, dtype=np.float64).reshape(-1)
        if (
            not T_base_tool_target.is_finite()
            or twist.shape != (6,)
            or not np.all(np.isfinite(twist))
        ):
            self.stats.rejected_targets += 1
            return False
        with self._lock:
            seed = self._q_target
        ik = solve_ik(
            self.chain,
            T_base_tool_target,
            seed,
            tol_position_m=IK_TOL_POSITION_M,
            tol_rotation_rad=IK_TOL_ROTATION_RAD,
            max_iterations=IK_MAX_ITERATIONS,
        )
        if not ik.converged:
            self.stats.ik_failures += 1
            return False
        qdot_ff = np.zeros(self._n)
        if np.any(twist != 0.0):
            J = self.chain.jacobian(ik.q)
            reg = FEED_FORWARD_DAMPING**2 * np.eye(6)
            qdot_ff = J.T @ np.linalg.solve(J @ J.T + reg, twist)
        with self._lock:
            self._q_target = ik.q
            self._qdot_ff = qdot_ff
            self._target_time_s = self._monotonic_s()
        return True

    def set_joint_target(self, q_target_rad: ArrayLike, qdot_ff_rad_s: ArrayLike) -> bool:
        """Aims at joint angles (clipped to the joint range) with a feed-forward joint rate.

        Args:
            q_target_rad: (n,) [rad].
            qdot_ff_rad_s: (n,) [rad/s].

        Returns:
            False (counted in ``rejected_targets``; the previous target stays) if ``q`` is not
            (n,) or either is not finite.
        """
        q = np.asarray(q_target_rad, dtype=np.float64).reshape(-1)
        qd = np.asarray(qdot_ff_rad_s, dtype=np.float64).reshape(-1)
        if q.shape != (self._n,) or not np.all(np.isfinite(q)) or not np.all(np.isfinite(qd)):
            self.stats.rejected_targets += 1
            return False
        lo, hi = self.chain.spec.lower_rad, self.chain.spec.upper_rad
        with self._lock:
            self._q_target = np.clip(q, lo, hi)
            self._qdot_ff = qd
            self._target_time_s = self._monotonic_s()
        return True

    def advance(self, now_s: float, stopping: bool) -> StreamStep:
        """The next set-point, ``dt_s`` after the previous one.

        Args:
            now_s: The time on ``monotonic_s`` that the target's age is taken at [s].
            stopping: Brake to rest whatever the target; ``done`` once at rest.
        """
        lim = self._tcp_scaled_limits()
        with self._lock:
            q_t, qd_ff, t_set = self._q_target, self._qdot_ff.copy(), self._target_time_s
        stale = now_s - t_set > self.target_timeout_s
        if stale and not stopping:
            self.stats.command_timeouts += 1
        prev = self._state
        if stopping or stale:
            nxt = brake_step(prev, lim, self.dt_s, tau_velocity_s=self.tau_velocity_s)
        else:
            v_des = desired_velocity(prev, q_t, qd_ff, lim, tau_position_s=self.tau_position_s)
            # Scale the joint velocity so that the TCP's stays under the soft cap; the
            # velocity loop does not overshoot v_des, so the hard cap below is a last resort.
            soft_cap = self.tcp_cap_m_s * TCP_SOFT_CAP_FRACTION
            if float(np.sum(np.abs(v_des))) * self._reach_bound_m > soft_cap:
                tcp_des = float(np.linalg.norm(self.chain.jacobian(prev.position)[:3] @ v_des))
                if tcp_des > soft_cap:
                    v_des = v_des * (soft_cap / tcp_des)
            nxt = velocity_step(prev, v_des, lim, self.dt_s, self.tau_velocity_s)
            if self._tcp_speed_m_s(prev.position, nxt.position) > self.tcp_cap_m_s:
                self.stats.tcp_speed_interventions += 1
                nxt = brake_step(prev, lim, self.dt_s, tau_velocity_s=self.tau_velocity_s)
        self._state = nxt
        done = stopping and bool(np.all(np.abs(nxt.velocity) < AT_REST_RAD_S))
        return StreamStep(nxt, done)

    def _tcp_scaled_limits(self) -> AxisLimits:
        """``limits`` with the velocity limits scaled so that the TCP cannot pass the cap in
        any direction: the TCP speed is at most sum_i |J_v,i| |qdot_i|, so limits whose
        weighted sum stays under the cap keep it there whatever the joints do (conservative).
        The scale is refreshed every TCP_SCALE_REFRESH_CYCLES steps; the limits are rebuilt
        only when it changes. Without it the tracker, bound by the jerk limit, overshoots a
        TCP-scaled velocity target: the wire passed a 250 mm/s cell cap at 309 mm/s."""
        lim = self.limits
        if self._tcp_scale_cycles <= 0:
            J = self.chain.jacobian(self._state.position)[:3]
            bound = float(np.sqrt(np.add.reduce(J * J, axis=0)) @ lim.velocity)
            scale = min(1.0, self.tcp_cap_m_s / bound) if bound > 0 else 1.0
            if scale != self._tcp_scale or self._lim_tcp is None:
                self._tcp_scale = scale
                self._lim_tcp = (
                    lim
                    if scale >= 1.0
                    else AxisLimits(lim.velocity * scale, lim.acceleration, lim.jerk)
                )
            self._tcp_scale_cycles = TCP_SCALE_REFRESH_CYCLES
        self._tcp_scale_cycles -= 1
        if self._tcp_scale < 1.0:
            self.stats.tcp_scaled_cycles += 1
        assert self._lim_tcp is not None
        return self._lim_tcp

    def _tcp_speed_m_s(self, q0: FloatArray, q1: FloatArray) -> float:
        """The TCP speed of the step q0 -> q1 [m/s] (finite difference of FK), or a bound of
        it that is already under the cap."""
        bound = float(np.sum(np.abs(q1 - q0))) * self._reach_bound_m / self.dt_s
        if bound <= self.tcp_cap_m_s:
            return bound
        p0 = self.chain.fk(q0).position_m
        p1 = self.chain.fk(q1).position_m
        return float(np.linalg.norm(p1 - p0)) / self.dt_s

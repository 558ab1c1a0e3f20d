"""A discrete velocity-, acceleration- and jerk-limited tracker (per axis, vectorised).

Used where a limit must hold *exactly* on the finite differences of the positions we emit:
the Stream Motion client (joint angles, checked by the controller as MOTN-609/610/611) and the
safety layer (TCP position). With positions ``q_k`` emitted every ``dt`` the limits are on

    v_k = (q_k - q_{k-1}) / dt,   a_k = (v_k - v_{k-1}) / dt,   j_k = (a_k - a_{k-1}) / dt,

which is exactly how the fake controller checks them. Each step picks ``a_k`` in

    [a_{k-1} - J dt, a_{k-1} + J dt]  ∩  [-A, A]  ∩  [a_lo(v), a_hi(v)],

where ``a_hi`` keeps ``v_{k-1} + 2 a dt + a^2 / (2 J) <= V``: the velocity reached after ramping
the acceleration back to zero at the jerk limit stays within ``V``. That bound is invariant
(if it held at step k, ``a_k - J dt`` satisfies it at step k+1), so the box is never empty and
no limit is ever traded against another. Inside the box the step follows a desired velocity

    v_des = clip(v_ff + clip(e / tau_p, +-v_brake(|e|)), +-V),
    a_des = clip((v_des - v) / tau_v, +-sqrt(2 J |v_des - v|)),

(proportional near the target, limited far from it by the speed from which a jerk-limited stop
at ``A_b = A / 2`` fits in ``|e|``, and the acceleration capped so that it can be ramped back to
zero before ``v_des`` is passed).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class AxisLimits:
    """Per-axis limits, all positive, (n,) each.

    Attributes:
        velocity: [unit/s].
        acceleration: [unit/s^2].
        jerk: [unit/s^3].
    """

    velocity: FloatArray
    acceleration: FloatArray
    jerk: FloatArray

    def __post_init__(self) -> None:
        n = None
        for name in ("velocity", "acceleration", "jerk"):
            a = np.asarray(getattr(self, name), dtype=np.float64).reshape(-1)
            if not np.all(np.isfinite(a) & (a > 0)):
                raise ValueError(f"{name}: every limit must be finite and > 0, got {a}")
            if n is not None and a.shape != (n,):
                raise ValueError(f"{name}: expected shape ({n},), got {a.shape}")
            n = a.shape[0]
            object.__setattr__(self, name, a)

    def scaled(self, factor: float) -> AxisLimits:
        """All three limits times ``factor`` (a safety margin below the hard limits)."""
        return AxisLimits(self.velocity * factor, self.acceleration * factor, self.jerk * factor)


class TrackerState(NamedTuple):
    """Position [unit], velocity [unit/s], acceleration [unit/s^2] of the emitted signal, (n,)."""

    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray

    @staticmethod
    def at_rest(position: ArrayLike) -> TrackerState:
        q = np.array(position, dtype=np.float64).reshape(-1)
        return TrackerState(q, np.zeros_like(q), np.zeros_like(q))


def acceleration_box(
    state: TrackerState, limits: AxisLimits, dt_s: float
) -> tuple[FloatArray, FloatArray]:
    """The admissible accelerations (lo, hi) for the next step, see the module docstring."""
    v, a = state.velocity, state.acceleration
    V, A, J = limits.velocity, limits.acceleration, limits.jerk
    # v + 2 a dt + a^2/(2J) <= V  <=>  a <= J (-2 dt + sqrt(4 dt^2 + 2 (V - v) / J))
    hi_v = J * (-2.0 * dt_s + np.sqrt(np.maximum(4.0 * dt_s**2 + 2.0 * (V - v) / J, 0.0)))
    lo_v = -J * (-2.0 * dt_s + np.sqrt(np.maximum(4.0 * dt_s**2 + 2.0 * (V + v) / J, 0.0)))
    lo = np.maximum.reduce([a - J * dt_s, -A, lo_v])
    hi = np.minimum.reduce([a + J * dt_s, A, hi_v])
    # Only reachable if the state was not produced by this tracker; then the jerk bound wins.
    lo = np.minimum(lo, hi)
    return lo, hi


def braking_velocity(distance: FloatArray, a_brake: FloatArray, jerk: FloatArray) -> FloatArray:
    """The speed from which a jerk-limited stop at deceleration ``a_brake`` needs at most
    ``distance``: solves ``d = v^2 / (2 A_b) + v A_b / J`` (ramp-in time A_b/J at speed v)."""
    t_ramp = a_brake / jerk
    v: FloatArray = a_brake * (-t_ramp + np.sqrt(t_ramp**2 + 2.0 * distance / a_brake))
    return v


def desired_velocity(
    state: TrackerState,
    target: ArrayLike,
    velocity_ff: ArrayLike,
    limits: AxisLimits,
    *,
    tau_position_s: float,
) -> FloatArray:
    """``v_des`` of the module docstring: feed-forward plus a braking-limited position loop.

    Args:
        tau_position_s: Time constant of the position loop [s] (a few cycles).
    """
    e = np.asarray(target, dtype=np.float64) - state.position
    v_brake = braking_velocity(np.abs(e), 0.5 * limits.acceleration, limits.jerk)
    v_fb = np.clip(e / tau_position_s, -v_brake, v_brake)
    V = limits.velocity
    out: FloatArray = np.clip(np.asarray(velocity_ff, dtype=np.float64) + v_fb, -V, V)
    return out


def velocity_step(
    state: TrackerState, v_des: ArrayLike, limits: AxisLimits, dt_s: float, tau_velocity_s: float
) -> TrackerState:
    """One step toward velocity ``v_des`` (n,) inside :func:`acceleration_box`.

    Args:
        tau_velocity_s: Time constant of the velocity loop [s] (>= dt).
    """
    dv = np.asarray(v_des, dtype=np.float64) - state.velocity
    # The acceleration that can still be ramped to zero (at the jerk limit) before v_des is
    # passed; without this cap the velocity overshoots and rings.
    a_cap = np.sqrt(2.0 * limits.jerk * np.abs(dv))
    a_des = np.clip(dv / tau_velocity_s, -a_cap, a_cap)
    lo, hi = acceleration_box(state, limits, dt_s)
    a_new = np.clip(a_des, lo, hi)
    v_new = state.velocity + a_new * dt_s
    return TrackerState(state.position + v_new * dt_s, v_new, a_new)


def track_step(
    state: TrackerState,
    target: ArrayLike,
    velocity_ff: ArrayLike,
    limits: AxisLimits,
    dt_s: float,
    *,
    tau_position_s: float,
    tau_velocity_s: float,
) -> TrackerState:
    """One step toward ``target`` (n,) with feed-forward velocity ``velocity_ff`` (n,)."""
    v_des = desired_velocity(state, target, velocity_ff, limits, tau_position_s=tau_position_s)
    return velocity_step(state, v_des, limits, dt_s, tau_velocity_s)


def brake_step(
    state: TrackerState, limits: AxisLimits, dt_s: float, *, tau_velocity_s: float
) -> TrackerState:
    """One step of a jerk-limited deceleration toward zero velocity (target ignored)."""
    return velocity_step(state, np.zeros_like(state.velocity), limits, dt_s, tau_velocity_s)

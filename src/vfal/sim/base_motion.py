"""Setpoint generators that move the bases (pure NumPy).

Each generator gives, at the simulator's inner rate, the setpoint of the base's drive along its
joint axes [m]. The physics in between (cable elasticity, track friction, servo stiffness) is
MuJoCo's: the base's actual motion departs from the setpoint under contact.

* ``cable_1d``: the cable's far end moves at constant speed (per-trial jitter).
* ``motor_3d``: a preprogrammed piecewise-linear velocity profile with direction changes,
  acceleration-limited at each change, repeating.
* ``human_2d``: a smooth random velocity (Ornstein-Uhlenbeck, correlation time tau), pulled
  back when it strays past the excursion limit.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vfal.scenario.schema import BaseConfig

FloatArray = NDArray[np.float64]
MM = 1e-3


class BaseDrive:
    """Setpoint of the base drive, advanced in fixed steps.

    Args:
        cfg: The scenario's base section.
        n_axes: Number of base joints (0 for the fixed base).
        rng: Source of the per-trial draws (speed jitter, phase, random velocity).
    """

    def __init__(self, cfg: BaseConfig, n_axes: int, rng: np.random.Generator):
        self.cfg = cfg
        self.n = n_axes
        self.rng = rng
        self.t = 0.0
        off = cfg.start_offset_mm
        self.start_m = rng.uniform(off.low, off.high, size=n_axes) * MM
        self.setpoint_m = self.start_m.copy()
        self.velocity_m_s = np.zeros(n_axes)
        self._kind = cfg.kind
        if cfg.kind == "cable_1d":
            c = cfg.cable
            jitter = rng.uniform(-c.speed_jitter, c.speed_jitter)
            direction = rng.choice([-1.0, 1.0])
            self._cable_speed = direction * c.speed_mm_s * (1.0 + jitter) * MM
            # Upstream along the drawn direction (no draw of its own: the streams are as before).
            upstream_m = c.speed_mm_s * c.start_upstream_s * MM
            self.start_m = self.start_m - direction * upstream_m
            self.setpoint_m = self.start_m.copy()
            # Constant: set once, not on every step, and so is its step v dt (for the last dt).
            self.velocity_m_s[:] = self._cable_speed
            self._cable_dt_s = np.nan
            self._cable_step_m = self.velocity_m_s
        elif cfg.kind == "motor_3d":
            m = cfg.motor
            self._scale = rng.uniform(m.speed_scale.low, m.speed_scale.high)
            self._durations = np.array([s.duration_s for s in m.segments])
            self._velocities = np.array([s.velocity_mm_s for s in m.segments]) * MM * self._scale
            # The profile's period and segment ends (the same numbers on every step).
            self._period_s = float(np.sum(self._durations))
            self._ends_s = np.cumsum(self._durations)
            self.t = rng.uniform(m.start_phase_s.low, m.start_phase_s.high)
            self.velocity_m_s = self._segment_velocity(self.t)
        elif cfg.kind == "human_2d":
            h = cfg.human
            self.velocity_m_s = rng.normal(0.0, h.speed_rms_mm_s * MM, size=n_axes)

    def _segment_velocity(self, t: float) -> FloatArray:
        tau = t % self._period_s
        k = int(np.searchsorted(self._ends_s, tau, side="right"))
        v: FloatArray = self._velocities[min(k, len(self._durations) - 1)]
        return v.copy()

    def advance(self, dt_s: float) -> FloatArray:
        """Moves the setpoint on by ``dt_s``; returns it (n_axes,) [m]."""
        kind = self._kind
        if kind == "cable_1d":
            if dt_s != self._cable_dt_s:
                self._cable_dt_s, self._cable_step_m = dt_s, self.velocity_m_s * dt_s
            self.setpoint_m = self.setpoint_m + self._cable_step_m
            self.t += dt_s
            return self.setpoint_m
        if kind == "motor_3d":
            target = self._segment_velocity(self.t + dt_s)
            a_max = self.cfg.motor.acceleration_mm_s2 * MM
            dv = np.clip(target - self.velocity_m_s, -a_max * dt_s, a_max * dt_s)
            self.velocity_m_s = self.velocity_m_s + dv
        elif kind == "human_2d":
            h = self.cfg.human
            tau = h.correlation_time_s
            sigma = h.speed_rms_mm_s * MM
            lim = h.max_excursion_mm * MM
            excess = self.setpoint_m - np.clip(self.setpoint_m, -lim, lim)
            self.velocity_m_s = (
                self.velocity_m_s
                - (self.velocity_m_s / tau) * dt_s
                - 4.0 * excess / tau**2 * dt_s  # spring back at omega = 2 / tau beyond the limit
                + sigma * np.sqrt(2.0 * dt_s / tau) * self.rng.standard_normal(self.n)
            )
        self.setpoint_m = self.setpoint_m + self.velocity_m_s * dt_s
        self.t += dt_s
        return self.setpoint_m

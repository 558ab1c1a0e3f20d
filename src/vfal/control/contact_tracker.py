"""Contact tracking: the held nut's lateral position and velocity from the wrist force.

Once the nut's fins are in the bore the hole holds the nut laterally, and the compliant gripper
joins it to the tool: the lateral contact force is the gripper's spring, ``F_xy = k (n_xy -
t_xy)`` with ``t`` the tool point (the nut's rest place on the tool) and ``n`` the nut (project
convention: F is the reaction on the tool, so the spring pulls the tool toward the nut). Every
force sample is then a measurement of where the nut, and so the hole, is now,

    n_xy = t_xy + F_xy / k,

with no camera latency: the vision estimate arrives 80 ms after its capture, this one in the
same cycle. A constant-velocity Kalman filter per lateral axis (white acceleration of spectral
density ``q``, measurement noise ``r``: the force noise over k and the nut's play in the bore)
turns the measurements into the nut's velocity, which replaces the vision filter's lateral
velocity in the terminal twist while the nut is engaged. (Beyond the paper; docs/control.md,
"VFAL+".)

Units: millimetres and seconds (the task frame N's), Python floats: one update per control
cycle on the controller's hot path.
"""

from __future__ import annotations

import math


class ContactTracker:
    """Two independent constant-velocity filters (N's x and y) sharing one covariance.

    Args:
        accel_psd_mm2_s3: White-acceleration spectral density q [mm^2/s^3].
        measurement_std_mm: Std of one measurement n_xy [mm].
        initial_speed_std_mm_s: Std of the initial velocity about the one given to
            :meth:`start` (the vision filter's, which lags a manoeuvre) [mm/s].
    """

    def __init__(
        self, accel_psd_mm2_s3: float, measurement_std_mm: float, initial_speed_std_mm_s: float
    ) -> None:
        for name, value in (
            ("accel_psd_mm2_s3", accel_psd_mm2_s3),
            ("measurement_std_mm", measurement_std_mm),
            ("initial_speed_std_mm_s", initial_speed_std_mm_s),
        ):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"ContactTracker: {name} must be finite and > 0, got {value}")
        self._q = accel_psd_mm2_s3
        self._r = measurement_std_mm**2
        self._v0_var = initial_speed_std_mm_s**2
        self.reset()

    def reset(self) -> None:
        """Not engaged: :meth:`update` does nothing until :meth:`start`."""
        self.engaged = False
        self._t = 0.0
        self._x = (0.0, 0.0)
        self._v = (0.0, 0.0)
        self._P = (0.0, 0.0, 0.0)  # P00, P01, P11 (shared by both axes)

    @property
    def velocity_mm_s(self) -> tuple[float, float]:
        """The filtered lateral velocity (x, y) [mm/s] (zero before :meth:`start`)."""
        return self._v

    @property
    def covariance(self) -> tuple[float, float, float]:
        """(P00 [mm^2], P01 [mm^2/s], P11 [mm^2/s^2]) of either axis after the last update."""
        return self._P

    @property
    def position_mm(self) -> tuple[float, float]:
        """The filtered nut position (x, y) [mm]."""
        return self._x

    def start(self, t_s: float, x_mm: float, y_mm: float, vx_mm_s: float, vy_mm_s: float) -> None:
        """Engages at the measurement (x, y) with the prior velocity (vx, vy)."""
        self.engaged = True
        self._t = t_s
        self._x = (x_mm, y_mm)
        self._v = (vx_mm_s, vy_mm_s)
        self._P = (self._r, 0.0, self._v0_var)

    def update(self, t_s: float, x_mm: float, y_mm: float) -> tuple[float, float]:
        """Predicts to ``t_s`` and folds in the measurement (x, y); returns the velocity.

        The scalar Kalman filter of a constant-velocity state with white acceleration:
        predict x += v dt, P00 += dt (2 P01 + dt P11) + q dt^3 / 3, P01 += dt P11 + q dt^2 / 2,
        P11 += q dt; update with the gains P00 / S and P01 / S, S = P00 + r."""
        if not self.engaged:
            return self._v
        dt = t_s - self._t
        if dt < 0.0:
            raise ValueError(f"ContactTracker.update: time went back by {-dt} s")
        q = self._q
        a, c, d = self._P
        a = a + dt * (2.0 * c + dt * d) + q * dt**3 / 3.0
        c = c + dt * d + q * dt * dt / 2.0
        d = d + q * dt
        s = a + self._r
        k0, k1 = a / s, c / s
        (x0, x1), (v0, v1) = self._x, self._v
        x0, x1 = x0 + v0 * dt, x1 + v1 * dt
        e0, e1 = x_mm - x0, y_mm - x1
        self._x = (x0 + k0 * e0, x1 + k0 * e1)
        self._v = (v0 + k1 * e0, v1 + k1 * e1)
        self._P = (a * (1.0 - k0), c * (1.0 - k0), d - k1 * c)
        self._t = t_s
        return self._v

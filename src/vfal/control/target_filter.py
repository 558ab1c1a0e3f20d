"""Latency-compensated constant-velocity Kalman filter of the hole pose (paper: Asynchronous
Visual Referencing).

Noise model: each of six coordinates ``z = [x, y, z (m, base frame), r (3, rad)]`` is an
independent constant-velocity process driven by white acceleration of spectral density ``q``
(``accel_psd_m2_s3`` for position, ``ang_accel_psd_rad2_s3`` for rotation), observed with white
noise of std ``position_noise_std_m`` / ``rotation_noise_std_rad``. ``r`` is the rotation vector
of ``R_ref' R_base_hole``, the hole's rotation relative to a reference orientation ``R_ref``
taken from the first estimate (the hole turns by a few degrees at most, so the rotation vector is
a good chart and its rate is the body angular velocity; ``omega_base ~= R_ref r_dot``).

Latency: an estimate is folded in **at its capture time** and the filter then predicts to the
execution time asked for, so a target seen with latency L is not lagged by v L. Estimates arrive
late and possibly out of order:

* newer capture time than the filter's: predicted forward and folded in (normal case);
* older than the filter's but inside ``history_window_s``: the filter is rewound to the snapshot
  before it and the stored estimates are re-folded in capture order (exact, not approximate);
* older than the window or than every stored estimate (e.g. the one the filter was
  initialised on), or ``now - capture > stale_age_s`` on arrival: dropped as stale;
* ``lost`` flag (the estimator says it lost the object): no pose is used; tracking is reported
  lost until an estimate captured later than the flag is accepted;
* gating: an estimate whose innovation exceeds the chi^2 gate (position or rotation block) is
  rejected as an outlier; after ``max_consecutive_rejections`` in a row the filter re-initialises
  on the newest (the target really moved).

With ``compensate_latency=False`` estimates are folded in at their *arrival* time instead (the
uncompensated variant, used by the synchronous methods and to show the v L error).
"""

from __future__ import annotations

import bisect
import math
from enum import StrEnum
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from vfal.control.config import TargetFilterConfig
from vfal.interfaces import TargetObservation
from vfal.spatial.so3 import Mat3, Vec3, exp3, log3, mat_mul, mat_mul_tn, mat_vec

FloatArray = NDArray[np.float64]


class ObservationOutcome(StrEnum):
    """What the filter did with an estimate."""

    ACCEPTED = "accepted"
    ACCEPTED_OUT_OF_ORDER = "accepted_out_of_order"
    INITIALISED = "initialised"
    REJECTED_OUTLIER = "rejected_outlier"
    STALE = "stale"
    LOST = "lost"
    INVALID = "invalid"


class TargetPrediction(NamedTuple):
    """The hole predicted at one time, base frame.

    Attributes:
        position_m: (3,) hole origin [m].
        rotation: (3, 3) R_base_hole.
        twist: (6,) [v m/s, w rad/s] of the hole (read-only: shared until the next estimate).
    """

    position_m: FloatArray
    rotation: FloatArray
    twist: FloatArray

    @property
    def velocity_m_s(self) -> FloatArray:
        """(3,) [m/s]."""
        return self.twist[:3]

    @property
    def angular_velocity_rad_s(self) -> FloatArray:
        """(3,) [rad/s]."""
        return self.twist[3:]


class TrackingHealth(NamedTuple):
    """Health of the tracking at one time.

    Attributes:
        initialised: An estimate has been accepted since the last reset.
        lost: Not initialised, flagged lost by the estimator, or the newest accepted estimate is
            older than ``lost_timeout_s``.
        age_s: now - capture time of the newest accepted estimate [s] (inf if none).
        nis_ema: Smoothed normalised innovation squared of the position block (3 dof: ~3 when
            the noise model is right, larger when the target is less predictable than modelled).
        n_accepted, n_rejected, n_stale, n_out_of_order, n_lost: Counters since construction.
    """

    initialised: bool
    lost: bool
    age_s: float
    nis_ema: float
    n_accepted: int
    n_rejected: int
    n_stale: int
    n_out_of_order: int
    n_lost: int


class _Belief(NamedTuple):
    """Filter state at time t: six independent [value, rate] pairs (six entries each: x, y, z
    [m], rotation vector [rad]) and their 2x2 covariances, as Python floats.

    The covariance is kept once per block, (position, rotation): the three axes of a block
    share their noise and initial variance and are folded at the same times with the same
    accept/reject decision, and a Kalman covariance does not depend on the data, so the six
    per-axis filters' covariances are equal within a block, bit for bit. Computing it once per
    block is the per-axis arithmetic without its two repeats."""

    t_s: float
    x: tuple[float, ...]  # value
    v: tuple[float, ...]  # rate
    P00: tuple[float, float]  # var(value): position axes, rotation axes
    P01: tuple[float, float]  # cov(value, rate)
    P11: tuple[float, float]  # var(rate)
    rejections: int
    nis_ema: float


class _Record(NamedTuple):
    t_fold_s: float
    capture_time_s: float
    z: tuple[float, ...]  # (6) coordinates


_BLOCK_DOF = 3.0
# tuple.__new__ builds a NamedTuple without its generated Python-level __new__ (a frame per
# construction, on the per-estimate path).
_new_tuple = tuple.__new__
_IDENTITY: Mat3 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


class TargetFilter:
    """Constant-velocity hole filter with latency compensation (see the module docstring).

    The six axes are independent scalar filters, so the state is kept in Python floats (a
    NumPy call per 6-vector costs more than the arithmetic); :meth:`predict` returns arrays,
    :meth:`predict_floats` the same numbers as floats for the controller's hot path.
    """

    def __init__(self, config: TargetFilterConfig | None = None) -> None:
        self.config = config if config is not None else TargetFilterConfig()
        c = self.config
        # Per block (position, rotation), see _Belief.
        self._q = (c.accel_psd_m2_s3, c.ang_accel_psd_rad2_s3)
        self._r = (c.position_noise_std_m**2, c.rotation_noise_std_rad**2)
        self._v0_var = (c.initial_speed_std_m_s**2, c.initial_ang_speed_std_rad_s**2)
        self._gate_chi2, self._nis_alpha = c.gate_chi2, c.nis_ema_alpha  # read every fold
        self._history_window_s = c.history_window_s
        self._smoothing_tau_s = c.reference_smoothing_s  # read every cycle (frozen config)
        self.n_accepted = self.n_rejected = self.n_stale = self.n_out_of_order = self.n_lost = 0
        self.reset()

    def reset(self) -> None:
        """Forget the target (keeps the counters)."""
        self._belief: _Belief | None = None
        self._twist_of: _Belief | None = None
        self._twist_f: tuple[float, ...] = (0.0,) * 6
        self._twist_array_of: _Belief | None = None
        self._twist = np.zeros(6)
        self._R_ref: Mat3 = _IDENTITY
        self._records: list[_Record] = []
        self._snapshots: list[_Belief] = []  # belief after each record
        self._newest_capture_s = -math.inf
        self._lost_flag_capture_s = -math.inf
        self._smooth_t_s = -math.inf  # smoothed reference: time and coordinates (6)
        self._smooth_x: tuple[Vec3, Vec3] | None = None  # (position, rotation vector)
        self._smooth_dt_s, self._smooth_a = math.nan, 0.0  # cached 1 - exp(-dt / tau)

    @property
    def initialised(self) -> bool:
        return self._belief is not None

    def add(self, obs: TargetObservation, now_s: float) -> ObservationOutcome:
        """Folds in one estimate that became available at or before ``now_s``."""
        c = self.config
        t_cap, t_avail = float(obs.capture_time_s), float(obs.available_time_s)
        if not (math.isfinite(t_cap) and math.isfinite(t_avail)) or t_avail < t_cap:
            return self._count_invalid()
        if now_s - t_cap > c.stale_age_s:
            self.n_stale += 1
            return ObservationOutcome.STALE
        if obs.lost:
            self.n_lost += 1
            self._lost_flag_capture_s = max(self._lost_flag_capture_s, t_cap)
            return ObservationOutcome.LOST
        T = obs.T_base_hole
        position = T.position_m.tolist()
        rotation = T.rotation.ravel().tolist()
        if not math.isfinite(sum(position) + sum(rotation)):
            return self._count_invalid()
        t_fold = t_cap if c.compensate_latency else t_avail
        if self._belief is None:
            self._initialise(position, rotation, t_fold, t_cap)
            return ObservationOutcome.INITIALISED
        z = self._coordinates(position, rotation)
        b = self._belief
        if t_fold < b.t_s:
            return self._fold_out_of_order(_Record(t_fold, t_cap, z))
        belief, accepted = self._fold(b, t_fold, z)
        if not accepted:
            return self._reject(belief, position, rotation, t_fold, t_cap)
        # Accepted in capture order, the normal case (one estimate per vision frame): the
        # bookkeeping is written out here rather than in a call per step.
        self._belief = belief
        records = self._records
        records.append(_new_tuple(_Record, (t_fold, t_cap, z)))
        self._snapshots.append(belief)
        if t_cap > self._newest_capture_s:  # max(), without the call
            self._newest_capture_s = t_cap
        self.n_accepted += 1
        if records[0].t_fold_s < t_fold - self._history_window_s:
            self._trim()
        return ObservationOutcome.ACCEPTED

    def predict(self, t_s: float, smoothed: bool = False) -> TargetPrediction:
        """The hole at time ``t_s`` (normally the cycle's execution time); ``smoothed``: the
        pose of :meth:`predict_smoothed` (advances the smoothed reference to ``t_s``).

        Raises:
            RuntimeError: if no estimate has been accepted yet.
        """
        position, rotvec, twist = (
            self.predict_smoothed(t_s) if smoothed else self.predict_floats(t_s)
        )
        if self._twist_array_of is not self._belief:
            array = np.array(twist)
            array.setflags(write=False)
            self._twist, self._twist_array_of = array, self._belief
        rotation = mat_mul(self._R_ref, exp3(*rotvec))
        return TargetPrediction(np.array(position), np.array(rotation).reshape(3, 3), self._twist)

    @property
    def reference_rotation(self) -> Mat3:
        """R_ref (nine entries, row-major): the predicted R_base_hole is R_ref exp(r) with r
        the rotation vector of :meth:`predict_floats`. Changes only when the filter
        (re-)initialises."""
        return self._R_ref

    def predict_floats(self, t_s: float) -> tuple[Vec3, Vec3, tuple[float, ...]]:
        """:meth:`predict` as Python floats: position (3) [m], the rotation vector r (3) [rad]
        of R_ref' R_base_hole (so R_base_hole = ``reference_rotation`` exp(r)), twist (6)
        [m/s, rad/s].

        Raises:
            RuntimeError: if no estimate has been accepted yet.
        """
        b = self._belief
        if b is None:
            raise RuntimeError("TargetFilter.predict: no estimate accepted yet")
        if self._twist_of is not b:  # the twist changes only when an estimate is folded in
            self._refresh_twist(b)
        dt = t_s - b.t_s
        x0, x1, x2, x3, x4, x5 = b.x
        v0, v1, v2, v3, v4, v5 = b.v
        position = (x0 + v0 * dt, x1 + v1 * dt, x2 + v2 * dt)
        return position, (x3 + v3 * dt, x4 + v4 * dt, x5 + v5 * dt), self._twist_f

    def predict_smoothed(self, t_s: float) -> tuple[Vec3, Vec3, tuple[float, ...]]:
        """:meth:`predict_floats` with the pose passed through the smoothed reference (config
        ``reference_smoothing_s``): the reference r moves with the predicted rate v and closes
        its gap to the prediction x with time constant tau,

            r(t) = r(t0) + v dt + (1 - exp(-dt / tau)) (x(t) - r(t0) - v dt),  dt = t - t0,

        per coordinate (position and the rotation vector of R_ref' R_base_hole), so a constant
        velocity target is followed without lag and a step of the prediction (an estimate
        folded in) is spread over tau. The twist is the prediction's. The reference starts at
        the prediction when the filter (re-)initialises, and when ``t_s`` is not later than its
        last time and differs from it (a query out of sequence); repeated at the same ``t_s``
        it returns the same pose.

        Raises:
            RuntimeError: if no estimate has been accepted yet.
        """
        b, xs, tau = self._belief, self._smooth_x, self._smoothing_tau_s
        if b is None or xs is None or tau <= 0.0 or t_s <= self._smooth_t_s:
            return self._predict_smoothed_restart(t_s)
        # The reference advances (every cycle): predict_floats written out in place, its
        # prediction x + v dt_b folded into the smoothing's x (a call and two tuples less).
        if self._twist_of is not b:
            self._refresh_twist(b)
        dt = t_s - self._smooth_t_s
        if dt != self._smooth_dt_s:  # the control period, nearly always: one exp per change
            self._smooth_dt_s, self._smooth_a = dt, 1.0 - math.exp(-dt / tau)
        a = self._smooth_a
        dt_b = t_s - b.t_s
        # Written out per coordinate (a comprehension over six costs more than the arithmetic).
        (r0, r1, r2), (r3, r4, r5) = xs
        x0, x1, x2, x3, x4, x5 = b.x
        v0, v1, v2, v3, v4, v5 = b.v
        d0, d1, d2, d3, d4, d5 = v0 * dt, v1 * dt, v2 * dt, v3 * dt, v4 * dt, v5 * dt
        p = (
            r0 + d0 + a * (x0 + v0 * dt_b - r0 - d0),
            r1 + d1 + a * (x1 + v1 * dt_b - r1 - d1),
            r2 + d2 + a * (x2 + v2 * dt_b - r2 - d2),
        )
        r = (
            r3 + d3 + a * (x3 + v3 * dt_b - r3 - d3),
            r4 + d4 + a * (x4 + v4 * dt_b - r4 - d4),
            r5 + d5 + a * (x5 + v5 * dt_b - r5 - d5),
        )
        self._smooth_x, self._smooth_t_s = (p, r), t_s
        return p, r, self._twist_f

    def _predict_smoothed_restart(self, t_s: float) -> tuple[Vec3, Vec3, tuple[float, ...]]:
        """:meth:`predict_smoothed` where the reference does not advance: no estimate yet
        (raises), smoothing off, no reference yet, or ``t_s`` not later than its time."""
        position, rotvec, twist = self.predict_floats(t_s)
        if self._smoothing_tau_s <= 0.0:
            return position, rotvec, twist
        xs = self._smooth_x
        if xs is not None and t_s == self._smooth_t_s:
            return xs[0], xs[1], twist
        self._smooth_x, self._smooth_t_s = (position, rotvec), t_s  # (re)starts it
        return position, rotvec, twist

    def _refresh_twist(self, b: _Belief) -> None:
        """The twist of :meth:`predict_floats` for the belief ``b`` (rate of r in the base
        frame: R_ref r_dot)."""
        v0, v1, v2, v3, v4, v5 = b.v
        self._twist_f = (v0, v1, v2, *mat_vec(self._R_ref, v3, v4, v5))
        self._twist_of = b

    def tracking(self, now_s: float) -> tuple[bool, float]:
        """``(lost, age_s)`` of :meth:`health`, without building the record (every cycle)."""
        if self._belief is None:
            return True, math.inf
        age = now_s - self._newest_capture_s
        lost = self._lost_flag_capture_s >= self._newest_capture_s or (
            age > self.config.lost_timeout_s
        )
        return lost, age

    def position_variance(self, t_s: float) -> FloatArray:
        """(3,) predicted variance of the hole position per base axis at ``t_s`` [m^2]."""
        b = self._belief
        if b is None:
            raise RuntimeError("TargetFilter.position_variance: no estimate accepted yet")
        dt = t_s - b.t_s
        q3 = dt**3 / 3.0
        var = b.P00[0] + dt * (2.0 * b.P01[0] + dt * b.P11[0]) + self._q[0] * q3
        return np.array([var, var, var])  # the position axes share their covariance

    def health(self, now_s: float) -> TrackingHealth:
        """Tracking health at ``now_s``."""
        b = self._belief
        lost, age = self.tracking(now_s)
        return TrackingHealth(
            b is not None,
            lost,
            age,
            b.nis_ema if b is not None else math.inf,
            self.n_accepted,
            self.n_rejected,
            self.n_stale,
            self.n_out_of_order,
            self.n_lost,
        )

    # -- internals -------------------------------------------------------------------------

    def _count_invalid(self) -> ObservationOutcome:
        self.n_rejected += 1
        return ObservationOutcome.INVALID

    def _coordinates(self, position: list[float], rotation: list[float]) -> tuple[float, ...]:
        return (*position, *log3(mat_mul_tn(self._R_ref, rotation)))

    def _initialise(
        self, position: list[float], rotation: list[float], t_fold: float, t_cap: float
    ) -> None:
        self.reset()
        self._R_ref = tuple(rotation)
        z = self._coordinates(position, rotation)
        zeros = (0.0,) * 6
        belief = _Belief(t_fold, z, zeros, self._r, (0.0, 0.0), self._v0_var, 0, _BLOCK_DOF)
        self._belief = belief
        self._records = [_Record(t_fold, t_cap, z)]
        self._snapshots = [belief]
        self._newest_capture_s = t_cap
        self.n_accepted += 1

    def _fold(self, b: _Belief, t_fold: float, z: tuple[float, ...]) -> tuple[_Belief, bool]:
        """Predict to t_fold, gate, update. Returns the new belief and whether z was used.

        Six independent scalar filters, written out per axis (in CPython a loop or a
        comprehension over six entries costs several times the arithmetic), the covariance
        once per block (see _Belief): suffix p the position axes, r the rotation axes."""
        dt = t_fold - b.t_s
        q3, q2 = dt**3 / 3.0, dt**2 / 2.0
        (x0, x1, x2, x3, x4, x5), (v0, v1, v2, v3, v4, v5) = b.x, b.v
        (ap, ar), (cp, cr), (dp, dr) = b.P00, b.P01, b.P11
        qp, qr = self._q
        rp, rr = self._r
        # Predict: x += v dt; P00 += dt (2 P01 + dt P11) + q dt^3/3; P01 += dt P11 + q dt^2/2.
        x0, x1, x2, x3, x4, x5 = (
            x0 + v0 * dt,
            x1 + v1 * dt,
            x2 + v2 * dt,
            x3 + v3 * dt,
            x4 + v4 * dt,
            x5 + v5 * dt,
        )
        ap = ap + dt * (2.0 * cp + dt * dp) + qp * q3
        ar = ar + dt * (2.0 * cr + dt * dr) + qr * q3
        cp, cr = cp + dt * dp + qp * q2, cr + dt * dr + qr * q2
        dp, dr = dp + qp * dt, dr + qr * dt
        # Gate on the normalised innovation of each 3-D block.
        sp, sr = ap + rp, ar + rr
        e0, e1, e2, e3, e4, e5 = z[0] - x0, z[1] - x1, z[2] - x2, z[3] - x3, z[4] - x4, z[5] - x5
        d2_pos = e0 * e0 / sp + e1 * e1 / sp + e2 * e2 / sp
        d2_rot = e3 * e3 / sr + e4 * e4 / sr + e5 * e5 / sr
        gate = self._gate_chi2
        P00, P01, P11 = (ap, ar), (cp, cr), (dp, dr)
        if d2_pos > gate or d2_rot > gate:
            x = (x0, x1, x2, x3, x4, x5)
            return _Belief(t_fold, x, b.v, P00, P01, P11, b.rejections + 1, b.nis_ema), False
        # Update with the gains K0 = P00 / S, K1 = P01 / S.
        kp, kr = ap / sp, ar / sr
        gp, gr = cp / sp, cr / sr
        alpha = self._nis_alpha
        x = (x0 + kp * e0, x1 + kp * e1, x2 + kp * e2, x3 + kr * e3, x4 + kr * e4, x5 + kr * e5)
        v = (v0 + gp * e0, v1 + gp * e1, v2 + gp * e2, v3 + gr * e3, v4 + gr * e4, v5 + gr * e5)
        P00 = (ap * (1.0 - kp), ar * (1.0 - kr))
        P01 = (cp * (1.0 - kp), cr * (1.0 - kr))
        P11 = (dp - gp * cp, dr - gr * cr)
        nis_ema = (1.0 - alpha) * b.nis_ema + alpha * d2_pos
        return _new_tuple(_Belief, (t_fold, x, v, P00, P01, P11, 0, nis_ema)), True

    def _reject(
        self,
        belief: _Belief,
        position: list[float],
        rotation: list[float],
        t_fold: float,
        t_cap: float,
    ) -> ObservationOutcome:
        """An in-order estimate failed the gate (``belief``: the gated prediction)."""
        self.n_rejected += 1
        if belief.rejections >= self.config.max_consecutive_rejections:
            self._initialise(position, rotation, t_fold, t_cap)
            return ObservationOutcome.INITIALISED
        # The belief is not moved forward in time by a rejected estimate: a later
        # out-of-order arrival must still be able to fold in before it.
        assert self._belief is not None
        self._belief = self._belief._replace(rejections=belief.rejections)
        return ObservationOutcome.REJECTED_OUTLIER

    def _fold_out_of_order(self, record: _Record) -> ObservationOutcome:
        times = [r.t_fold_s for r in self._records]
        k = bisect.bisect_right(times, record.t_fold_s)
        newest = self._records[-1].t_fold_s
        if k == 0 or newest - record.t_fold_s > self.config.history_window_s:
            self.n_stale += 1
            return ObservationOutcome.STALE
        self.n_out_of_order += 1
        records = [*self._records[:k], record, *self._records[k:]]
        snapshots = self._snapshots[:k]
        belief = snapshots[-1]
        kept = records[:k]
        used_new = False
        for r in records[k:]:
            belief_next, accepted = self._fold(belief, r.t_fold_s, r.z)
            if accepted:
                belief = belief_next
                kept.append(r)
                snapshots.append(belief)
                used_new = used_new or r is record
        self._records, self._snapshots, self._belief = kept, snapshots, belief
        if not used_new:
            self.n_rejected += 1
            return ObservationOutcome.REJECTED_OUTLIER
        self._newest_capture_s = max(self._newest_capture_s, record.capture_time_s)
        self.n_accepted += 1
        return ObservationOutcome.ACCEPTED_OUT_OF_ORDER

    def _trim(self) -> None:
        """Drops the records (and snapshots) older than the window before the newest, keeping
        at least the newest (called when the oldest record has left the window)."""
        records = self._records
        horizon = records[-1].t_fold_s - self._history_window_s
        last, k = len(records) - 1, 0
        while k < last and records[k].t_fold_s < horizon:
            k += 1
        if k:
            del records[:k]
            del self._snapshots[:k]

"""Emulation of an industrial position controller behind a 125 Hz streaming interface.

Each control cycle the client sends a target tool pose and the tool velocity it should have
there (Stream Motion style). The controller turns them into joint targets (IK, and the
Jacobian's damped pseudo-inverse for the velocity) and shapes its joint reference in two
stages:

1. the stock response: a critically damped linear filter with natural frequency
   ``omega = 2 / response_time_s``,
   ``qdd_f = omega^2 (q_T - q_f) + 2 omega (qd_T - qd_f)``,
   so a target that moves at v is followed with no lag when its velocity is given, and
   ``v * response_time_s`` behind when it is not: the lag of a stock PD position controller
   that the paper measured as 1-2 cm;
2. the limits (with ``limit_stage="replan"``; the default is ``"saturate"``, below): while
   the filter's state is within the limits the reference is that state; when a limit binds,
   an online jerk-limited trajectory generator (Ruckig) carries the
   reference toward the filter's moving state (position, velocity and acceleration) within the
   arm's joint velocity, acceleration and jerk limits
   (crx10ia_l.yaml), with the joint velocity limits scaled so that the tool cannot pass the
   750 mm/s TCP cap in any direction.

With ``limit_stage="saturate"`` (the default, as the scenario's since 2026-12-15;
docs/sim.md, "The limit stage") stage 2 is instead folded into stage 1: the same filter runs
on the reference's own state, its acceleration's change per period clamped by the jerk limit,
then the acceleration and the velocity clamped by theirs. Within the limits the reference is
the filter exactly, as with ``"replan"`` (Ruckig); when a limit binds the reference simply
lags, where Ruckig's re-planning toward the filter's moving state leaves it by millimetres
(measured in docs/sim.md). A clamped
jerk inside a fast loop rings, so this stage needs ``response_time_s`` >= 0.15 s.

The joint servo (in the MuJoCo model) tracks this reference. Pure NumPy and Ruckig: the fake
FANUC controller of the hardware tests can reuse it with the NumPy kinematics.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from operator import sub
from typing import Any

import numpy as np
from numpy.typing import NDArray
from ruckig import InputParameter, OutputParameter, Result, Ruckig, RuckigError, Synchronization

from vfal.kinematics.chain import Kinematics, solve_ik
from vfal.spatial import Pose, pose_error
from vfal.spatial.so3 import FLOAT64

FloatArray = NDArray[np.float64]

_inv_gufunc: Any
try:  # NumPy's private gufunc behind np.linalg.inv; np.linalg.inv itself if a release moves it
    from numpy.linalg import _umath_linalg

    _inv_gufunc = _umath_linalg.inv
except (ImportError, AttributeError):  # pragma: no cover - depends on the NumPy release
    _inv_gufunc = None

_clip_ufunc: Any
try:  # NumPy's private ufunc behind np.clip (the function's wrappers cost more than the clip)
    from numpy._core import umath as _umath

    _clip_ufunc = _umath.clip  # type: ignore[attr-defined]
except (ImportError, AttributeError):  # pragma: no cover - depends on the NumPy release
    _clip_ufunc = None

TCP_CAP_MARGIN = 0.95  # fraction of the TCP speed cap the reference keeps under
SCALE_REFRESH_CYCLES = 10  # periods between refreshes of the TCP-cap velocity scale (80 ms)
ON_FILTER_RAD = 1e-6  # the reference counts as on the filter's state within this [rad]
ON_FILTER_RAD_S = 1e-5  # and this [rad/s]
# limit_stage "saturate": a filter this fast or slower settles on the arm's jerk limits; at 0.08
# and 0.1 s, 10-300 mm steps left it in a limit cycle of 5-60 mm (measured on the CRX-10iA/L,
# docs/sim.md "The limit stage"), from 0.15 to 0.5 s every step settled exactly.
SATURATE_MIN_RESPONSE_S = 0.15
TRUST_STEP_RAD = 1e-3  # largest one-step IK update accepted without re-checking [rad]
_RUCKIG_OK = (Result.Working, Result.Finished)  # (built once: pybind11 enum lookups are slow)


def _inv_spd(A: FloatArray) -> FloatArray:
    """Inverse of the damped J J^T (symmetric positive definite, so never singular).

    The LAPACK routine behind ``np.linalg.inv``, called directly: the same numbers, without the
    wrapper's argument checks and ``errstate`` context, which cost more than the 6 x 6 inverse
    itself once per control cycle. The routine lives in a private NumPy module: if a release
    moves it, ``np.linalg.inv`` (the same numbers) takes over.
    """
    out: FloatArray
    if _inv_gufunc is None:  # pragma: no cover - depends on the NumPy release
        out = np.asarray(np.linalg.inv(A), dtype=np.float64)
    else:
        out = _inv_gufunc(A, signature="d->d")
    return out


def _clip_minmax(x: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray:
    out: FloatArray = np.minimum(np.maximum(x, lo), hi)
    return out


# ``_clip(x, lo, hi)``: ``np.minimum(np.maximum(x, lo), hi)`` in one ufunc call (NumPy's clip
# ufunc computes exactly that, NaN included; bound here directly, four calls a cycle). The two
# differ only where ``x`` and a bound are zeros of opposite sign, and no bound here is zero: the
# joint limits, the (scaled) velocity limits and the acceleration limits (checked in
# ReferenceFilter.__init__).
_clip: Callable[[FloatArray, FloatArray, FloatArray], FloatArray] = (
    _clip_minmax if _clip_ufunc is None else _clip_ufunc
)


class ReferenceFilter:
    """The controller's joint reference (q, qd, qdd): the stock filter, then the limits.

    Args:
        chain: Arm kinematics with the tool (NumPy chain, or the simulator's MuJoCo one).
        response_time_s: Lag time 2/omega [s].
        velocity_limit_rad_s, acceleration_limit_rad_s2, jerk_limit_rad_s3: (6,) limits.
        tcp_speed_cap_m_s: Collaborative TCP speed cap [m/s] (750 mm/s on the CRX).
        q0: (6,) initial joint positions [rad].
        control_period_s: The period ``advance`` is called with [s].
        limit_stage: How stage 2 enforces the limits: ``"saturate"`` (the default) or
            ``"replan"`` (Ruckig; see the module docstring).
    """

    LIMIT_STAGES = ("replan", "saturate")

    def __init__(
        self,
        chain: Kinematics,
        response_time_s: float,
        velocity_limit_rad_s: FloatArray,
        acceleration_limit_rad_s2: FloatArray,
        jerk_limit_rad_s3: FloatArray,
        tcp_speed_cap_m_s: float,
        q0: FloatArray,
        control_period_s: float = 0.008,
        limit_stage: str = "saturate",
    ):
        if response_time_s <= 0:
            raise ValueError(f"response_time_s must be > 0, got {response_time_s}")
        if limit_stage not in self.LIMIT_STAGES:
            raise ValueError(f"limit_stage must be one of {self.LIMIT_STAGES}, got {limit_stage!r}")
        self._saturate = limit_stage == "saturate"
        if self._saturate and response_time_s < SATURATE_MIN_RESPONSE_S:
            raise ValueError(
                f"limit_stage 'saturate' needs response_time_s >= {SATURATE_MIN_RESPONSE_S} s, "
                f"got {response_time_s}: with a faster filter its clamped jerk makes it ring"
            )
        self.chain = chain
        # FK and Jacobian for the one-step IK, whose pose is read at once: the simulator's
        # kinematics can leave that pose in its scratch data (no copies).
        self._fk_jacobian_now = getattr(chain, "fk_jacobian_scratch", chain.fk_jacobian)
        self.omega = 2.0 / response_time_s
        self.v_max = np.asarray(velocity_limit_rad_s, float)
        self._neg_v_max = -self.v_max
        self.a_max = np.asarray(acceleration_limit_rad_s2, float)
        self._neg_a_max = -self.a_max
        self.j_max = np.asarray(jerk_limit_rad_s3, float)
        self.tcp_cap = float(tcp_speed_cap_m_s)
        self.n = int(self.v_max.shape[0])
        self._reg_ik = (1e-3) ** 2 * np.eye(6)  # solve_ik's default damping, bounds J^+
        self._lo, self._hi = chain.lower_rad, chain.upper_rad
        bounds = {
            "velocity_limit_rad_s": self.v_max,
            "acceleration_limit_rad_s2": self.a_max,
            "lower joint limit": self._lo,
            "upper joint limit": self._hi,
        }
        for name, bound in bounds.items():
            if not np.all(bound != 0.0):  # _clip's equivalence to np.minimum(np.maximum())
                raise ValueError(f"{name} must be nonzero on every joint (_clip), got {bound}")
        self._scale = 1.0
        self._cycles_since_scale = 0
        self._v_lim_scale = math.nan  # the scale that _v_lim and Ruckig's max_velocity are for
        self._v_lim = self._neg_v_lim = self.v_max
        # The same limits as Python floats, for the saturating stage's joint-by-joint clamps.
        self._v_lim_list: list[float] = self._v_lim.tolist()
        self._neg_v_lim_list: list[float] = self._v_lim_list
        self._a_max_list: list[float] = self.a_max.tolist()
        self._lo_list: list[float] = np.asarray(self._lo, float).tolist()
        self._hi_list: list[float] = np.asarray(self._hi, float).tolist()
        self._dj_h, self._dj_list = math.nan, self.j_max.tolist()  # j_max h at _dj_h
        self._otg = Ruckig(self.n, control_period_s)
        self._inp = InputParameter(self.n)
        self._out = OutputParameter(self.n)
        self._inp.max_acceleration = self.a_max.tolist()
        self._inp.max_jerk = self.j_max.tolist()
        # Each joint reaches its own target: coupling the joints in time would let one far
        # joint slow all the others, which a streaming controller does not do.
        self._inp.synchronization = Synchronization.No
        # The reference's q as Ruckig last output it: while self.q is that array, Ruckig's input
        # holds (q, qd, qdd) as its current state (see _otg_step).
        self._otg_q: FloatArray | None = None
        self._qd: FloatArray | None = None  # None: in Ruckig's input (the qd property)
        self._qdd: FloatArray | None = None
        # The saturating stage's state as Python floats (q, qd, qdd), valid while self.q is
        # _sat_q: the next period reads them without converting its own arrays back (qd and
        # qdd are then built only when read, the qd property).
        self._sat_q: FloatArray | None = None
        self._sat_state: tuple[list[float], list[float], list[float]] = ([], [], [])
        self.reset(q0)

    @property
    def qd(self) -> FloatArray:
        """The reference's joint velocity (6,) [rad/s]."""
        if self._qd is None:  # left in Ruckig's input since its last output (see _otg_step)
            self._qd = np.array(
                self._sat_state[1] if self._saturate else self._inp.current_velocity
            )
        return self._qd

    @qd.setter
    def qd(self, value: FloatArray) -> None:
        self._qd = value
        self._otg_q = self._sat_q = None

    @property
    def qdd(self) -> FloatArray:
        """The reference's joint acceleration (6,) [rad/s^2]."""
        if self._qdd is None:  # as qd
            self._qdd = np.array(
                self._sat_state[2] if self._saturate else self._inp.current_acceleration
            )
        return self._qdd

    @qdd.setter
    def qdd(self, value: FloatArray) -> None:
        self._qdd = value
        self._otg_q = self._sat_q = None

    @property
    def qd_f(self) -> FloatArray:
        """The stock filter's joint velocity (6,) [rad/s]; under ``saturate`` the reference's."""
        return self.qd if self._saturate else self._qd_f

    @qd_f.setter
    def qd_f(self, value: FloatArray) -> None:
        self._qd_f = value

    @property
    def qdd_f(self) -> FloatArray:
        """The stock filter's joint acceleration (6,) [rad/s^2]; under ``saturate`` the
        reference's."""
        return self.qdd if self._saturate else self._qdd_f

    @qdd_f.setter
    def qdd_f(self, value: FloatArray) -> None:
        self._qdd_f = value

    def reset(self, q0: FloatArray) -> None:
        self._cycles_since_scale = 0
        self.q = np.array(q0, float)
        self.qd = np.zeros_like(self.q)
        self.qdd = np.zeros_like(self.q)
        self.q_f = self.q.copy()
        self.qd_f = np.zeros_like(self.q)
        self.qdd_f = np.zeros_like(self.q)
        self.q_target = self.q.copy()
        self.qd_target = np.zeros_like(self.q)

    def set_target(self, T_world_tool: Pose, twist_world: FloatArray) -> bool:
        """Joint targets from a tool pose and terminal twist; False if IK did not converge
        (the previous target is then kept, as a real controller refuses an unreachable pose)."""
        # A streamed target moves little per cycle: one damped Newton step from the previous
        # target usually lands within a micrometre (the residual is second order in the step:
        # |d2 fk / dq2| < 1.5 m/rad^2 on this arm, so a step under TRUST_STEP_RAD leaves
        # < 1 um). Larger moves get the full iterative solve.
        T_now, J = self._fk_jacobian_now(self.q_target)
        Jt = J.T
        # (ndarray.dot: a microsecond less dispatch than matmul each cycle; the main table's
        # trials are unchanged to the last bit, checked against docs/results/full_run.)
        A_inv = _inv_spd(J.dot(Jt) + self._reg_ik)
        # (ndarray.dot for matrix @ vector: the same BLAS gemv call as matmul's, for a fraction
        # of its dispatch cost; see tests/sim/test_position_controller.py.)
        dq = Jt.dot(A_inv.dot(pose_error(T_world_tool, T_now)))
        # (On Python floats: this runs every cycle, and NumPy's per-call overhead is most of the
        # cost on 6-vectors.) A NaN step fails the comparison.
        if all(map(TRUST_STEP_RAD.__gt__, map(abs, dq.tolist()))):
            # Finite, since the step was: no check needed on this path.
            q_new = _clip(self.q_target + dq, self._lo, self._hi)
        else:
            res = solve_ik(self.chain, T_world_tool, self.q_target, max_iterations=8)
            if not res.converged or not np.isfinite(res.q).all():
                return False
            q_new, J = res.q, res.jacobian
            Jt = J.T
            A_inv = _inv_spd(J @ Jt + self._reg_ik)
        # The same damped pseudo-inverse maps the terminal twist to joint rates (the 1 mm
        # damping changes them by (1 mm / sigma)^2 ~ 1e-5 relative away from singularities).
        tw = twist_world
        if not (type(tw) is np.ndarray and tw.dtype is FLOAT64):  # (the robot's are, every cycle)
            tw = np.asarray(tw, dtype=np.float64)
        qd = Jt.dot(A_inv.dot(tw))
        self.q_target = q_new
        self.qd_target = _clip(qd, self._neg_v_max, self.v_max)
        return True

    def advance(self, dt_s: float) -> None:
        """Moves the reference on by one period ``dt_s``."""
        if self._saturate:
            self._advance_saturating(dt_s)
            return
        h = dt_s
        w = self.omega
        # Stage 1, the stock response (semi-implicit Euler; omega dt = 0.08 at 8 ms).
        qdd_f = w * w * (self.q_target - self.q_f) + 2.0 * w * (self.qd_target - self.qd_f)
        self.qd_f = self.qd_f + qdd_f * h
        self.q_f = self.q_f + self.qd_f * h
        self.qdd_f = qdd_f
        # Stage 2, the limits.
        v_lim = self._velocity_limits()
        # While the reference sits on the filter's state and that state is within the limits,
        # the reference is the filter (the limit stage only acts when a limit binds). Re-planning
        # every cycle toward a moving target as if it stood still turned small terminal-velocity
        # changes into millimetre reversals.
        # (max |q - q_f| < tol as all |q_i - q_f,i| < tol on Python floats, NaN failing both:
        # the NumPy reductions cost more than the six comparisons.)
        q_f = self.q_f.tolist()
        on_filter = all(
            map(ON_FILTER_RAD.__gt__, map(abs, map(sub, self.q.tolist(), q_f)))
        ) and all(
            map(ON_FILTER_RAD_S.__gt__, map(abs, map(sub, self.qd.tolist(), self.qd_f.tolist())))
        )
        if (
            on_filter
            and (np.abs(self.qd_f) <= v_lim).all()
            and (np.abs(self.qdd_f) <= self.a_max).all()
            and (np.abs(self.qdd_f - self.qdd) <= self.j_max * h).all()
        ):
            self.q, self._qd, self._qdd = self.q_f.copy(), self.qd_f.copy(), self.qdd_f.copy()
        else:
            self._otg_step(h, q_f)

    def _velocity_limits(self) -> FloatArray:
        """The joint velocity limits of this period, scaled for the TCP cap.

        The TCP speed is at most sum_i |J_v,i| |qd_i|, so joint velocity limits scaled to keep
        that sum under the cap keep the tool under it whatever the direction (conservative: the
        full cap is reached only along a single joint's motion). The column norms change slowly
        with the pose: refreshed every few periods.
        """
        if self._cycles_since_scale <= 0:
            # Column norms: np.linalg.norm(Jv, axis=0) computes exactly this for real input,
            # behind a dozen Python-level checks.
            Jv = self.chain.jacobian(self.q)[:3]
            col = np.sqrt(np.add.reduce(Jv * Jv, axis=0))
            bound = float(col @ self.v_max)
            self._scale = min(1.0, TCP_CAP_MARGIN * self.tcp_cap / bound) if bound > 0 else 1.0
            self._cycles_since_scale = SCALE_REFRESH_CYCLES
        self._cycles_since_scale -= 1
        if self._scale != self._v_lim_scale:
            # Ruckig's velocity limits change only with the scale (every few periods).
            self._v_lim_scale = self._scale
            self._v_lim = self.v_max * self._scale
            self._neg_v_lim = -self._v_lim
            self._v_lim_list, self._neg_v_lim_list = self._v_lim.tolist(), self._neg_v_lim.tolist()
            self._inp.max_velocity = self._v_lim_list
        return self._v_lim

    def _advance_saturating(self, h: float) -> None:
        """One period of ``limit_stage="saturate"``: the stock filter on the reference's own
        state (semi-implicit Euler, as stage 1), with its acceleration's change clamped to
        +-j_max h, then its acceleration to +-a_max, its velocity to the scaled velocity limits
        and its position to the joint limits. The recorded acceleration is the one executed
        (the velocity change over the period), so a velocity clamp shows as an acceleration
        change. The filter's state is the reference's (``q_f`` is ``q``).

        Written joint by joint on Python floats: the same IEEE operations, in the same order, as
        the NumPy expressions in the comments (each clamp as NumPy's clip evaluates it, NaN
        included: ``max`` keeps ``x`` unless ``x <= lo``, then ``min`` keeps it unless it is
        ``>= hi``), at half the cost of their seventeen ufunc calls on 6-vectors; checked
        against those expressions in tests/sim/test_position_controller.py."""
        w = self.omega
        self._velocity_limits()
        v_hi, v_lo = self._v_lim_list, self._neg_v_lim_list
        if self._dj_h != h:
            self._dj_h, self._dj_list = h, (self.j_max * h).tolist()
        ww, w2 = w * w, 2.0 * w
        a_hi, q_lo, q_hi = self._a_max_list, self._lo_list, self._hi_list
        if self.q is self._sat_q:  # the state this stage left (not reset or set since)
            q_l, qd_l, qdd_l = self._sat_state
        else:
            q_l, qd_l, qdd_l = self.q.tolist(), self.qd.tolist(), self.qdd.tolist()
        q_new: list[float] = []
        qd_new: list[float] = []
        qdd_done: list[float] = []
        for q, qd, qdd0, q_t, qd_t, dj, a_max, v_min, v_max, lo, hi in zip(
            q_l,
            qd_l,
            qdd_l,
            self.q_target.tolist(),
            self.qd_target.tolist(),
            self._dj_list,
            a_hi,
            v_lo,
            v_hi,
            q_lo,
            q_hi,
            strict=True,
        ):
            # qdd = w^2 (q_target - q) + 2 w (qd_target - qd)
            a = ww * (q_t - q) + w2 * (qd_t - qd)
            # clip(clip(qdd, qdd0 - dj, qdd0 + dj), -a_max, a_max)
            b = qdd0 - dj
            a = b if a <= b else a
            b = qdd0 + dj
            a = b if a >= b else a
            b = -a_max
            a = b if a <= b else a
            a = a_max if a >= a_max else a
            # qd_new = clip(qd + qdd h, -v_lim, v_lim)
            v = qd + a * h
            v = v_min if v <= v_min else v
            v = v_max if v >= v_max else v
            # q_new = clip(q + qd_new h, lo, hi)
            x = q + v * h
            x = lo if x <= lo else x
            x = hi if x >= hi else x
            q_new.append(x)
            qd_new.append(v)
            qdd_done.append((v - qd) / h)  # (qd_new - qd) / h
        # q as an array now (the servo command reads it every period); qd and qdd on demand.
        self.q = self.q_f = self._sat_q = np.array(q_new)
        self._sat_state = (q_new, qd_new, qdd_done)
        self._qd = self._qdd = None

    def _otg_step(self, h: float, q_f: list[float]) -> None:
        """One Ruckig step from the reference toward the filter's state (``q_f``: its position
        as Python floats); sets q, qd, qdd."""
        inp = self._inp
        if self.q is not self._otg_q:
            # The reference moved on without Ruckig (the filter's own state, a held velocity, a
            # reset) since its last output: give Ruckig the present state. Otherwise its input
            # already holds that output (pass_to_input below: the same doubles, without the
            # round trip through Python lists every cycle).
            inp.current_position = self.q.tolist()
            inp.current_velocity = self.qd.tolist()
            inp.current_acceleration = self.qdd.tolist()
        inp.target_position = q_f
        inp.target_velocity = _clip(self.qd_f, self._neg_v_lim, self._v_lim).tolist()
        # The filter's acceleration as the target's: the target is moving, not standing still.
        inp.target_acceleration = _clip(self.qdd_f, self._neg_a_max, self.a_max).tolist()
        try:
            result = self._otg.update(inp, self._out)
        except RuckigError:
            result = Result.Error
        if result not in _RUCKIG_OK:
            # No feasible limited trajectory this cycle (e.g. a state past a scaled limit):
            # hold the velocity and let the next cycle replan.
            qd = self.qd
            self.q, self._qd, self._qdd = self.q + qd * h, qd.copy(), np.zeros(self.n)
            return
        out = self._out
        out.pass_to_input(inp)
        # qd and qdd stay in Ruckig's input until read (the properties): the filter's checks
        # rarely need them, and each conversion of Ruckig's output costs a microsecond or more.
        self.q = self._otg_q = np.array(out.new_position)
        self._qd = self._qdd = None

"""The safety layer: the only thing the runtime talks to, wrapping any ``RobotMotion``.

``SafetyLayer(backend, config, wrench_source=..., chain=...)`` takes ownership of the backend
(kept in a private attribute, never handed out) and of the wrench source, and implements
``RobotMotion`` itself; controllers get the layer and :attr:`SafetyLayer.wrench_source`, never
the backend. Rules, applied to every :meth:`SafetyLayer.command` in this order:

1. **NaN guard**: a non-finite target pose or twist is not forwarded; the layer latches HOLD.
2. **Force limits**: every wrench sample (drained from the source each cycle, and handed to
   the controller through :attr:`wrench_source`) is checked against ``max_force_n`` and
   ``max_torque_nm``; one over the limit, or a non-finite one, latches RETREAT: the TCP backs
   out ``retreat_distance_m`` along the tool's -z at ``retreat_speed_m_s``, then STOPPED.
3. **Stale sensor**: with a wrench source, no sample for ``max_wrench_age_s`` latches HOLD.
4. **Corridor**: with a hole estimate (``hole_estimate``, the controller's belief of
   ``T_base_hole`` at the end of the cycle), a target position below the hole's entry plane
   (depth ``z_hole . (p - t_hole) > 0``) farther than ``corridor_radius_mm`` from the hole's
   axis is not forwarded; the layer latches STOPPED (event ``corridor_exit``) and brakes to
   rest from the last forwarded set-point. No estimate (None: none yet, tracking lost): no
   check. The check is on the controller's target, before clamping and shaping, so a target
   outside the corridor never starts the set-point toward it.
5. **Workspace box**: the target position is clamped into the box (counted, not latched).
6. **Motion limits**: the forwarded set-point follows the (clamped) target through the
   jerk-limited tracker of :mod:`vfal.safety.jerk_limiter`, per Cartesian axis, for position
   and rotation, at the configured limits divided by sqrt(3): so the *norm* of the TCP speed,
   acceleration and jerk (finite differences of the forwarded set-points) never exceeds the
   configured figures. With a chain, the desired velocity is also scaled so that no joint needs
   more than ``joint_speed_fraction`` of its rated speed.

HOLD and STOPPED decelerate to rest at the same limits and stay there; :meth:`resume` clears a
HOLD (not a STOPPED: a force abort or a corridor exit ends the trial).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from vfal.interfaces import Clock, RobotMotion, ToolState, WrenchSource
from vfal.kinematics import Chain
from vfal.safety.config import SafetyConfig
from vfal.safety.jerk_limiter import (
    AxisLimits,
    TrackerState,
    desired_velocity,
    velocity_step,
)
from vfal.spatial import Pose, Wrench, pose_error

FloatArray = NDArray[np.float64]

_SQRT3 = math.sqrt(3.0)
_TAU_POSITION_CYCLES = 8.0  # position-loop time constant [cycles]; see jerk_limiter tests
_TAU_VELOCITY_CYCLES = 2.0  # velocity-loop time constant [cycles]
_RETREAT_DONE_M = 1e-4  # [m]: retreat target reached within 0.1 mm
_AT_REST_M_S = 1e-6  # [m/s + rad/s]: set-point speed counted as stopped (1 um/s)


HoleEstimate = Callable[[float], Pose | None]
"""Time [s, the layer's clock] -> the hole's estimated pose ``T_base_hole`` at that time (origin
at the centre of the hole's entry, +z into the hole), or None while there is no usable one."""


class SafetyState(Enum):
    OK = "ok"
    HOLD = "hold"
    RETREAT = "retreat"
    STOPPED = "stopped"


@dataclass(frozen=True)
class SafetyEvent:
    """Something the layer did: ``time_s`` on the runtime clock, ``kind``, ``detail``."""

    time_s: float
    kind: str
    detail: str


class _GuardedWrenchSource:
    """The controller's view of the wrench source: the samples the layer has checked."""

    def __init__(self, layer: SafetyLayer, rate_hz: float) -> None:
        self._layer = layer
        self._rate_hz = rate_hz

    @property
    def sample_rate_hz(self) -> float:
        return self._rate_hz

    def read(self) -> list[Wrench]:
        return self._layer._take_wrenches()

    def zero(self) -> None:
        self._layer._zero_wrench()


class SafetyLayer:
    """Implements :class:`vfal.interfaces.RobotMotion` over a backend it owns.

    Args:
        backend: The simulator, the Stream Motion client, anything ``RobotMotion``.
        config: The limits.
        wrench_source: The F/T source the limits are checked on (None: no force rules).
        chain: Arm kinematics for the joint speed rule (None: rule off).
        q_seed_rad: (n,) joint angles near the start pose, to seed the rule's IK [rad].
        clock: Time base for the stale-sensor rule and event stamps.
        hole_estimate: The hole the corridor rule is checked against (None: rule off).
    """

    def __init__(
        self,
        backend: RobotMotion,
        config: SafetyConfig,
        *,
        wrench_source: WrenchSource | None = None,
        chain: Chain | None = None,
        q_seed_rad: ArrayLike | None = None,
        clock: Clock | None = None,
        hole_estimate: HoleEstimate | None = None,
    ) -> None:
        if (chain is None) != (q_seed_rad is None):
            raise ValueError("chain and q_seed_rad: give both (joint speed rule) or neither")
        self.__backend = backend
        self.__source = wrench_source
        self.config = config
        self._chain = chain
        self._q_seed = None if q_seed_rad is None else np.asarray(q_seed_rad, dtype=np.float64)
        self._clock = clock
        self._dt = backend.control_period_s
        self.state = SafetyState.OK
        self.events: list[SafetyEvent] = []
        self.workspace_clamps = 0
        self._hole_estimate = hole_estimate
        self._corridor_radius_m = config.corridor_radius_mm * 1e-3
        self.corridor_peak_m = 0.0
        """Largest distance from the hole's axis of a target below its entry plane [m]."""
        self._lin = AxisLimits(
            np.full(3, config.tcp_speed_m_s / _SQRT3),
            np.full(3, config.tcp_acceleration_m_s2 / _SQRT3),
            np.full(3, config.tcp_jerk_m_s3 / _SQRT3),
        )
        self._ang = AxisLimits(
            np.full(3, config.angular_speed_rad_s / _SQRT3),
            np.full(3, config.angular_acceleration_rad_s2 / _SQRT3),
            np.full(3, config.angular_jerk_rad_s3 / _SQRT3),
        )
        retreat_v = min(config.force.retreat_speed_m_s, config.tcp_speed_m_s) / _SQRT3
        self._retreat_lin = AxisLimits(
            np.full(3, retreat_v), self._lin.acceleration, self._lin.jerk
        )
        self._box_lo = np.array(config.workspace.min_m)
        self._box_hi = np.array(config.workspace.max_m)
        self._pos: TrackerState | None = None
        self._rot: TrackerState | None = None  # position part unused (reset to 0 each step)
        self._R_sp = np.eye(3)
        self._retreat_target: FloatArray | None = None
        self._wrenches: deque[Wrench] = deque(maxlen=4096)
        self._last_wrench_s: float | None = None
        self._started_s: float | None = None
        self._guarded = (
            _GuardedWrenchSource(self, wrench_source.sample_rate_hz)
            if wrench_source is not None
            else None
        )

    # ----------------------------------------------------------------- public

    @property
    def control_period_s(self) -> float:
        return self._dt

    @property
    def wrench_source(self) -> WrenchSource | None:
        """The checked wrench stream for the controller (None without a source)."""
        return self._guarded

    def tool_state(self) -> ToolState:
        return self.__backend.tool_state()

    def hold(self, kind: str, detail: str) -> None:
        """Latches HOLD from outside the layer (the runtime's watchdog): from the next
        :meth:`command` on, the set-point brakes to rest at the configured limits. A RETREAT or
        STOPPED stays as it is."""
        self._latch(SafetyState.HOLD, kind, detail)

    @property
    def at_rest(self) -> bool:
        """The forwarded set-point has stopped (True before the first command)."""
        if self._pos is None or self._rot is None:
            return True
        v = float(np.linalg.norm(self._pos.velocity)) + float(np.linalg.norm(self._rot.velocity))
        return v < _AT_REST_M_S

    @property
    def last_wrench_time_s(self) -> float | None:
        """When the layer last received a wrench sample [s, layer clock] (None: never)."""
        return self._last_wrench_s

    def resume(self) -> bool:
        """Clears a HOLD (True); a RETREAT or STOPPED stays (False)."""
        if self.state is SafetyState.HOLD:
            self.state = SafetyState.OK
            self._event("resume", "hold cleared")
            return True
        return self.state is SafetyState.OK

    def command(self, T_base_tool_target: Pose, twist_base_tool_terminal: FloatArray) -> None:
        """Applies the rules of the module docstring and forwards one set-point."""
        if self._pos is None:
            measured = self.__backend.tool_state()
            self._pos = TrackerState.at_rest(measured.T_base_tool.position_m)
            self._rot = TrackerState.at_rest(np.zeros(3))
            self._R_sp = measured.T_base_tool.rotation.copy()
            self._started_s = self._now()
        self._poll_wrenches()
        twist = np.asarray(twist_base_tool_terminal, dtype=np.float64).reshape(-1)
        finite = T_base_tool_target.is_finite() and twist.shape == (6,)
        finite = finite and bool(np.all(np.isfinite(twist)))
        if not finite and self.state is SafetyState.OK:
            self._latch(SafetyState.HOLD, "nan_command", "non-finite target pose or twist")
        self._check_stale()
        if self.state is SafetyState.OK and self._hole_estimate is not None:
            self._check_corridor(T_base_tool_target.position_m)
        if self.state is SafetyState.RETREAT:
            self._step_retreat()
        elif self.state is SafetyState.OK:
            self._step_track(T_base_tool_target, twist)
        else:
            self._step_brake()
        self._forward()

    # ----------------------------------------------------------------- rules

    def _now(self) -> float:
        if self._clock is not None:
            return self._clock.now_s()
        return self.__backend.tool_state().time_s

    def _event(self, kind: str, detail: str) -> None:
        self.events.append(SafetyEvent(self._now(), kind, detail))

    def _latch(self, state: SafetyState, kind: str, detail: str) -> None:
        order = [SafetyState.OK, SafetyState.HOLD, SafetyState.RETREAT, SafetyState.STOPPED]
        if order.index(state) > order.index(self.state):
            self.state = state
        self._event(kind, detail)

    def _poll_wrenches(self) -> None:
        if self.__source is None:
            return
        for w in self.__source.read():
            self._wrenches.append(w)
            self._last_wrench_s = self._now()
            self._check_wrench(w)

    def _check_wrench(self, w: Wrench) -> None:
        if self.state in (SafetyState.RETREAT, SafetyState.STOPPED):
            return
        lim = self.config.force
        f = float(np.linalg.norm(w.wrench_tool[:3]))
        t = float(np.linalg.norm(w.wrench_tool[3:]))
        if not w.is_finite() or f > lim.max_force_n or t > lim.max_torque_nm:
            self._start_retreat(
                f"|F| {f:.1f} N (max {lim.max_force_n}), |T| {t:.2f} N m (max {lim.max_torque_nm})"
            )

    def _check_stale(self) -> None:
        if self.__source is None or self.state is not SafetyState.OK:
            return
        last = self._last_wrench_s if self._last_wrench_s is not None else self._started_s
        assert last is not None
        age = self._now() - last
        if age > self.config.force.max_wrench_age_s:
            self._latch(
                SafetyState.HOLD,
                "stale_wrench",
                f"no wrench for {age:.3f} s (max {self.config.force.max_wrench_age_s})",
            )

    def _check_corridor(self, p_target_m: FloatArray) -> None:
        assert self._hole_estimate is not None
        T_hole = self._hole_estimate(self._now() + self._dt)  # the target is for the cycle's end
        if T_hole is None:
            return
        d = p_target_m - T_hole.position_m
        z_hole = T_hole.rotation[:, 2]
        depth = float(z_hole @ d)
        if depth <= 0.0:
            return
        lateral = float(np.linalg.norm(d - depth * z_hole))
        self.corridor_peak_m = max(self.corridor_peak_m, lateral)
        if lateral > self._corridor_radius_m:
            self._latch(
                SafetyState.STOPPED,
                "corridor_exit",
                f"target {lateral * 1e3:.1f} mm off the hole's axis at {depth * 1e3:.1f} mm "
                f"below its entry (corridor {self.config.corridor_radius_mm:g} mm)",
            )

    def _start_retreat(self, detail: str) -> None:
        assert self._pos is not None
        z_tool_base = self._R_sp[:, 2]
        target = self._pos.position - self.config.force.retreat_distance_m * z_tool_base
        self._retreat_target = np.clip(target, self._box_lo, self._box_hi)
        self._latch(SafetyState.RETREAT, "force_abort", detail)

    # ----------------------------------------------------------------- set-point generation

    def _taus(self) -> tuple[float, float]:
        return _TAU_POSITION_CYCLES * self._dt, _TAU_VELOCITY_CYCLES * self._dt

    def _step_track(self, T_target: Pose, twist: FloatArray) -> None:
        assert self._pos is not None and self._rot is not None
        p_target = np.clip(T_target.position_m, self._box_lo, self._box_hi)
        if not np.array_equal(p_target, T_target.position_m):
            self.workspace_clamps += 1
        if not self.config.shape_motion:
            self._pass_through(p_target, p_target != T_target.position_m, T_target.rotation, twist)
            return
        v_ff = twist[:3]
        if np.any(p_target != T_target.position_m):
            v_ff = np.where(p_target == T_target.position_m, v_ff, 0.0)
        tau_p, tau_v = self._taus()
        v_des = desired_velocity(self._pos, p_target, v_ff, self._lin, tau_position_s=tau_p)
        e_rot = Rotation.from_matrix(T_target.rotation @ self._R_sp.T).as_rotvec()
        rot0 = self._rot._replace(position=np.zeros(3))
        w_des = desired_velocity(rot0, e_rot, twist[3:], self._ang, tau_position_s=tau_p)
        scale = self._joint_speed_scale(np.concatenate([v_des, w_des]))
        self._pos = velocity_step(self._pos, v_des * scale, self._lin, self._dt, tau_v)
        self._rotate(velocity_step(rot0, w_des * scale, self._ang, self._dt, tau_v))

    def _pass_through(
        self,
        p_target: FloatArray,
        clamped: NDArray[np.bool_],
        R_target: FloatArray,
        twist: FloatArray,
    ) -> None:
        """The command as given (clamped into the box, terminal speed capped; no velocity out of
        the box along a clamped axis), recorded as the set-point state so that a later hold or
        retreat brakes from it smoothly."""
        assert self._pos is not None
        v = np.where(clamped, 0.0, np.asarray(twist[:3], dtype=np.float64))
        speed = float(np.linalg.norm(v))
        if speed > self.config.tcp_speed_m_s:
            v *= self.config.tcp_speed_m_s / speed
        w = np.array(twist[3:], dtype=np.float64)
        w_norm = float(np.linalg.norm(w))
        if w_norm > self.config.angular_speed_rad_s:
            w *= self.config.angular_speed_rad_s / w_norm
        a = (v - self._pos.velocity) / self._dt
        self._pos = TrackerState(p_target.copy(), v, a)
        self._rot = TrackerState(np.zeros(3), w, np.zeros(3))
        self._R_sp = np.array(R_target, dtype=np.float64)

    def _step_brake(self) -> None:
        assert self._pos is not None and self._rot is not None
        _, tau_v = self._taus()
        self._pos = velocity_step(self._pos, np.zeros(3), self._lin, self._dt, tau_v)
        rot0 = self._rot._replace(position=np.zeros(3))
        self._rotate(velocity_step(rot0, np.zeros(3), self._ang, self._dt, tau_v))

    def _step_retreat(self) -> None:
        assert self._pos is not None and self._rot is not None and self._retreat_target is not None
        tau_p, tau_v = self._taus()
        v_des = desired_velocity(
            self._pos, self._retreat_target, np.zeros(3), self._retreat_lin, tau_position_s=tau_p
        )
        self._pos = velocity_step(self._pos, v_des, self._retreat_lin, self._dt, tau_v)
        rot0 = self._rot._replace(position=np.zeros(3))
        self._rotate(velocity_step(rot0, np.zeros(3), self._ang, self._dt, tau_v))
        done = np.linalg.norm(self._pos.position - self._retreat_target) < _RETREAT_DONE_M
        if done and np.linalg.norm(self._pos.velocity) < _RETREAT_DONE_M:
            self.state = SafetyState.STOPPED
            self._event("retreat_done", f"backed out {self.config.force.retreat_distance_m} m")

    def _rotate(self, step: TrackerState) -> None:
        self._rot = step
        self._R_sp = Rotation.from_rotvec(step.position).as_matrix() @ self._R_sp

    def _joint_speed_scale(self, twist_des: FloatArray) -> float:
        if self._chain is None or self._pos is None:
            return 1.0
        assert self._q_seed is not None
        # Track the set-point's joint angles with one damped Newton step per cycle (the
        # set-point moves a few mm per cycle at most; a full IK would cost ~3 ms here).
        J = self._chain.jacobian(self._q_seed)
        damping = 1e-3  # [m or rad], as solve_ik's
        JJt = J @ J.T + damping**2 * np.eye(6)
        e = pose_error(Pose(self._pos.position, self._R_sp), self._chain.fk(self._q_seed))
        self._q_seed = np.clip(
            self._q_seed + J.T @ np.linalg.solve(JJt, e),
            self._chain.spec.lower_rad,
            self._chain.spec.upper_rad,
        )
        qdot = J.T @ np.linalg.solve(JJt, twist_des)
        limit = self._chain.spec.velocity_rad_s * self.config.joint_speed_fraction
        ratio = float(np.max(np.abs(qdot) / limit))
        return 1.0 if ratio <= 1.0 else 1.0 / ratio

    def _forward(self) -> None:
        assert self._pos is not None and self._rot is not None
        twist = np.concatenate([self._pos.velocity, self._rot.velocity])
        self.__backend.command(Pose(self._pos.position, self._R_sp), twist)

    # ----------------------------------------------------------------- wrench view

    def _take_wrenches(self) -> list[Wrench]:
        self._poll_wrenches()
        out = list(self._wrenches)
        self._wrenches.clear()
        return out

    def _zero_wrench(self) -> None:
        if self.__source is not None:
            self.__source.zero()

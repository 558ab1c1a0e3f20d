"""The runtime on a real clock: :class:`~vfal.runtime.loop.ControlLoop` in its own thread at the
arm's rate (125 Hz), with deadline monitoring, a jitter histogram, a watchdog, and vision in a
worker thread.

Threads of a hardware session (``vfal robot``)::

    stream-motion-rx   the Stream Motion client: answers every status with one command from
                       its jerk-limited tracker; brakes by itself when command() stops (50 ms)
    vfal-control       RealtimeLoop: ControlLoop.cycle() every period (read wrenches, poll
                       vision, VFAL step, SafetyLayer.command), then the watchdog
    vfal-vision        VisionWorker: captures at its own rate, estimates, and hands over
                       time-stamped estimates that the loop polls (never blocks on)

**Thread, not process.** The loop, the safety layer and the client share the tracker state
and the newest status every cycle; in one process that is a lock and a copy, across processes a
round trip of IPC per cycle (plus serialisation) inside the 8 ms budget, and a second place to
get the shutdown order right. The cost is the GIL: the receive thread, the vision worker and the
loop take turns, so the session runs with a 0.5 ms switch interval and the loop's work (1-3 ms,
most of it the client's IK and the controller) stays well inside a period. On a real cell run
the whole ``vfal robot`` process at real-time priority (``chrt -f 50``); a vision estimator
heavy enough to starve the loop belongs in its own process behind the same
:class:`TargetEstimator` interface.

**Jitter** is the lateness of each cycle's start against its deadline ``t0 + k * period``
(:attr:`Cycle.late_s`), collected in :class:`JitterStats` (p50, p99, max and a histogram). A
*missed deadline* is a cycle that starts more than half a period late (ControlLoop's count).

**Watchdog** (:class:`WatchdogConfig`), checked after every cycle; each rule stops the task by
latching the safety layer's HOLD, so the set-point decelerates to rest at the configured
Cartesian limits while the loop keeps cycling, and the thread ends once it is at rest:

1. *Missed deadline*: a cycle started more than ``max_late_s`` late.
2. *Stale wrench*: the safety layer latched HOLD because no F/T sample came for
   ``max_wrench_age_s`` (its own rule, in the same cycle's command).
3. *Stale robot state*: the newest status is older than ``max_state_age_s``.
4. *Controller fault* (the client's ``fault``: error or e-stop bit, no status for 100 ms): the
   client has already stopped commanding and the controller stops the arm; the thread ends at
   once.

If the control thread itself stalls, nothing here can run: the client's receive thread brakes to
rest on its own after ``command_timeout_s`` without a command (the backstop).

Detection latency: rule 2 stops in the cycle that sees the age exceed the limit, so from the
last sample to the braking command it is at most ``max_wrench_age_s`` + one period + that
cycle's lateness; rules 1 and 3 are detected after a cycle and act in the next one (+ one
period).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from vfal.control import ControlCommand, TargetObservation
from vfal.interfaces import Clock, ToolState
from vfal.runtime.loop import Controller, ControlLoop, Cycle
from vfal.safety import SafetyLayer, SafetyState
from vfal.spatial import Pose, Wrench

FloatArray = NDArray[np.float64]

JITTER_BIN_EDGES_MS = (0.0, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, math.inf)
"""Histogram bins of cycle lateness [ms]: fine below 1 ms (spin wake-ups), then doubling up to
the watchdog's range."""


class StopReason(StrEnum):
    """Why the real-time loop ended."""

    COMPLETED = "completed"
    """The task reached its end (the controller's DONE)."""
    TASK_FAILED = "task_failed"
    """The controller gave up (FAILED: retries exhausted)."""
    TIME_LIMIT = "time_limit"
    """The session's duration ran out."""
    OPERATOR_STOP = "operator_stop"
    """:meth:`RealtimeLoop.request_stop` (Ctrl-C)."""
    MISSED_DEADLINE = "missed_deadline"
    STALE_WRENCH = "stale_wrench"
    STALE_STATE = "stale_state"
    NAN_COMMAND = "nan_command"
    """The safety layer refused a non-finite command."""
    FORCE_ABORT = "force_abort"
    """A force or torque limit: the safety layer retreated and stopped."""
    CONTROLLER_FAULT = "controller_fault"
    """The robot controller reported an error or e-stop, or went silent."""
    LOOP_ERROR = "loop_error"
    """An exception in a cycle (the controller's or a driver's)."""


FAULT_REASONS = frozenset(
    {
        StopReason.MISSED_DEADLINE,
        StopReason.STALE_WRENCH,
        StopReason.STALE_STATE,
        StopReason.NAN_COMMAND,
        StopReason.FORCE_ABORT,
        StopReason.CONTROLLER_FAULT,
        StopReason.LOOP_ERROR,
    }
)
"""Reasons that are faults (``vfal robot`` exits 1 on them)."""


@dataclass(frozen=True)
class WatchdogConfig:
    """Thresholds of the watchdog (module docstring).

    Attributes:
        max_late_s: A cycle starting later than this after its deadline stops the task [s]
            (default 3 periods: the arm has then followed a target 4 cycles old, and the
            client's own brake, at 50 ms without a command, is still ahead).
        max_state_age_s: The newest robot status older than this stops the task [s] (default
            6 periods; the client declares the controller silent at 100 ms).
        brake_timeout_s: Longest deceleration before the loop ends anyway [s] (a 0.25 m/s
            set-point stops in ~0.2 s at the default 2 m/s^2 and 50 m/s^3).
    """

    max_late_s: float = 0.024
    max_state_age_s: float = 0.048
    brake_timeout_s: float = 2.0

    def __post_init__(self) -> None:
        for name, hi in (("max_late_s", 0.5), ("max_state_age_s", 1.0), ("brake_timeout_s", 30.0)):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 < v <= hi):
                raise ValueError(f"{name}: {v} is outside the allowed range (0, {hi}] s")


class JitterStats:
    """Lateness of every cycle [s], summarised in ms."""

    def __init__(self) -> None:
        self._late_s: list[float] = []

    def add(self, late_s: float) -> None:
        self._late_s.append(late_s)

    @property
    def count(self) -> int:
        return len(self._late_s)

    def percentile_ms(self, q: float) -> float:
        if not self._late_s:
            return 0.0
        return float(np.percentile(self._late_s, q) * 1e3)

    def max_ms(self) -> float:
        return max(self._late_s, default=0.0) * 1e3

    def histogram(self) -> dict[str, list[float] | list[int]]:
        """Counts per bin of :data:`JITTER_BIN_EDGES_MS` (``edges_ms`` has one more entry)."""
        counts, _ = np.histogram(np.asarray(self._late_s) * 1e3, bins=JITTER_BIN_EDGES_MS)
        return {"edges_ms": list(JITTER_BIN_EDGES_MS), "counts": [int(c) for c in counts]}

    def summary(self) -> dict[str, Any]:
        return {
            "jitter_p50_ms": self.percentile_ms(50),
            "jitter_p99_ms": self.percentile_ms(99),
            "jitter_max_ms": self.max_ms(),
            "jitter_histogram": self.histogram(),
        }


class TimedController:
    """Wraps a controller and records how long each ``step`` takes [s] (perf_counter)."""

    def __init__(self, inner: Controller) -> None:
        self.inner = inner
        self.step_s: list[float] = []

    def step(
        self,
        now_s: float,
        tool_state: ToolState,
        wrench: Wrench | None,
        new_observations: list[TargetObservation],
    ) -> ControlCommand:
        t = time.perf_counter()
        cmd = self.inner.step(now_s, tool_state, wrench, new_observations)
        self.step_s.append(time.perf_counter() - t)
        return cmd

    def summary(self) -> dict[str, float]:
        s = np.asarray(self.step_s) * 1e3 if self.step_s else np.zeros(1)
        return {
            "controller_step_p50_ms": float(np.percentile(s, 50)),
            "controller_step_p99_ms": float(np.percentile(s, 99)),
            "controller_step_max_ms": float(np.max(s)),
        }


@dataclass
class WatchdogTrip:
    """What stopped the loop, and when (times on the loop's clock [s]).

    Attributes:
        reason: Why.
        detail: Human-readable detail.
        detected_s: When the rule fired.
        stop_command_s: Start of the first cycle whose command brakes (None: nothing could be
            commanded, e.g. a controller fault).
        fault_s: When the fault began, where known (the last F/T sample for a stale wrench).
        rest_s: When the set-point reached rest (None if it did not within the timeout).
    """

    reason: StopReason
    detail: str
    detected_s: float
    stop_command_s: float | None = None
    fault_s: float | None = None
    rest_s: float | None = None

    def to_json(self) -> dict[str, Any]:
        def ms(a: float | None, b: float | None) -> float | None:
            return None if a is None or b is None else (b - a) * 1e3

        return {
            "reason": self.reason.value,
            "detail": self.detail,
            "detected_s": self.detected_s,
            "stop_command_s": self.stop_command_s,
            "fault_s": self.fault_s,
            "rest_s": self.rest_s,
            "fault_to_stop_command_ms": ms(self.fault_s, self.stop_command_s),
            "stop_command_to_rest_ms": ms(self.stop_command_s, self.rest_s),
        }


_LAYER_REASONS = {
    "stale_wrench": StopReason.STALE_WRENCH,
    "nan_command": StopReason.NAN_COMMAND,
    "force_abort": StopReason.FORCE_ABORT,
}


class RealtimeLoop:
    """Runs ``loop`` in a dedicated thread until a stop condition, then brakes to rest.

    Args:
        loop: The runtime's loop; its robot must be ``layer``, its clock a real one.
        layer: The safety layer the loop commands (the watchdog latches its HOLD).
        watchdog: Thresholds.
        backend_fault: Returns why the robot backend stopped accepting commands (None: fine).
        on_cycle: Called after every cycle in the loop's thread; a returned reason ends the
            task (e.g. the controller reached DONE).
        max_duration_s: Stop after this long (None: no limit) [s].
    """

    def __init__(
        self,
        loop: ControlLoop,
        layer: SafetyLayer,
        watchdog: WatchdogConfig | None = None,
        *,
        backend_fault: Callable[[], str | None] = lambda: None,
        on_cycle: Callable[[Cycle], StopReason | None] | None = None,
        max_duration_s: float | None = None,
    ) -> None:
        if max_duration_s is not None and not max_duration_s > 0:
            raise ValueError(f"max_duration_s: {max_duration_s} must be > 0")
        self.loop = loop
        self.layer = layer
        self.watchdog = watchdog if watchdog is not None else WatchdogConfig()
        self.jitter = JitterStats()
        self.trip: WatchdogTrip | None = None
        self.started_s: float | None = None
        self.ended_s: float | None = None
        self._backend_fault = backend_fault
        self._on_cycle = on_cycle
        self._max_duration_s = max_duration_s
        self._stop_requested = threading.Event()
        self._thread: threading.Thread | None = None

    # ----------------------------------------------------------------- control

    def start(self) -> RealtimeLoop:
        if self._thread is not None:
            raise RuntimeError("RealtimeLoop.start() called twice")
        self._thread = threading.Thread(target=self._run, name="vfal-control", daemon=True)
        self._thread.start()
        return self

    def request_stop(self) -> None:
        """Asks the loop to brake to rest and end (any thread)."""
        self._stop_requested.set()

    def join(self, timeout_s: float | None = None) -> bool:
        """Waits for the thread; True once it has ended."""
        if self._thread is None:
            return True
        self._thread.join(timeout_s)
        return not self._thread.is_alive()

    def run(self) -> WatchdogTrip:
        """Starts the thread and waits for it (Ctrl-C requests a braked stop)."""
        self.start()
        while True:
            try:
                if self.join(0.1):
                    break
            except KeyboardInterrupt:  # interactive: brake, then end as usual
                self.request_stop()
        assert self.trip is not None
        return self.trip

    @property
    def missed_deadlines(self) -> int:
        return self.loop.missed_deadlines

    # ----------------------------------------------------------------- the thread

    def _run(self) -> None:
        clock = self.loop.clock
        try:
            while True:
                c = self.loop.cycle()
                self.jitter.add(c.late_s)
                if self.started_s is None:
                    self.started_s = c.time_s
                if self.trip is None:
                    self.trip = self._check(c)
                    if self.trip is None:
                        continue
                    if self.trip.reason is StopReason.CONTROLLER_FAULT:
                        break
                elif self.trip.stop_command_s is None:
                    self.trip.stop_command_s = c.time_s
                if self._brake_done(c.time_s):
                    break
        except Exception as e:  # a cycle raised: brake without the controller
            self._brake_after_error(clock, e)
        self.ended_s = clock.now_s()

    def _check(self, c: Cycle) -> WatchdogTrip | None:
        """The stop conditions after a cycle; latches HOLD for those that brake."""
        now = c.time_s
        layer_reason = self._layer_trip(now)
        if layer_reason is not None:
            return layer_reason
        fault = self._backend_fault()
        if fault is not None:
            return WatchdogTrip(StopReason.CONTROLLER_FAULT, fault, now)
        reason: StopReason | None = None
        detail = ""
        wd = self.watchdog
        state_age = now - self.layer.tool_state().time_s
        if c.late_s > wd.max_late_s:
            reason = StopReason.MISSED_DEADLINE
            detail = f"cycle started {c.late_s * 1e3:.1f} ms late (max {wd.max_late_s * 1e3:g})"
        elif state_age > wd.max_state_age_s:
            reason = StopReason.STALE_STATE
            detail = f"newest robot status {state_age * 1e3:.1f} ms old"
        elif self._stop_requested.is_set():
            reason, detail = StopReason.OPERATOR_STOP, "stop requested"
        elif self._on_cycle is not None and (r := self._on_cycle(c)) is not None:
            reason, detail = r, f"stage {c.command.stage.value}"
        elif (
            self._max_duration_s is not None
            and self.started_s is not None
            and now - self.started_s >= self._max_duration_s
        ):
            reason, detail = StopReason.TIME_LIMIT, f"{self._max_duration_s:g} s elapsed"
        if reason is None:
            return None
        self.layer.hold(reason.value, detail)
        return WatchdogTrip(reason, detail, now)

    def _layer_trip(self, now: float) -> WatchdogTrip | None:
        """The safety layer latched something itself during this cycle's command."""
        if self.layer.state is SafetyState.OK:
            return None
        ev = self.layer.events[-1] if self.layer.events else None
        kind = ev.kind if ev is not None else "hold"
        reason = _LAYER_REASONS.get(kind, StopReason.LOOP_ERROR)
        t_ev = ev.time_s if ev is not None else now
        fault_s = self.layer.last_wrench_time_s if reason is StopReason.STALE_WRENCH else None
        # The layer brakes (or retreats) in the very command that latched.
        return WatchdogTrip(reason, ev.detail if ev else "", t_ev, t_ev, fault_s)

    def _brake_done(self, now: float) -> bool:
        assert self.trip is not None
        if self.layer.state is SafetyState.RETREAT:
            return now - self.trip.detected_s > self.watchdog.brake_timeout_s + _RETREAT_ALLOWANCE_S
        if self.layer.at_rest:
            self.trip.rest_s = now
            return True
        return now - self.trip.detected_s > self.watchdog.brake_timeout_s

    def _brake_after_error(self, clock: Clock, e: Exception) -> None:
        now = clock.now_s()
        detail = f"{type(e).__name__}: {e}"
        if self.trip is None:
            self.trip = WatchdogTrip(StopReason.LOOP_ERROR, detail, now)
        self.layer.hold(StopReason.LOOP_ERROR.value, detail)
        period = self.loop.period_s
        t = now
        try:
            T_hold = self.layer.tool_state().T_base_tool
            while not self._brake_done(t):
                if self.trip.stop_command_s is None:
                    self.trip.stop_command_s = t
                self.layer.command(T_hold, np.zeros(6))  # HOLD: the target is ignored
                t += period
                clock.sleep_until(t)
                t = clock.now_s()
        except Exception:  # the backend is gone too; its own brake takes over
            pass


_RETREAT_ALLOWANCE_S = 5.0
"""Extra time a force-abort retreat may take before the loop ends anyway [s] (0.02 m at the
retreat speed of 0.02 m/s is 1 s; the rest is margin)."""


# ===================================================================== vision worker


class TargetEstimator(Protocol):
    """One capture and estimate: what the vision worker runs at its rate.

    ``estimate(capture_time_s)`` captures (or is told the capture time of) one frame and
    returns the hole estimate stamped with its capture time, and with the time it becomes
    available if that is later than when the call returns (a modelled latency); None for a
    dropped frame.
    """

    def estimate(self, capture_time_s: float) -> TargetObservation | None: ...


class VisionWorker:
    """Implements :class:`vfal.runtime.vision.VisionSource` with the estimator in its own thread.

    Each capture runs ``estimator.estimate`` in the worker thread; the result is stamped
    available no earlier than when it was actually finished, and :meth:`poll` (the control
    loop, never blocking on vision) hands over those available by ``now_s``, oldest first.
    An estimator exception is counted (``errors``) and the worker carries on.

    Args:
        estimator: The capture-and-estimate step.
        clock: The runtime's clock (time stamps).
        rate_hz: Capture rate [Hz].
    """

    def __init__(self, estimator: TargetEstimator, clock: Clock, rate_hz: float) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz: {rate_hz} must be > 0")
        self.estimator = estimator
        self.clock = clock
        self.period_s = 1.0 / rate_hz
        self.captures = 0
        self.delivered = 0
        self.errors = 0
        self.last_error: str | None = None
        self._pending: deque[TargetObservation] = deque(maxlen=256)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> VisionWorker:
        self._thread = threading.Thread(target=self._run, name="vfal-vision", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def __enter__(self) -> VisionWorker:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def poll(self, now_s: float) -> list[TargetObservation]:
        out = []
        with self._lock:
            while self._pending and self._pending[0].available_time_s <= now_s:
                out.append(self._pending.popleft())
        self.delivered += len(out)
        return out

    def _run(self) -> None:
        t_next = self.clock.now_s()
        while not self._stop.is_set():
            t_cap = self.clock.now_s()
            try:
                obs = self.estimator.estimate(t_cap)
            except Exception as e:
                self.errors += 1
                self.last_error = f"{type(e).__name__}: {e}"
                obs = None
            self.captures += 1
            if obs is not None:
                done = self.clock.now_s()
                if obs.available_time_s < done:
                    obs = replace(obs, available_time_s=done)
                with self._lock:
                    self._pending.append(obs)
            t_next += self.period_s
            now = self.clock.now_s()
            while t_next <= now:  # fell behind: skip captures rather than burst
                t_next += self.period_s
            # A plain sleep, not the clock's spin: the control loop needs the CPU more.
            self._stop.wait(t_next - now)


@dataclass
class SyntheticHoleCamera:
    """The fake cell's stand-in for a camera (there is none on the fake controller).

    The hole is ``T_base_hole`` moved by ``amplitude_m * sin(2 pi t / period_s)`` (base frame);
    each estimate adds white Gaussian noise of std ``position_noise_m`` per position component
    and ``rotation_noise_rad`` per rotation-vector component, and becomes available
    ``latency_s`` after capture.

    Attributes:
        T_base_hole: Hole frame at rest in the robot base frame (+z into the hole).
        amplitude_m: (3,) motion amplitude per base axis [m].
        period_s: Motion period [s].
        latency_s: Capture-to-availability delay [s].
        position_noise_m: Position noise std [m].
        rotation_noise_rad: Rotation noise std [rad].
        seed: Noise seed.
    """

    T_base_hole: Pose
    amplitude_m: FloatArray = field(default_factory=lambda: np.zeros(3))
    period_s: float = 10.0
    latency_s: float = 0.08
    position_noise_m: float = 7e-4
    rotation_noise_rad: float = math.radians(0.3)
    seed: int = 0

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    def true_pose(self, t_s: float) -> Pose:
        s = math.sin(2.0 * math.pi * t_s / self.period_s)
        return Pose(self.T_base_hole.position_m + self.amplitude_m * s, self.T_base_hole.rotation)

    def estimate(self, capture_time_s: float) -> TargetObservation:
        T = self.true_pose(capture_time_s)
        dp = self._rng.normal(0.0, self.position_noise_m, 3)
        dr = self._rng.normal(0.0, self.rotation_noise_rad, 3)
        R = Pose.from_position_rotvec(np.zeros(3), dr).rotation @ T.rotation
        return TargetObservation(
            capture_time_s,
            capture_time_s + self.latency_s,
            Pose(T.position_m + dp, R),
        )

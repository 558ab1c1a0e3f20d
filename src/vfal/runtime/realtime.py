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

**Thread or process** (the cell's ``runtime.streaming``). With ``thread`` the loop, the
safety layer and the client share the tracker state and the newest status every cycle through
a lock and a copy. The cost is the GIL: the receive thread, the vision worker and the
loop take turns, so the session runs with a 0.5 ms switch interval and the loop's work (1-3 ms,
most of it the client's IK and the controller) stays well inside a period. The session puts all
of its threads at SCHED_FIFO 50 and keeps the GC out of the cycle (:mod:`vfal.runtime.layout`,
the cell's ``runtime.priority`` and ``runtime.gc``); a vision estimator
heavy enough to starve the loop belongs in its own process behind the same
:class:`TargetEstimator` interface. With ``process`` the client runs in a child process
(:mod:`vfal.runtime.stream_process`: the same interface, shared memory instead of the lock,
and a fault when the child dies).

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
4. *Controller fault* (the client's ``fault``: error or e-stop bit, no status for 100 ms, the
   streaming process gone): the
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

import threading
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from vfal.interfaces import Clock
from vfal.runtime.jitter import JITTER_BIN_EDGES_MS, JitterStats, TimedController
from vfal.runtime.loop import ControlLoop, Cycle
from vfal.runtime.vision_worker import SyntheticHoleCamera, TargetEstimator, VisionWorker
from vfal.runtime.watchdog import FAULT_REASONS, StopReason, WatchdogConfig, WatchdogTrip
from vfal.safety import SafetyLayer, SafetyState

FloatArray = NDArray[np.float64]

__all__ = [
    "FAULT_REASONS",
    "JITTER_BIN_EDGES_MS",
    "JitterStats",
    "RealtimeLoop",
    "StopReason",
    "SyntheticHoleCamera",
    "TargetEstimator",
    "TimedController",
    "VisionWorker",
    "WatchdogConfig",
    "WatchdogTrip",
]


_LAYER_REASONS = {
    "stale_wrench": StopReason.STALE_WRENCH,
    "nan_command": StopReason.NAN_COMMAND,
    "force_abort": StopReason.FORCE_ABORT,
    "corridor_exit": StopReason.CORRIDOR_EXIT,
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

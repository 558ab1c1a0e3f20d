"""The real-time loop's watchdog: why a session stops (:class:`StopReason`), the thresholds
(:class:`WatchdogConfig`) and what tripped (:class:`WatchdogTrip`). The rules are in
:mod:`vfal.runtime.realtime`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Any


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
    VISION_ENDED = "vision_ended"
    """The replayed RGB-D recording has no more frames (a cell's ``vision.loop`` off)."""
    MISSED_DEADLINE = "missed_deadline"
    STALE_WRENCH = "stale_wrench"
    STALE_STATE = "stale_state"
    NAN_COMMAND = "nan_command"
    """The safety layer refused a non-finite command."""
    FORCE_ABORT = "force_abort"
    """A force or torque limit: the safety layer retreated and stopped."""
    CORRIDOR_EXIT = "corridor_exit"
    """Below the hole's entry plane the target left the lateral corridor: the layer stopped."""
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
        StopReason.CORRIDOR_EXIT,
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

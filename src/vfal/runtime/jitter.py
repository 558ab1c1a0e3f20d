"""Timing of the real-time loop: cycle lateness (:class:`JitterStats`, its histogram bins
:data:`JITTER_BIN_EDGES_MS`) and the controller's step time (:class:`TimedController`)."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from vfal.control import ControlCommand, TargetObservation
from vfal.interfaces import ToolState
from vfal.runtime.loop import Controller
from vfal.spatial import Wrench

JITTER_BIN_EDGES_MS = (0.0, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, math.inf)
"""Histogram bins of cycle lateness [ms]: fine below 1 ms (spin wake-ups), then doubling up to
the watchdog's range."""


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

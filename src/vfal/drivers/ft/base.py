"""What every F/T source shares: a zeroing bias in the sensor frame and the mounting transform."""

from __future__ import annotations

import threading
from collections import deque

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vfal.drivers.ft.mounting import SensorMounting
from vfal.spatial import Wrench

FloatArray = NDArray[np.float64]


class NoSampleError(RuntimeError):
    """zero() with no raw sample to take the bias from."""


class BiasedWrenchBuffer:
    """Raw sensor samples in, zeroed tool-frame :class:`Wrench` samples out (thread-safe).

    Args:
        mounting: Sensor to tool transform.
        zero_window: How many of the newest raw samples :meth:`zero` averages.
    """

    def __init__(self, mounting: SensorMounting, zero_window: int = 25) -> None:
        if not 1 <= zero_window <= 10_000:
            raise ValueError(f"zero_window: {zero_window} is outside [1, 10000]")
        self.mounting = mounting
        self._bias = np.zeros(6)
        self._recent: deque[FloatArray] = deque(maxlen=zero_window)
        self._out: deque[Wrench] = deque(maxlen=65_536)
        self._lock = threading.Lock()

    def push(self, time_s: float, raw_sensor: ArrayLike) -> None:
        """One raw sample (6,) in sensor units [N, N m], sensor frame."""
        raw = np.asarray(raw_sensor, dtype=np.float64).reshape(6)
        with self._lock:
            self._recent.append(raw)
            self._out.append(Wrench(time_s, self.mounting.to_tool(raw - self._bias)))

    def drain(self) -> list[Wrench]:
        with self._lock:
            out = list(self._out)
            self._out.clear()
        return out

    def zero(self) -> None:
        """The mean of the newest raw samples becomes the bias (tool out of contact)."""
        with self._lock:
            if not self._recent:
                raise NoSampleError("zero(): no sample received yet to take the bias from")
            self._bias = np.mean(np.array(self._recent), axis=0)

    @property
    def bias_sensor(self) -> FloatArray:
        return self._bias.copy()

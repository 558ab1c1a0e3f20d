"""The controller's own force sensor, read from Stream Motion status packets (type 204)."""

from __future__ import annotations

from typing import Protocol

from vfal.drivers.fanuc.stream_motion.client import ForceSample
from vfal.drivers.ft.base import BiasedWrenchBuffer, FloatArray
from vfal.drivers.ft.mounting import SensorMounting
from vfal.spatial import Wrench


class ForceSampleSource(Protocol):
    """What the wrench source reads: the Stream Motion client, in this process or another."""

    @property
    def control_period_s(self) -> float: ...

    def take_force_samples(self) -> list[ForceSample]: ...


class StreamMotionWrenchSource:
    """Implements :class:`vfal.interfaces.WrenchSource` on a client whose config has
    ``request_force=True``: one sample per status (125 Hz), time-stamped on receipt.

    The status carries Fx Fy Fz [N] and Mx My Mz [N m] in the sensor's frame (the reference
    does not name it); ``mounting`` states where that frame is and its sign.
    """

    def __init__(
        self, client: ForceSampleSource, mounting: SensorMounting, zero_window: int = 25
    ) -> None:
        self._client = client
        self._buffer = BiasedWrenchBuffer(mounting, zero_window)

    @property
    def sample_rate_hz(self) -> float:
        return 1.0 / self._client.control_period_s

    def read(self) -> list[Wrench]:
        for s in self._client.take_force_samples():
            self._buffer.push(s.time_s, s.force)
        return self._buffer.drain()

    @property
    def bias_sensor(self) -> FloatArray:
        """The zeroing bias, (6,) raw sensor units in the sensor frame [N, N m]."""
        return self._buffer.bias_sensor

    def zero(self) -> None:
        for s in self._client.take_force_samples():
            self._buffer.push(s.time_s, s.force)
        self._buffer.zero()

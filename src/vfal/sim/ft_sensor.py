"""The simulated wrist F/T sensor (FS-15iA): the cell's :class:`~vfal.interfaces.WrenchSource`.

The cell computes the true wrench on the tool from MuJoCo's sensor at the sensor site
(:meth:`vfal.sim.cell.SimCell.true_wrench_tool`); this adds what the real sensor adds: its
sample rate, bias, noise, delay, and the zeroing at rest.
"""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING

import numpy as np

from vfal.spatial import Wrench
from vfal.spatial.wrench import wrench_from_array

if TYPE_CHECKING:
    from vfal.sim.cell import SimCell

NOISE_BLOCK = 1000  # sensor noise samples drawn per NumPy call


class SimWrenchSensor:
    """The FS-15iA as a :class:`~vfal.interfaces.WrenchSource`: samples at its rate, adds bias
    and noise, delivers after its delay. With ``sensor.payload_compensation`` "rest" its raw
    samples also carry the payload's weight, which only :meth:`zero` at rest takes out."""

    def __init__(self, cell: SimCell):
        self._cell = cell
        cfg = cell.scenario.sensor
        self.cfg = cfg
        self._pending: deque[tuple[float, Wrench]] = deque()  # (available at [s], sample)
        self._bias = np.zeros(6)
        self._zero = np.zeros(6)
        self._raw: deque[tuple[float, ...]] = deque(maxlen=25)  # raw samples, Python floats
        self._delay_s = float(cfg.delay_s)

    @property
    def sample_rate_hz(self) -> float:
        return self.cfg.rate_hz

    def _reset(self) -> None:
        c = self.cfg
        self._rng = self._cell.rng_sensor
        self._bias = np.concatenate(
            [
                self._rng.uniform(c.bias_force_n.low, c.bias_force_n.high, 3),
                self._rng.uniform(c.bias_torque_nm.low, c.bias_torque_nm.high, 3),
            ]
        )
        self._zero = np.zeros(6)
        self._bias_list, self._zero_list = self._bias.tolist(), self._zero.tolist()
        self._pending.clear()
        self._raw.clear()
        self._refill_noise()

    def _refill_noise(self) -> None:
        """Draws the next 1000 samples' noise at once (one NumPy call, not one per sample)."""
        std = np.array([self.cfg.force_noise_n] * 3 + [self.cfg.torque_noise_nm] * 3)
        self._noise = (self._rng.standard_normal((NOISE_BLOCK, 6)) * std).tolist()
        self._noise_i = 0

    def _sample(self) -> None:
        cell = self._cell
        t = cell._steps * cell.dt_s  # cell.time_s, without the property's call
        i = self._noise_i
        if i >= NOISE_BLOCK:
            self._refill_noise()
            i = 0
        # raw = true wrench + bias + noise; the reading is raw - zero. In Python floats, element
        # by element (see SimCell._true_wrench_floats), written out: twice per control period,
        # where loops over zip would cost more than the arithmetic.
        w0, w1, w2, w3, w4, w5 = cell._true_wrench_floats()
        if cell._payload_from_rest:
            q0, q1, q2, q3, q4, q5 = cell._payload_tool_list
            w0, w1, w2, w3, w4, w5 = w0 + q0, w1 + q1, w2 + q2, w3 + q3, w4 + q4, w5 + q5
        b0, b1, b2, b3, b4, b5 = self._bias_list
        n0, n1, n2, n3, n4, n5 = self._noise[i]
        r0, r1, r2 = w0 + b0 + n0, w1 + b1 + n1, w2 + b2 + n2
        r3, r4, r5 = w3 + b3 + n3, w4 + b4 + n4, w5 + b5 + n5
        self._noise_i = i + 1
        self._raw.append((r0, r1, r2, r3, r4, r5))
        z0, z1, z2, z3, z4, z5 = self._zero_list
        reading = np.array([r0 - z0, r1 - z1, r2 - z2, r3 - z3, r4 - z4, r5 - z5])
        self._pending.append((t + self._delay_s, wrench_from_array(t, reading)))

    def read(self) -> list[Wrench]:
        pending = self._pending
        until = self._cell.time_s + 1e-12
        out = []
        while pending and pending[0][0] <= until:
            out.append(pending.popleft()[1])
        return out

    def zero(self) -> None:
        """Bias := mean of the last 25 raw samples (0.1 s at 250 Hz), taken out of contact."""
        if self._raw:
            self._zero = np.mean(np.asarray(self._raw), axis=0)
            self._zero_list = self._zero.tolist()

"""Online fin-peak detector (paper: failure recovery; Experiment Setup: "Eight fins ... generate
eight force/torque peaks").

Input each cycle: the push force ``f = -Fz`` [N] (positive when pushing in, reaction
convention), lightly smoothed by an EMA. A hysteresis state machine on it:

* RISING: track the running maximum; when ``f`` falls ``prominence_n`` below it and the maximum
  reached ``min_peak_n``, that maximum is a fin peak (a fin snapped through): count it and go
  FALLING.
* FALLING: track the running minimum; when ``f`` climbs ``prominence_n`` above it, a new rise
  starts (RISING).

Jam: while rising, ``f`` passes ``|F_hat_max|`` with fewer than ``expected_peaks -
allowed_missing_peaks`` peaks counted: the force climbs without the fins engaging (the nut sits
on the base surface or is wedged in the rim). Flagged once (latched until reset). A good
insertion shows its peaks first and may then rise past ``|F_hat_max|`` to ``|F_max|`` (seated).
"""

from __future__ import annotations

from enum import StrEnum

from vfal.control.config import FinPeakConfig


class FinEvent(StrEnum):
    NONE = "none"
    PEAK = "peak"
    JAM = "jam"


class FinPeakDetector:
    """See the module docstring.

    Attributes:
        peak_count: Fin peaks counted since the last reset.
        peaks_n: Push force of each counted peak [N].
        jammed: The jam flag (latched).
    """

    def __init__(self, config: FinPeakConfig | None = None) -> None:
        self.config = config if config is not None else FinPeakConfig()
        self._required = max(0, self.config.expected_peaks - self.config.allowed_missing_peaks)
        self.reset()

    def reset(self) -> None:
        self.peak_count = 0
        self.peaks_n: list[float] = []
        self.jammed = False
        self._f: float | None = None
        self._rising = True
        self._max = 0.0
        self._min = 0.0

    @property
    def required_peaks(self) -> int:
        return self._required

    def update(self, push_force_n: float) -> FinEvent:
        """Feeds one sample of ``-Fz`` [N]; returns what happened on it."""
        c = self.config
        a = c.smoothing_alpha
        f = push_force_n if self._f is None else (1.0 - a) * self._f + a * push_force_n
        self._f = f
        if not self._rising:
            self._min = min(self._min, f)
            if f < self._min + c.prominence_n:
                return FinEvent.NONE
            self._rising, self._max = True, f
        self._max = max(self._max, f)
        if self._max >= c.min_peak_n and f <= self._max - c.prominence_n:
            self.peak_count += 1
            self.peaks_n.append(self._max)
            self._rising, self._min = False, f
            return FinEvent.PEAK
        if not self.jammed and f > -c.f_hat_max_n and self.peak_count < self._required:
            self.jammed = True
            return FinEvent.JAM
        return FinEvent.NONE

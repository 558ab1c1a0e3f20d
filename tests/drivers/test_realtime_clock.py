"""The hardware clock: monotonic, and sleep_until wakes at or just after the deadline."""

from __future__ import annotations

import numpy as np
import pytest

from vfal.drivers.realtime_clock import MonotonicClock
from vfal.interfaces import Clock


def test_is_a_clock_and_monotonic() -> None:
    clock = MonotonicClock()
    assert isinstance(clock, Clock)
    t = [clock.now_s() for _ in range(1000)]
    assert np.all(np.diff(t) >= 0)


def test_sleep_until_never_wakes_early_and_rarely_late() -> None:
    clock = MonotonicClock(spin_s=1e-3)
    t0 = clock.now_s()
    late = []
    for k in range(1, 51):
        deadline = t0 + k * 0.008
        clock.sleep_until(deadline)
        late.append(clock.now_s() - deadline)
    assert min(late) >= 0.0
    # Median under 0.5 ms: the spin makes typical lateness microseconds; the median (not the
    # max) because a shared CI machine can preempt any single wake-up.
    assert float(np.median(late)) < 5e-4


def test_past_deadline_returns_immediately_and_bad_spin_is_refused() -> None:
    clock = MonotonicClock()
    t = clock.now_s()
    clock.sleep_until(t - 1.0)
    assert clock.now_s() - t < 0.01  # 10 ms: one scheduler slice at worst
    with pytest.raises(ValueError, match="spin_s"):
        MonotonicClock(spin_s=1.0)

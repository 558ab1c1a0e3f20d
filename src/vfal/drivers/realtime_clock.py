"""The hardware runtime's clock: monotonic time, and a sleep that spins for the last stretch.

``time.sleep`` on Linux wakes up to ~0.1-1 ms late (more under load); a 125 Hz loop with an
8 ms budget wants its wake-ups tighter than that. :meth:`MonotonicClock.sleep_until` therefore
sleeps until ``spin_s`` before the deadline and then spins, yielding the GIL on every turn
(``time.sleep(0)``) so that driver threads keep running.

The spin costs the core it runs on: ``spin_s`` out of every period, at the session's
scheduling priority, taken from whatever else the host runs (on two cores: the vision
process). Measured on this 2-core host, 1500 wake-ups at 125 Hz under SCHED_FIFO 50: spin
1 ms: lateness p50/p99/max 0.013/0.035/0.066 ms at 12 % of a core; spin 0.2 ms (the
default): 0.021/0.067/0.30 ms at 2 %; no spin: 0.17/0.28/0.64 ms at 1 %. Under the default
scheduler the sleep alone is later (0.24/0.35/1.4 ms). Against an 8 ms period and a missed
deadline at 4 ms late, 0.2 ms keeps the wake-up within a tenth of a millisecond for a sixth
of the 1 ms spin's CPU.
"""

from __future__ import annotations

import time


class MonotonicClock:
    """Implements :class:`vfal.interfaces.Clock` on ``time.monotonic`` (seconds since start).

    Args:
        spin_s: How long before a deadline to stop sleeping and spin [s].
        origin_s: The ``time.monotonic()`` reading that is time 0 (default: now). The monotonic
            clock is system-wide, so a child process given the parent's ``origin_s`` reads the
            same times.
    """

    def __init__(self, spin_s: float = 2e-4, origin_s: float | None = None) -> None:
        if not 0.0 <= spin_s <= 0.1:
            raise ValueError(f"spin_s: {spin_s} is outside [0, 0.1] s")
        self._spin_s = spin_s
        self._t0 = time.monotonic() if origin_s is None else origin_s

    @property
    def origin_s(self) -> float:
        """The ``time.monotonic()`` reading that is time 0 [s]."""
        return self._t0

    def now_s(self) -> float:
        return time.monotonic() - self._t0

    def sleep_until(self, t_s: float) -> None:
        """Returns at or just after ``t_s`` (immediately if it has passed)."""
        remaining = t_s - self.now_s()
        if remaining > self._spin_s:
            time.sleep(remaining - self._spin_s)
        while self.now_s() < t_s:
            time.sleep(0)

"""The tracker's guarantees: no limit is exceeded on the finite differences of its output,
from any reachable state, and it settles on a fixed target."""

from __future__ import annotations

import numpy as np
import pytest

from vfal.safety.jerk_limiter import AxisLimits, TrackerState, brake_step, track_step

DT = 0.008
LIM = AxisLimits(np.deg2rad([120.0, 180.0]), np.deg2rad([265.0, 399.0]), np.deg2rad([1240, 1860]))


def diffs(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    v = np.diff(q, axis=0) / DT
    a = np.diff(v, axis=0) / DT
    return v, a, np.diff(a, axis=0) / DT


@pytest.mark.parametrize("seed", range(8))
def test_random_targets_never_break_a_limit(seed: int) -> None:
    rng = np.random.default_rng(seed)
    s = TrackerState.at_rest([0.0, 0.0])
    qs = [s.position]
    target = rng.uniform(-2, 2, 2)
    for k in range(1500):
        if k % rng.integers(5, 80) == 0:  # jumps at random moments, random feed-forward
            target = rng.uniform(-2, 2, 2)
        ff = rng.uniform(-3, 3, 2)
        s = track_step(s, target, ff, LIM, DT, tau_position_s=8 * DT, tau_velocity_s=2 * DT)
        qs.append(s.position)
    v, a, j = diffs(np.array(qs))
    # 1e-9 relative: float rounding of the differences; the bound itself is exact.
    assert np.all(np.abs(v) <= LIM.velocity * (1 + 1e-9))
    assert np.all(np.abs(a) <= LIM.acceleration * (1 + 1e-9))
    assert np.all(np.abs(j) <= LIM.jerk * (1 + 1e-9))


def test_step_settles_with_small_overshoot() -> None:
    s = TrackerState.at_rest([0.0, 0.0])
    qs = []
    for _ in range(500):
        s = track_step(
            s, [1.0, -0.5], [0, 0], LIM, DT, tau_position_s=8 * DT, tau_velocity_s=2 * DT
        )
        qs.append(s.position)
    q = np.array(qs)
    np.testing.assert_allclose(q[-1], [1.0, -0.5], atol=1e-6)  # settled after 4 s
    assert q[:, 0].max() < 1.0 + 0.03  # 3 % overshoot: the jerk ramp's lag, measured 2.1 %


def test_brake_from_full_speed_stops_within_limits() -> None:
    s = TrackerState(np.zeros(2), LIM.velocity * 0.99, np.zeros(2))
    qs = [s.position - s.velocity * DT, s.position]
    for _ in range(250):
        s = brake_step(s, LIM, DT, tau_velocity_s=2 * DT)
        qs.append(s.position)
    _, a, j = diffs(np.array(qs))
    assert np.all(np.abs(a) <= LIM.acceleration * (1 + 1e-9))
    assert np.all(np.abs(j) <= LIM.jerk * (1 + 1e-9))
    assert np.all(np.abs(s.velocity) < 1e-6)  # at rest [rad/s]

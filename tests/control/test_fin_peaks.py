"""The online fin-peak detector on noisy synthetic insertion force profiles."""

from __future__ import annotations

import numpy as np
import pytest

from vfal.control.config import FinPeakConfig
from vfal.control.fin_peaks import FinEvent, FinPeakDetector

RATE_HZ = 125.0
NOISE_N = 0.3  # std of the 125 Hz averaged sensor in the sim; prominence 2 N is ~7 sigma


def fin_profile(
    peaks_n: list[float], then_rise_to_n: float, rng: np.random.Generator
) -> np.ndarray:
    """Push force -Fz [N]: each fin a 0.3 s ramp to its peak and a 24 ms snap back to ~1 N,
    then a monotone rise (seating, or a jam when the fins never engaged)."""
    parts = []
    for peak in peaks_n:
        parts.append(np.linspace(1.0, peak, int(0.3 * RATE_HZ)))
        parts.append(np.linspace(peak, 1.0, 3))
    parts.append(np.linspace(1.0, then_rise_to_n, int(0.6 * RATE_HZ)))
    f = np.concatenate(parts)
    return f + rng.normal(scale=NOISE_N, size=f.size)


def _feed(det: FinPeakDetector, f: np.ndarray) -> list[FinEvent]:
    return [det.update(float(x)) for x in f]


@pytest.mark.parametrize("seed", range(5))
def test_counts_eight_peaks_of_cylinder_nut(seed: int) -> None:
    rng = np.random.default_rng(seed)
    heights = list(rng.uniform(5.0, 20.0, size=8))  # sim fin peaks: 5-20 N
    det = FinPeakDetector(FinPeakConfig(expected_peaks=8, f_hat_max_n=-25.0))
    events = _feed(det, fin_profile(heights, 31.0, rng))
    assert det.peak_count == 8
    assert FinEvent.JAM not in events  # all fins engaged: rising to F_max is seating, not a jam
    # Each counted peak is the smoothed maximum of its fin: within noise + EMA lag of the truth.
    np.testing.assert_allclose(det.peaks_n, heights, atol=1.5)


def test_cross_fin_nut_with_fewer_smaller_peaks() -> None:
    rng = np.random.default_rng(11)
    det = FinPeakDetector(FinPeakConfig(expected_peaks=4, allowed_missing_peaks=1))
    events = _feed(det, fin_profile([5.0, 6.0, 5.5, 7.0], 31.0, rng))
    assert det.peak_count == 4 and FinEvent.JAM not in events


@pytest.mark.parametrize("seed", range(3))
def test_noise_alone_gives_no_peaks(seed: int) -> None:
    rng = np.random.default_rng(seed)
    det = FinPeakDetector()
    _feed(det, 1.0 + rng.normal(scale=NOISE_N, size=int(5 * RATE_HZ)))
    assert det.peak_count == 0 and not det.jammed


def test_monotone_rise_past_f_hat_max_is_a_jam() -> None:
    rng = np.random.default_rng(5)
    det = FinPeakDetector(FinPeakConfig(f_hat_max_n=-25.0))
    f = fin_profile([], 31.0, rng)
    events = _feed(det, f)
    assert events.count(FinEvent.JAM) == 1  # latched: flagged once
    k = events.index(FinEvent.JAM)
    # Flagged where the smoothed force first passes 25 N: the raw signal is there within the
    # noise (0.3 N, 4 sigma) plus the EMA lag (about one 0.4 N ramp step).
    assert 23.0 < f[k] < 27.0
    assert det.peak_count == 0


def test_partial_engagement_then_rise_is_a_jam() -> None:
    rng = np.random.default_rng(6)
    det = FinPeakDetector(FinPeakConfig(expected_peaks=8, allowed_missing_peaks=1))
    events = _feed(det, fin_profile([8.0, 12.0], 31.0, rng))
    assert det.peak_count == 2 and FinEvent.JAM in events
    det.reset()
    assert det.peak_count == 0 and not det.jammed

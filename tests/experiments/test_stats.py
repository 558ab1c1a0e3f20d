"""The paper's metrics: Wilson intervals against closed-form values, aggregation over the
successful trials only."""

import math

import pytest

from vfal.experiments.stats import cell_stats, spread, wilson_interval

# Reference values: the Wilson score interval, z = 1.959964, evaluated by hand from
# (p + z^2/2n) / (1 + z^2/n) +- z / (1 + z^2/n) * sqrt(p(1-p)/n + z^2/4n^2) and quoted to
# 4 decimals, so 1e-4 is the rounding of the reference, not slack in the code.
WILSON = [
    (8, 10, 0.4902, 0.9433),
    (0, 10, 0.0, 0.2775),
    (10, 10, 0.7225, 1.0),
    (5, 10, 0.2366, 0.7634),
    (1, 1, 0.2065, 1.0),
]


@pytest.mark.parametrize(("k", "n", "low", "high"), WILSON)
def test_wilson_interval_matches_closed_form(k: int, n: int, low: float, high: float) -> None:
    ci = wilson_interval(k, n)
    assert ci is not None
    assert ci.low == pytest.approx(low, abs=1e-4)
    assert ci.high == pytest.approx(high, abs=1e-4)


def test_wilson_interval_is_symmetric_under_k_to_n_minus_k() -> None:
    for n in (3, 10, 57):
        for k in range(n + 1):
            a, b = wilson_interval(k, n), wilson_interval(n - k, n)
            assert a is not None and b is not None
            # Exact up to float rounding of the same expression evaluated at p and 1 - p.
            assert a.low == pytest.approx(1 - b.high, abs=1e-12)


def test_wilson_interval_contains_the_observed_rate() -> None:
    # The Wilson interval contains p_hat; the computed ends must too, exactly (a few ulps past
    # it at k = 0 or k = n made the report's error bars negative at n = 100).
    for n in range(1, 301):
        for k in range(n + 1):
            ci = wilson_interval(k, n)
            assert ci is not None
            assert 0.0 <= ci.low <= k / n <= ci.high <= 1.0


def test_wilson_interval_edge_cases() -> None:
    assert wilson_interval(0, 0) is None
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(3, 2)


def test_spread_is_mean_and_sample_std() -> None:
    s = spread([1.0, 2.0, 3.0])
    assert s.mean == 2.0 and s.std == 1.0  # ddof = 1: sum of squares 2 over n - 1 = 2
    assert s.ci is not None
    half = 1.959963984540054 / math.sqrt(3)
    assert s.ci.low == pytest.approx(2.0 - half, rel=1e-12)
    one = spread([4.0])
    assert one.mean == 4.0 and one.std is None and one.ci is None  # the paper's N/A


def _row(seed: int, approached: bool, success: bool, f: float, t: float, crashed: bool = False):
    return {
        "seed": seed,
        "approached": approached,
        "success": success,
        "force_mse": f,
        "torque_mse": t,
        "wrench_mse": f + t,
        "failure_reason": None if success else ("crash: X" if crashed else "ejected"),
        "crashed": crashed,
    }


def test_cell_stats_mse_over_successful_trials_only() -> None:
    rows = [
        _row(0, True, True, 2.0, 0.5),
        _row(1, True, True, 4.0, 1.5),
        _row(2, True, False, 1000.0, 1000.0),  # failed: must not enter the MSE
        _row(3, False, False, 0.0, 0.0),  # approach failure: not in the success rate
        _row(4, False, False, 0.0, 0.0, crashed=True),  # crash: in no rate
    ]
    s = cell_stats(rows)
    assert (s.trials, s.crashed) == (5, 1)
    assert (s.approach.k, s.approach.n) == (3, 4)
    assert (s.success.k, s.success.n) == (2, 3)
    assert (s.overall.k, s.overall.n) == (2, 4)
    assert s.force.mean == 3.0 and s.torque.mean == 1.0 and s.wrench.mean == 4.0
    assert s.force.n == s.wrench.n == 2
    # force + torque = wrench trial by trial, so the means add up exactly (up to rounding).
    assert s.force.mean + s.torque.mean == pytest.approx(s.wrench.mean, rel=1e-12)
    assert s.failures == {"crash": 1, "ejected": 2}

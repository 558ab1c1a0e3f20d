"""The oracle bound of benchmarks/target_prediction_bound.py against the closed form for an
Ornstein-Uhlenbeck velocity (the hand-pushed bases' drive, vfal.sim.base_motion)."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

_SPEC = importlib.util.spec_from_file_location(
    "target_prediction_bound",
    Path(__file__).parents[2] / "benchmarks" / "target_prediction_bound.py",
)
assert _SPEC is not None and _SPEC.loader is not None
bound = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(bound)


def _ou(rng: np.random.Generator, n: int, rho: float, sigma: float) -> np.ndarray:
    """Exact discretisation of an OU process sampled every period: v' = rho v + noise."""
    v = np.empty((n, 2))
    v[0] = rng.normal(0.0, sigma, 2)
    w = rng.normal(0.0, sigma * math.sqrt(1.0 - rho * rho), (n, 2))
    for i in range(1, n):
        v[i] = rho * v[i - 1] + w[i]
    return v


def test_ou_velocity_errors_match_the_closed_form() -> None:
    # An OU velocity is Markov: its best predictor h periods ahead is rho^h v(t), error
    # sigma sqrt(1 - rho^2h); the constant-velocity predictor's is sigma sqrt(2 (1 - rho^h)).
    rng = np.random.default_rng(0)
    rho1, sigma, h = math.exp(-0.008 / 0.5), 0.04, 10  # 2d_human_agile: tau 0.5 s, 40 mm/s
    series = [_ou(rng, 2500, rho1, sigma) for _ in range(8)]
    v_rms, cv, best = bound.prediction_errors(series, h, 25)
    rho = rho1**h
    # 40 000 test samples, correlated over ~60 periods: ~700 independent ones per axis, a
    # standard error of an RMS of ~1/sqrt(2 * 1400) = 2 %; 6 % is three of them.
    assert v_rms == pytest.approx(sigma, rel=0.06)
    assert cv == pytest.approx(sigma * math.sqrt(2.0 * (1.0 - rho)), rel=0.06)
    assert best == pytest.approx(sigma * math.sqrt(1.0 - rho * rho), rel=0.06)
    # The ratio itself is measured far more tightly: both errors share the samples.
    assert best / cv == pytest.approx(math.sqrt((1.0 + rho) / 2.0), rel=0.02)
    assert best < cv

"""How much a better target motion model could buy: an oracle bound on predicting the hole's
velocity over the vision latency.

    python benchmarks/target_prediction_bound.py --scenario 2d_human_agile --seeds 8

The simulated cell runs the scenario's base with the robot holding still and records the hole's
true lateral velocity every control period (8 ms). Two predictors of the velocity ``horizon``
ahead (default 80 ms, the pose pipeline's latency) are compared on it:

* constant velocity: ``v(t + h) = v(t)``, the model of the paper's target filter;
* the best linear predictor on the exact past velocity (``--past-s`` of samples, default 0.2 s),
  fitted by least squares on the first half of the samples and tested on the second half.

For a Gaussian process the best linear predictor is the best predictor of all, and it is given
the noise-free past here, which no filter has: its error is a lower bound for any target model
(constant acceleration, Singer, an interacting multiple model), and the ratio to the
constant-velocity error is the most such a model could gain. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from vfal.scenario import load_scenario
from vfal.sim.cell import SimCell


def hole_velocities(scenario: str, seed: int, duration_s: float) -> np.ndarray:
    """(n, 2) true lateral velocity of the base [m/s], one row per control period."""
    cell = SimCell(load_scenario(scenario), seed=seed)
    cell.reset(seed)
    period = cell.robot.control_period_s
    rows = []
    for k in range(1, round(duration_s / period) + 1):
        cell.sleep_until(k * period)
        rows.append(cell.base_velocity()[:2].copy())
    return np.array(rows)


def prediction_errors(series: list[np.ndarray], h: int, lags: int) -> tuple[float, float, float]:
    """RMS of the velocity, of the constant-velocity predictor's error ``h`` samples ahead and
    of the best linear predictor's on the last ``lags`` samples (fitted on the first half of
    the samples, evaluated on the second), over the columns (axes) of each series (n, axes)."""
    past, future, now = [], [], []
    for v in series:
        for i in range(lags - 1, len(v) - h):
            for axis in range(v.shape[1]):
                past.append(v[i - lags + 1 : i + 1, axis][::-1])
                future.append(v[i + h, axis])
                now.append(v[i, axis])
    X, y, c = np.array(past), np.array(future), np.array(now)
    half = len(y) // 2
    coef, *_ = np.linalg.lstsq(X[:half], y[:half], rcond=None)

    def rms(e: np.ndarray) -> float:
        return float(np.sqrt(np.mean(e**2)))

    return rms(y[half:]), rms(y[half:] - c[half:]), rms(y[half:] - X[half:] @ coef)


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--scenario", default="2d_human_agile")
    ap.add_argument("--seeds", type=int, default=8, help="seeds 1000.. (tuning seeds)")
    ap.add_argument("--duration-s", type=float, default=20.0)
    ap.add_argument("--horizon-s", type=float, default=0.08)
    ap.add_argument("--past-s", type=float, default=0.2)
    args = ap.parse_args()
    period = load_scenario(args.scenario).controller.control_period_s
    h, lags = round(args.horizon_s / period), round(args.past_s / period)
    series = [
        hole_velocities(args.scenario, seed, args.duration_s)
        for seed in range(1000, 1000 + args.seeds)
    ]
    v_rms, cv, best = prediction_errors(series, h, lags)
    print(
        json.dumps(
            {
                "scenario": args.scenario,
                "horizon_s": h * period,
                "velocity_rms_mm_s": v_rms * 1e3,
                "constant_velocity_error_mm_s": cv * 1e3,
                "best_linear_error_mm_s": best * 1e3,
                "ratio": best / cv,
            }
        )
    )


if __name__ == "__main__":
    main()

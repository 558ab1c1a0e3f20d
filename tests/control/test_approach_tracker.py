"""The cross-coupled PD tracker: the paper's equations, its lag reduction, its rate limits."""

from __future__ import annotations

import numpy as np
import pytest

from vfal.control.approach_tracker import ApproachTracker, PoseTarget
from vfal.control.config import TrackerConfig

DT = 0.008
I3 = np.eye(3)


def _target(p: np.ndarray, v: np.ndarray) -> PoseTarget:
    return PoseTarget(p, I3, np.concatenate([v, np.zeros(3)]))


def test_equations_without_rate_limit() -> None:
    cfg = TrackerConfig(k_vp_s=0.02, k_pp=0.3, k_pv_per_s=2.0, max_speed_m_s=2.0)
    tr = ApproachTracker(cfg)
    p_i, v_i, p_prev = (
        np.array([0.1, 0.2, 0.3]),
        np.array([0.05, 0.0, -0.01]),
        np.array([0.099, 0.2, 0.3]),
    )
    out = tr.command(_target(p_i, v_i), p_prev, I3, PoseTarget(p_prev, I3, np.zeros(6)), DT)
    # The paper's two equations, evaluated by hand; exact arithmetic to roundoff.
    np.testing.assert_allclose(out.position_m, p_i + 0.02 * v_i + 0.3 * (p_i - p_prev), atol=1e-15)
    np.testing.assert_allclose(out.twist[:3], v_i + 2.0 * (p_i - p_prev), atol=1e-15)


def _steady_lag(cfg: TrackerConfig, beta: float, v: np.ndarray) -> float:
    """Lag behind a constant-velocity target of a robot whose position loop closes a fraction
    beta of the command error per cycle (a slow stock controller)."""
    tr = ApproachTracker(cfg)
    p_robot = np.zeros(3)
    cmd = PoseTarget(p_robot, I3, np.zeros(6))
    for k in range(1500):
        p_t = v * (k + 1) * DT  # predicted target at execution time
        cmd = tr.command(_target(p_t, v), p_robot, I3, cmd, DT)
        p_robot = p_robot + beta * (cmd.position_m - p_robot)
    return float(np.linalg.norm(v * 1500 * DT - p_robot))


def test_cross_coupling_reduces_the_lag_as_predicted() -> None:
    v, beta = np.array([0.05, 0.0, 0.0]), 0.3
    plain = _steady_lag(TrackerConfig(k_vp_s=0.0, k_pp=0.0, k_pv_per_s=0.0), beta, v)
    cfg = TrackerConfig(k_vp_s=0.016, k_pp=0.2)
    coupled = _steady_lag(cfg, beta, v)
    vdt = 0.05 * DT
    # Steady state of the loop above, with e the lag after the robot's update and the target
    # one cycle ahead of it (e_p = v dt + e): beta (cmd - robot) = v dt with
    # cmd - robot = (v dt + e)(1 + K_pp) + K_vp v, so v dt + e = (v dt / beta - K_vp v) /
    # (1 + K_pp); without gains e = v dt (1 - beta) / beta. Converged after 1500 cycles (time
    # constant ~3 cycles): roundoff-level agreement.
    assert plain == pytest.approx(vdt * (1 - beta) / beta, rel=1e-6)
    assert coupled == pytest.approx((vdt / beta - 0.016 * 0.05) / 1.2 - vdt, rel=1e-6)
    assert coupled < 0.4 * plain


def test_rate_limits_bound_step_and_terminal_speed() -> None:
    cfg = TrackerConfig(max_speed_m_s=0.25, max_ang_speed_rad_s=0.5)
    tr = ApproachTracker(cfg)
    far = _target(np.array([0.5, 0.0, 0.0]), np.zeros(3))
    out = tr.command(far, np.zeros(3), I3, PoseTarget(np.zeros(3), I3, np.zeros(6)), DT)
    assert np.linalg.norm(out.position_m) == pytest.approx(0.25 * DT, rel=1e-12)
    assert np.linalg.norm(out.twist[:3]) == pytest.approx(0.25, rel=1e-12)
    assert out.position_m[0] > 0.0  # toward the target

"""The latency-compensated target filter against closed forms and synthetic moving targets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from vfal.control import ObservationOutcome, TargetFilter, TargetObservation
from vfal.control.config import TargetFilterConfig
from vfal.spatial import Pose
from vfal.spatial.so3 import exp3, exp_so3, mat_mul

DT = 0.008
VISION_PERIOD = 0.05
JUMP = np.array([0.05, 0.0, 0.0])  # 5 cm
R0 = exp_so3(np.array([math.pi, 0.0, 0.0]))  # hole +z points down (world -z)


def _obs(t_cap: float, latency: float, p: np.ndarray, R: np.ndarray = R0) -> TargetObservation:
    return TargetObservation(t_cap, t_cap + latency, Pose(p, R))


def _run_constant_velocity(
    seed: int, compensate: bool, v: np.ndarray, latency: float, noise_m: float
) -> np.ndarray:
    """Mean prediction error at execution time over 1.5..3 s of a CV target, (3,) [m]."""
    rng = np.random.default_rng(seed)
    cfg = TargetFilterConfig(position_noise_std_m=noise_m, compensate_latency=compensate)
    f = TargetFilter(cfg)
    p0 = np.array([0.5, 0.1, 0.0])
    captures = np.arange(0.0, 3.0, VISION_PERIOD)
    queue = [_obs(t, latency, p0 + v * t + rng.normal(scale=noise_m, size=3)) for t in captures]
    errors = []
    for k in range(int(3.0 / DT)):
        now = k * DT
        while queue and queue[0].available_time_s <= now:
            f.add(queue.pop(0), now)
        if now >= 1.5:
            t_exec = now + DT
            errors.append(f.predict(t_exec).position_m - (p0 + v * t_exec))
    return np.mean(errors, axis=0)


def test_prediction_at_execution_time_is_unbiased_and_uncompensated_lags_by_vL() -> None:
    v, latency, noise = np.array([0.05, -0.03, 0.0]), 0.08, 1.5e-3
    vL = v * latency  # 4 mm and 2.4 mm: the lag the compensation must remove
    comp = np.array([_run_constant_velocity(s, True, v, latency, noise) for s in range(12)])
    naive = np.array([_run_constant_velocity(s, False, v, latency, noise) for s in range(12)])
    mean_c, se_c = comp.mean(axis=0), comp.std(axis=0, ddof=1) / math.sqrt(len(comp))
    # Unbiased: the mean over 12 independent runs is within 4 standard errors of zero, and in
    # any case below 5 % of v L (a residual lag of one 8 ms cycle would be 10 % of v L).
    assert np.all(np.abs(mean_c) <= 4.0 * se_c + 1e-6)
    assert np.all(np.abs(mean_c[:2]) < 0.05 * np.abs(vL[:2]))
    # Folding at arrival time lags by exactly the latency once the velocity has converged: the
    # mean error is -v L to within 10 % (noise averages out over 12 x 190 samples).
    np.testing.assert_allclose(naive.mean(axis=0)[:2], -vL[:2], rtol=0.1)


def test_steady_state_covariance_matches_discrete_riccati() -> None:
    cfg = TargetFilterConfig()
    f = TargetFilter(cfg)
    p = np.array([0.3, 0.0, 0.0])
    for k in range(400):
        f.add(_obs(k * VISION_PERIOD, 0.0, p), k * VISION_PERIOD)
    T, q, r = VISION_PERIOD, cfg.accel_psd_m2_s3, cfg.position_noise_std_m**2
    F = np.array([[1.0, T], [0.0, 1.0]])
    Qd = q * np.array([[T**3 / 3, T**2 / 2], [T**2 / 2, T]])
    H = np.array([[1.0, 0.0]])
    P_prior = solve_discrete_are(F.T, H.T, Qd, np.array([[r]]))
    # The filter's prediction variance one period after an update is the DARE prior.
    t_next = 399 * VISION_PERIOD + T
    var = f.position_variance(t_next)[0]
    # Both converge geometrically (400 updates >> the ~10-update time constant): agreement to
    # 1e-9 relative is roundoff; a wrong Qd term would differ by > 1 %.
    assert var == pytest.approx(P_prior[0, 0], rel=1e-9)


def test_out_of_order_arrivals_equal_in_order_folding() -> None:
    rng = np.random.default_rng(7)
    obs = [
        _obs(t, 0.07, np.array([0.2 + 0.04 * t, 0.0, 0.01]) + rng.normal(scale=1e-3, size=3))
        for t in np.arange(0.0, 0.8, VISION_PERIOD)
    ]
    in_order, shuffled = TargetFilter(), TargetFilter()
    for o in obs:
        in_order.add(o, o.available_time_s)
    order = [0, 1, 3, 2, 4, 6, 7, 5, 8, 9, 11, 10, 12, 13, 15, 14]
    outcomes = [
        shuffled.add(obs[i], obs[max(order[: j + 1])].available_time_s) for j, i in enumerate(order)
    ]
    assert outcomes.count(ObservationOutcome.ACCEPTED_OUT_OF_ORDER) == 4
    a, b = in_order.predict(1.0), shuffled.predict(1.0)
    # Re-folding from the stored snapshot is the same arithmetic in the same order: exact
    # up to roundoff.
    np.testing.assert_allclose(a.position_m, b.position_m, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(a.velocity_m_s, b.velocity_m_s, rtol=0.0, atol=1e-10)


def test_stale_and_too_old_estimates_are_dropped() -> None:
    cfg = TargetFilterConfig(stale_age_s=0.3, history_window_s=0.5)
    f = TargetFilter(cfg)
    p = np.array([0.1, 0.2, 0.0])
    for t in np.arange(0.0, 1.0, VISION_PERIOD):
        f.add(_obs(t, 0.05, p), t + 0.05)
    before = f.predict(1.2)
    # Arrives 0.4 s after capture: stale on arrival, whatever its content.
    assert f.add(_obs(0.8, 0.4, p + 0.1), 1.2) is ObservationOutcome.STALE
    # Fresh on arrival but older than every stored record: cannot be re-folded exactly.
    g = TargetFilter(TargetFilterConfig(stale_age_s=10.0, history_window_s=0.2))
    for t in np.arange(0.0, 1.0, VISION_PERIOD):
        g.add(_obs(t, 0.05, p), t + 0.05)
    assert g.add(_obs(0.3, 0.0, p + 0.001), 1.0) is ObservationOutcome.STALE
    after = f.predict(1.2)
    np.testing.assert_array_equal(before.position_m, after.position_m)
    assert f.health(1.2).n_stale == 1


def test_outlier_is_gated_then_a_real_jump_reinitialises() -> None:
    cfg = TargetFilterConfig(max_consecutive_rejections=3)
    f = TargetFilter(cfg)
    p = np.array([0.1, 0.2, 0.0])
    t = 0.0
    for _ in range(20):
        f.add(_obs(t, 0.0, p), t)
        t += VISION_PERIOD
    # 5 cm off with 1.5 mm noise: a 30-sigma innovation, far outside the 99.9 % gate.
    assert f.add(_obs(t, 0.0, p + JUMP), t) is ObservationOutcome.REJECTED_OUTLIER
    np.testing.assert_allclose(f.predict(t).position_m, p, atol=1e-6)
    outcomes = [f.add(_obs(t + k * VISION_PERIOD, 0.0, p + JUMP), t) for k in (1, 2)]
    assert outcomes == [ObservationOutcome.REJECTED_OUTLIER, ObservationOutcome.INITIALISED]
    np.testing.assert_allclose(f.predict(t + 0.1).position_m, p + JUMP, atol=1e-9)


def test_lost_flag_and_timeout() -> None:
    cfg = TargetFilterConfig(lost_timeout_s=0.3)
    f = TargetFilter(cfg)
    p = np.array([0.1, 0.2, 0.0])
    assert f.health(0.0).lost  # nothing seen yet
    f.add(_obs(0.0, 0.05, p), 0.05)
    assert not f.health(0.06).lost
    lost = TargetObservation(0.05, 0.1, Pose.identity(), lost=True)
    assert f.add(lost, 0.1) is ObservationOutcome.LOST
    assert f.health(0.1).lost
    # A lost flag captured before the newest accepted estimate is out of date.
    f.add(_obs(0.1, 0.05, p), 0.15)
    assert not f.health(0.16).lost
    assert f.add(TargetObservation(0.08, 0.16, Pose.identity(), lost=True), 0.16) is (
        ObservationOutcome.LOST
    )
    assert not f.health(0.17).lost
    # No estimate for longer than the timeout.
    assert f.health(0.1 + 0.31).lost


def test_nonfinite_estimate_is_invalid_and_ignored() -> None:
    f = TargetFilter()
    p = np.array([0.1, 0.2, 0.0])
    f.add(_obs(0.0, 0.0, p), 0.0)
    bad = _obs(0.05, 0.0, np.array([np.nan, 0.0, 0.0]))
    assert f.add(bad, 0.05) is ObservationOutcome.INVALID
    assert np.all(np.isfinite(f.predict(0.1).position_m))
    assert f.add(_obs(0.1, -0.01, p), 0.1) is ObservationOutcome.INVALID  # arrives before capture


def test_rotation_and_angular_velocity_are_tracked() -> None:
    f = TargetFilter()
    w = np.array([0.0, 0.0, 0.2])  # rad/s yaw of the hole about its own z
    for t in np.arange(0.0, 2.0, VISION_PERIOD):
        f.add(_obs(t, 0.06, np.zeros(3), R0 @ exp_so3(w * t)), t + 0.06)
    pred = f.predict(2.06)
    # Noiseless constant-rate rotation: converged rate and pose, limited by the filter's
    # own lag from the white-acceleration prior (well under 1e-3 rad at 2 s).
    np.testing.assert_allclose(pred.angular_velocity_rad_s, R0 @ w, atol=1e-3)
    np.testing.assert_allclose(pred.rotation, R0 @ exp_so3(w * 2.06), atol=1e-3)


def test_predict_floats_is_predict() -> None:
    f = TargetFilter()
    w = np.array([0.01, -0.02, 0.1])
    for t in np.arange(0.0, 1.0, VISION_PERIOD):
        f.add(_obs(t, 0.06, np.array([0.3 + 0.02 * t, 0.0, 0.1]), R0 @ exp_so3(w * t)), t + 0.06)
    a = f.predict(1.1)
    position, rotvec, twist = f.predict_floats(1.1)
    # The array form is built from the float form: bit-identical.
    assert np.array_equal(a.position_m, position)
    R = mat_mul(f.reference_rotation, exp3(*rotvec))
    assert np.array_equal(a.rotation, np.array(R).reshape(3, 3))
    assert np.array_equal(a.twist, twist) and not a.twist.flags.writeable
    lost, age = f.tracking(1.1)
    h = f.health(1.1)
    assert (lost, age) == (h.lost, h.age_s)


def test_smoothed_reference_follows_constant_velocity_exactly() -> None:
    """On a noiseless constant-velocity target the prediction moves exactly with the predicted
    rate, so the smoothed reference (fed forward with that rate) equals it: no lag."""
    f = TargetFilter()
    v = np.array([0.03, -0.02, 0.0])
    p0 = np.array([0.4, 0.1, 0.05])
    captures = [k * VISION_PERIOD for k in range(40)]
    k_obs = 0
    for k in range(int(2.0 / DT)):
        now = k * DT
        while k_obs < len(captures) and captures[k_obs] + 0.08 <= now:
            t = captures[k_obs]
            f.add(_obs(t, 0.08, p0 + v * t), now)
            k_obs += 1
        if now >= 1.5:
            # The filter has converged to the noiseless velocity (to ~1e-6 m/s by 1.5 s), so
            # each fold moves the prediction by < 1e-6 m; the reference then sits within that.
            ps, _, _ = f.predict_smoothed(now + DT)
            np.testing.assert_allclose(ps, p0 + v * (now + DT), atol=2e-6)


def test_smoothed_reference_is_the_first_order_recursion_and_spreads_steps() -> None:
    """A noisy constant-velocity target seen with latency: per control cycle the reference is
    r_k = r_(k-1) + v dt + (1 - exp(-dt / tau)) (x_k - r_(k-1) - v dt) on the position (x the
    prediction, v its rate), re-derived here in NumPy; and it moves far less per cycle than
    the prediction, which steps at every folded-in estimate."""
    tau = 0.05
    f = TargetFilter(TargetFilterConfig(reference_smoothing_s=tau))
    rng = np.random.default_rng(3)
    v_true, p0 = np.array([0.03, -0.02, 0.0]), np.array([0.4, 0.1, 0.05])
    captures = [k * VISION_PERIOD for k in range(60)]
    noisy = [p0 + v_true * t + rng.normal(scale=0.7e-3, size=3) for t in captures]
    k_obs, r, t_prev, x_prev = 0, None, None, None
    jumps_x, jumps_r = [], []
    for k in range(int(3.0 / DT)):
        now = k * DT
        while k_obs < len(captures) and captures[k_obs] + 0.08 <= now:
            f.add(_obs(captures[k_obs], 0.08, noisy[k_obs]), now)
            k_obs += 1
        if not f.initialised:
            continue
        t = now + DT
        x_t, _, twist = f.predict_floats(t)
        x, v = np.array(x_t), np.array(twist[:3])
        got = np.array(f.predict_smoothed(t)[0])
        if r is None:
            r = x  # starts at the prediction
        else:
            assert t_prev is not None and x_prev is not None
            dt = t - t_prev
            ahead = r + v * dt
            r_new = ahead + (1.0 - math.exp(-dt / tau)) * (x - ahead)
            jumps_x.append(np.linalg.norm(x - x_prev - v * dt))
            jumps_r.append(np.linalg.norm(r_new - r - v * dt))
            r = r_new
        # Same recursion in floats and in NumPy: equal to roundoff over 370 steps.
        np.testing.assert_allclose(got, r, atol=1e-12)
        t_prev, x_prev = t, x
    # The prediction steps at 1 cycle in 6.25; the reference spreads each step over ~6 cycles
    # (tau / dt): its largest per-cycle move is well under half the prediction's.
    assert max(jumps_r) < 0.5 * max(jumps_x)


def test_smoothed_reference_off_is_the_prediction() -> None:
    f = TargetFilter(TargetFilterConfig(reference_smoothing_s=0.0))
    for t in np.arange(0.0, 0.5, VISION_PERIOD):
        f.add(_obs(t, 0.06, np.array([0.3 + 0.02 * t, 0.0, 0.1])), t + 0.06)
    assert f.predict_smoothed(0.6) == f.predict_floats(0.6)


def test_smoothed_reference_restarts_when_the_filter_reinitialises() -> None:
    f = TargetFilter(TargetFilterConfig(max_consecutive_rejections=1))
    p = np.array([0.1, 0.2, 0.0])
    for k in range(10):
        f.add(_obs(k * VISION_PERIOD, 0.0, p), k * VISION_PERIOD)
        f.predict_smoothed(k * VISION_PERIOD)
    t = 10 * VISION_PERIOD
    # 5 cm away: gated once, then the filter re-initialises there; the reference must not
    # glide over 5 cm with tau, it starts again at the new prediction.
    assert f.add(_obs(t, 0.0, p + JUMP), t) is ObservationOutcome.INITIALISED
    np.testing.assert_allclose(f.predict_smoothed(t + DT)[0], p + JUMP, atol=1e-12)

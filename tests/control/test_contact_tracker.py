"""The contact tracker (vfal.control.contact_tracker): a constant-velocity Kalman filter per
lateral axis, checked against the matrix Kalman filter and the steady-state Riccati solution,
and on the motions it is meant to follow."""

import math

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from vfal.control.contact_tracker import ContactTracker

DT = 0.008  # the control period [s]
Q, R_STD, V0_STD = 1000.0, 1.0, 30.0  # the shipped defaults (ContactTrackingConfig)


def _model(dt: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Qd = q * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
    return F, Qd


def test_each_update_equals_the_matrix_kalman_filter() -> None:
    # Independent re-derivation: x = F x, P = F P F' + Qd, K = P H' / (H P H' + r), per axis,
    # on irregular periods (a late cycle) and noisy measurements of a turning motion.
    rng = np.random.default_rng(3)
    tr = ContactTracker(Q, R_STD, V0_STD)
    tr.start(0.0, 1.0, -2.0, 5.0, 0.0)
    x = np.array([[1.0, -2.0], [5.0, 0.0]])  # rows: position, velocity; columns: axes
    P = np.diag([R_STD**2, V0_STD**2])
    H = np.array([[1.0, 0.0]])
    t = 0.0
    for k in range(300):
        dt = DT * (3.0 if k % 50 == 7 else 1.0)
        t += dt
        z = np.array([30.0 * math.sin(t), 20.0 * math.cos(2 * t)]) + rng.normal(0, R_STD, 2)
        F, Qd = _model(dt, Q)
        x, P = F @ x, F @ P @ F.T + Qd
        K = P @ H.T / (H @ P @ H.T + R_STD**2)
        x = x + K @ (z[None, :] - H @ x)
        P = (np.eye(2) - K @ H) @ P
        v = tr.update(t, *z.tolist())
        # Both are the same dozen operations in another order: agreement to a few ulps of
        # the largest term (velocities up to ~60 mm/s, gains ~1), 1e-9 mm/s with headroom.
        np.testing.assert_allclose(v, x[1], rtol=0.0, atol=1e-9)
        np.testing.assert_allclose(tr.position_mm, x[0], rtol=0.0, atol=1e-9)


def test_covariance_settles_on_the_riccati_solution() -> None:
    tr = ContactTracker(Q, R_STD, V0_STD)
    tr.start(0.0, 0.0, 0.0, 0.0, 0.0)
    for k in range(1, 3000):  # 24 s: many times the filter's ~0.3 s time constant
        tr.update(k * DT, 0.0, 0.0)
    F, Qd = _model(DT, Q)
    H = np.array([[1.0, 0.0]])
    P_prior = solve_discrete_are(F.T, H.T, Qd, np.array([[R_STD**2]]))
    P_post = P_prior - P_prior @ H.T @ H @ P_prior / (H @ P_prior @ H.T + R_STD**2)
    a, c, d = tr.covariance
    # The iteration converges geometrically; after 3000 steps only roundoff is left.
    np.testing.assert_allclose([a, c, d], [P_post[0, 0], P_post[0, 1], P_post[1, 1]], rtol=1e-9)


def test_follows_a_velocity_step_of_the_nut() -> None:
    # The base turns: the nut's velocity goes from the prior's 40 mm/s to -40 mm/s in x. With
    # noiseless measurements the estimate reaches the new velocity, and within 0.5 s most of
    # the way (the filter's bandwidth (q / r^2)^(1/4) ~ 5.6 rad/s: time constant ~0.25 s).
    tr = ContactTracker(Q, R_STD, V0_STD)
    tr.start(0.0, 0.0, 0.0, 40.0, 0.0)
    t, x = 0.0, 0.0
    v_half = None
    for k in range(1, 1000):
        t = k * DT
        x += -40.0 * DT
        vx, vy = tr.update(t, x, 0.0)
        if v_half is None and t >= 0.5:
            v_half = vx
        assert vy == 0.0  # the axes are independent
    assert v_half is not None and v_half < -20.0
    assert vx == pytest.approx(-40.0, abs=1e-3)  # 8 s: settled (geometric convergence)


def test_not_engaged_does_nothing_and_bad_input_is_refused() -> None:
    tr = ContactTracker(Q, R_STD, V0_STD)
    assert not tr.engaged
    assert tr.update(1.0, 5.0, 5.0) == (0.0, 0.0)
    assert tr.position_mm == (0.0, 0.0)
    tr.start(1.0, 0.0, 0.0, 1.0, 2.0)
    with pytest.raises(ValueError, match="time went back"):
        tr.update(0.5, 0.0, 0.0)
    tr.reset()
    assert not tr.engaged and tr.velocity_mm_s == (0.0, 0.0)
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="measurement_std_mm"):
            ContactTracker(Q, bad, V0_STD)


def test_the_controller_engages_it_at_the_first_fin_and_drops_it_at_a_new_contact() -> None:
    # Closed loop on the synthetic cell (tests/control/synthetic_cell.py), a moving hole: in
    # contact the tracker is off until the cycle whose fin detector has counted a peak, on from
    # then to the end of that contact, and off again at every new contact (a retry starts
    # afresh). (Outside contact its state is kept but not read: only the force solve uses it.)
    from vfal.control import VFALController, method_config
    from vfal.control.stages import Stage

    from .synthetic_cell import SyntheticCell, run_closed_loop

    ctl = VFALController(method_config("vfal_plus"))
    tracker = ctl.contact_tracker
    assert tracker is not None
    seen: list[tuple[Stage, int, bool]] = []
    step = ctl.step

    def spy(*args, **kwargs):  # type: ignore[no-untyped-def]
        cmd = step(*args, **kwargs)
        seen.append((cmd.stage, ctl.fins.peak_count, tracker.engaged))
        return cmd

    ctl.step = spy  # type: ignore[method-assign]
    cell = SyntheticCell(hole_velocity_m_s=np.array([0.01, -0.006, 0.0]), seed=5)
    run_closed_loop(ctl, cell)
    contact = (Stage.CONTACT, Stage.INSERT)
    assert any(e for _, _, e in seen), "the insertion went through a fin"
    for (stage, peaks, engaged), (prev_stage, _, prev_engaged) in zip(seen[1:], seen, strict=False):
        if engaged and stage in contact:
            assert peaks >= 1
        if stage is Stage.CONTACT and prev_stage not in contact:
            assert not engaged  # a new contact starts without it
        if prev_engaged and stage in contact and prev_stage in contact:
            assert engaged  # once on, it stays on through the contact
    # The vfal method has none.
    assert VFALController(method_config("vfal")).contact_tracker is None

"""The emulated industrial controller: the stock lag, its removal by a terminal velocity,
and the limits."""

import numpy as np
import pytest

from vfal.kinematics import Chain, load_crx10ia_l
from vfal.sim.position_controller import ReferenceFilter
from vfal.spatial import Pose

Q_HOME = np.array([0.244, 0.478, -0.558, 0.0, -0.532, -0.244])


def make(
    response_time_s: float = 0.2, limit_stage: str = "replan"
) -> tuple[ReferenceFilter, Chain]:
    spec = load_crx10ia_l()
    chain = Chain(spec, spec.T_flange_toolplate @ Pose(np.array([0, 0, 0.12]), np.eye(3)))
    f = ReferenceFilter(
        chain,
        response_time_s,
        spec.velocity_rad_s,
        spec.acceleration_rad_s2,
        spec.jerk_rad_s3,
        spec.tcp_speed_cap_m_s,
        Q_HOME,
        limit_stage=limit_stage,
    )
    return f, chain


def follow(v_m_s: float, give_velocity: bool, seconds: float = 3.0) -> float:
    f, chain = make()
    T0 = chain.fk(Q_HOME)
    dt = 0.008
    v = np.array([0.0, v_m_s, 0.0])
    for k in range(round(seconds / dt)):
        t = (k + 1) * dt
        T = Pose(T0.position_m + v * t, T0.rotation)
        assert f.set_target(T, np.r_[v if give_velocity else np.zeros(3), np.zeros(3)])
        f.advance(dt)
    return float(np.linalg.norm(chain.fk(f.q).position_m - (T0.position_m + v * seconds)))


def test_stock_lag_is_speed_times_response_time() -> None:
    # Critically damped: steady-state error to a ramp = 2 v / omega = v * response_time_s.
    # The semi-implicit Euler step at 8 ms shortens it by v * dt (4%); the joint-space filter
    # is linear to first order in the small Cartesian motion (10 mm over the arm's 1 m).
    for v in (0.02, 0.04):
        assert follow(v, give_velocity=False) == pytest.approx(v * (0.2 - 0.008), rel=0.02)


def test_terminal_velocity_removes_the_lag() -> None:
    # 7.7 mm without it (above); what remains comes from mapping the Cartesian velocity to
    # joint rates at the target pose rather than along the way: under 0.5 mm.
    assert follow(0.04, give_velocity=True) < 0.5e-3


def test_limits_hold_on_a_large_step() -> None:
    f, chain = make(response_time_s=0.05)
    T0 = chain.fk(Q_HOME)
    goal = Pose(T0.position_m + np.array([0.0, 0.3, -0.1]), T0.rotation)
    assert f.set_target(goal, np.zeros(6))
    dt = 0.008
    prev_qd = f.qd.copy()
    for _ in range(300):
        f.advance(dt)
        assert np.all(np.abs(f.qd) <= f.v_max + 1e-12)
        assert np.all(np.abs(f.qd - prev_qd) / dt <= f.a_max + 1e-9)
        # The cap is enforced with the Jacobian at the start of each 8 ms step; it changes by
        # well under 1% over one step.
        assert np.linalg.norm(chain.jacobian(f.q)[:3] @ f.qd) <= 1.01 * f.tcp_cap
        prev_qd = f.qd.copy()
    assert np.linalg.norm(chain.fk(f.q).position_m - goal.position_m) < 1e-3


def test_unreachable_target_is_refused_and_kept() -> None:
    f, _ = make()
    before = f.q_target.copy()
    assert not f.set_target(Pose(np.array([4.0, 0.0, 0.0]), np.eye(3)), np.zeros(6))
    assert np.array_equal(f.q_target, before)


def test_inverse_fallback_is_numpys_inverse(monkeypatch: pytest.MonkeyPatch) -> None:
    """The IK's direct LAPACK inverse and its fallback (np.linalg.inv, used if a NumPy release
    moves the private routine) give the same numbers to the last bit."""
    import vfal.sim.position_controller as pc

    rng = np.random.default_rng(0)
    for _ in range(20):
        J = rng.normal(size=(6, 6))
        A = J @ J.T + 1e-4 * np.eye(6)  # the damped J J^T: symmetric positive definite
        direct = pc._inv_spd(A)
        monkeypatch.setattr(pc, "_inv_gufunc", None)
        assert np.array_equal(pc._inv_spd(A), direct)
        assert np.array_equal(direct, np.linalg.inv(A))
        monkeypatch.undo()


def test_clip_is_minimum_of_maximum() -> None:
    """The reference's one-call clip (NumPy's clip ufunc) and np.minimum(np.maximum()) give the
    same bits for nonzero bounds, NaN, infinities and signed zeros included."""
    import vfal.sim.position_controller as pc

    rng = np.random.default_rng(1)
    lo, hi = -rng.uniform(0.5, 2.0, 6), rng.uniform(0.5, 2.0, 6)
    specials = [np.nan, np.inf, -np.inf, 0.0, -0.0, lo[0], hi[0]]
    for _ in range(200):
        x = rng.normal(scale=2.0, size=6)
        x[0] = specials[rng.integers(len(specials))]
        direct = pc._clip(x, lo, hi)
        assert direct.tobytes() == np.minimum(np.maximum(x, lo), hi).tobytes()
        assert pc._clip_minmax(x, lo, hi).tobytes() == direct.tobytes()


def test_dot_is_matmul_to_the_last_bit() -> None:
    """The simulator's per-cycle products use ndarray.dot, which reaches the same BLAS call as
    matmul for these layouts (matrix @ vector: gemv; matrix @ matrix: gemm): the same bits."""
    rng = np.random.default_rng(2)
    for _ in range(2000):
        scale = 10.0 ** rng.uniform(-4, 4)
        A = rng.normal(size=(6, 6)) * scale  # the damped inverse: C-contiguous
        Jt = rng.normal(size=(6, 6)).T  # J.T: a Fortran-ordered view
        x = rng.normal(size=6)
        R, S = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
        p = rng.normal(size=3) * scale
        assert A.dot(x).tobytes() == (A @ x).tobytes()
        assert Jt.dot(x).tobytes() == (Jt @ x).tobytes()
        assert R.dot(p).tobytes() == (R @ p).tobytes()
        assert R.T.dot(S).tobytes() == (R.T @ S).tobytes()


def test_saturating_stage_is_the_stock_filter_within_the_limits() -> None:
    """limit_stage="saturate" within the limits: the reference is the critically damped filter,
    integrated here by hand (semi-implicit Euler) on the joint targets the IK gives, to the
    last bit (the same operations; clamps that do not bind return their input unchanged). At
    1 mm/s the first period's acceleration step (2 omega qd, ~0.03 rad/s^2) is within the jerk
    limit (21.6 rad/s^3 * 8 ms = 0.17 rad/s^2)."""
    f, chain = make(limit_stage="saturate")
    T0 = chain.fk(Q_HOME)
    dt, w = 0.008, 2.0 / 0.2
    q, qd = Q_HOME.copy(), np.zeros(6)
    v = np.array([0.0, 0.001, 0.0])
    for k in range(200):
        T = Pose(T0.position_m + v * (k + 1) * dt, T0.rotation)
        assert f.set_target(T, np.r_[v, np.zeros(3)])
        f.advance(dt)
        qdd = w * w * (f.q_target - q) + 2.0 * w * (f.qd_target - qd)
        qd = qd + qdd * dt
        q = q + qd * dt
        assert np.array_equal(f.q, q)
        assert np.array_equal(f.q, f.q_f)


def test_saturating_stage_holds_every_limit_on_a_large_step() -> None:
    """A 0.3 m step: velocity, acceleration and, while no velocity clamp acts, jerk stay within
    the limits every period, and the reference still arrives (at the fastest filter the stage
    accepts, 0.15 s)."""
    f, chain = make(response_time_s=0.15, limit_stage="saturate")
    T0 = chain.fk(Q_HOME)
    goal = Pose(T0.position_m + np.array([0.0, 0.3, -0.1]), T0.rotation)
    assert f.set_target(goal, np.zeros(6))
    dt = 0.008
    prev_qd, prev_qdd = f.qd.copy(), f.qdd.copy()
    jerk_checked = 0
    for _ in range(1000):
        f.advance(dt)
        assert np.all(np.abs(f.qd) <= f.v_max + 1e-12)
        assert np.all(np.abs(f.qdd) <= f.a_max + 1e-9)
        assert np.allclose((f.qd - prev_qd) / dt, f.qdd, atol=1e-9)  # the executed one
        # The TCP cap, as in the replanning stage's test.
        assert np.linalg.norm(chain.jacobian(f.q)[:3] @ f.qd) <= 1.01 * f.tcp_cap
        free = np.abs(f.qd) < 0.999 * f._v_lim  # a velocity clamp may stop a joint abruptly
        jerk = np.abs(f.qdd - prev_qdd) / dt
        assert np.all(jerk[free] <= f.j_max[free] * (1 + 1e-9))
        jerk_checked += int(free.sum())
        prev_qd, prev_qdd = f.qd.copy(), f.qdd.copy()
    assert jerk_checked > 1000
    assert np.linalg.norm(chain.fk(f.q).position_m - goal.position_m) < 1e-3


def test_unknown_limit_stage_or_a_ringing_filter_is_refused() -> None:
    with pytest.raises(ValueError, match="limit_stage must be one of"):
        make(limit_stage="smooth")
    with pytest.raises(ValueError, match=r"needs response_time_s >= 0\.15"):
        make(response_time_s=0.1, limit_stage="saturate")


def _saturating_step_numpy(f: ReferenceFilter, h: float) -> tuple[np.ndarray, ...]:
    """The saturating stage's period as NumPy expressions (np.clip): the reference the
    joint-by-joint float version must equal bit for bit."""
    v_lim = f._v_lim
    w = f.omega
    q, qd, qdd0 = f.q, f.qd, f.qdd
    qdd = w * w * (f.q_target - q) + 2.0 * w * (f.qd_target - qd)
    dj = f.j_max * h
    qdd = np.clip(np.clip(qdd, qdd0 - dj, qdd0 + dj), -f.a_max, f.a_max)
    qd_new = np.clip(qd + qdd * h, -v_lim, v_lim)
    q_new = np.clip(q + qd_new * h, f._lo, f._hi)
    return q_new, qd_new, (qd_new - qd) / h


def test_saturating_stage_is_its_numpy_expressions_to_the_last_bit() -> None:
    """The saturating stage, written on Python floats, against the same period written with
    NumPy's clip: the same bits on random states and targets where every clamp binds on some
    joints (jerk, acceleration, velocity and the joint limits), and with a NaN target, which
    must propagate as NumPy's clip propagates it."""
    f, _ = make(response_time_s=0.15, limit_stage="saturate")
    rng = np.random.default_rng(3)
    dt = 0.008
    binds = np.zeros(4, dtype=int)  # how often each clamp acted on some joint
    for k in range(400):
        f.q = np.clip(Q_HOME + rng.normal(scale=1.5, size=6), f._lo * 0.999, f._hi * 0.999)
        f.qd = rng.normal(scale=0.6, size=6) * f.v_max
        f.qdd = rng.normal(scale=0.6, size=6) * f.a_max
        f.q_target = f.q + rng.normal(scale=10.0 ** rng.uniform(-4, 1), size=6)
        f.qd_target = rng.normal(scale=0.5, size=6)
        if k % 50 == 0:
            f.q_target[rng.integers(6)] = np.nan
        f._cycles_since_scale = 1  # keep the TCP scale (refreshed only on the first call)
        f._velocity_limits()
        f._cycles_since_scale = 2
        want = _saturating_step_numpy(f, dt)
        qdd_free = f.omega**2 * (f.q_target - f.q) + 2.0 * f.omega * (f.qd_target - f.qd)
        binds += [
            np.any(np.abs(qdd_free - f.qdd) > f.j_max * dt),
            np.any(np.abs(want[2]) >= f.a_max * 0.999),
            np.any(np.abs(want[1]) >= f._v_lim),
            np.any((want[0] <= f._lo) | (want[0] >= f._hi)),
        ]
        f._advance_saturating(dt)
        for got, exp in zip((f.q, f.qd, f.qdd), want, strict=True):
            assert got.tobytes() == exp.tobytes()
    assert np.all(binds > 10), binds  # every clamp exercised, not only the free filter
    # Consecutive periods, where the stage reads the state it left as floats (no arrays in
    # between), toward a far target that brings in the jerk, acceleration and velocity clamps.
    f.q, f.qd, f.qdd = Q_HOME.copy(), np.zeros(6), np.zeros(6)
    f.q_target, f.qd_target = Q_HOME + 0.8, np.zeros(6)
    for _ in range(300):
        f._cycles_since_scale = 2  # the scale of the first period, as above
        want = _saturating_step_numpy(f, dt)
        f._advance_saturating(dt)
        for got, exp in zip((f.q, f.qd, f.qdd), want, strict=True):
            assert got.tobytes() == exp.tobytes()
        assert f.q_f is f.q and f.qd_f is f.qd and f.qdd_f is f.qdd  # the filter's state

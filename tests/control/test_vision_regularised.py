"""The closed-form solve of eq. 2, its post-processing, and the adaptive lambda."""

from __future__ import annotations

import numpy as np
import pytest

from vfal.control.config import AdaptiveLambdaConfig
from vfal.control.lml import LinearForceModel
from vfal.control.vision_regularised import (
    ControlSolver,
    adaptive_lambda,
    expected_force,
    expected_force_z,
    floored_model,
    shape_step,
    shape_step_floats,
    solve_control,
)


def _objective(G, p, F, F_exp, p_t, lam, u):  # type: ignore[no-untyped-def]
    s = np.concatenate([p, F, u, [1.0]])
    return np.sum((F_exp - G @ s) ** 2) + lam * np.sum((p + u - p_t) ** 2)


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("lam", [1e-3, 0.1, 10.0])
def test_solve_equals_lstsq_minimiser_and_gradient_vanishes(seed: int, lam: float) -> None:
    rng = np.random.default_rng(seed)
    G = rng.normal(size=(6, 19))
    p, F, F_exp, p_t = (rng.normal(size=6) for _ in range(4))
    u = solve_control(G, p, F, F_exp, p_t, lam)
    Gu = G[:, 12:18]
    c = G[:, :6] @ p + G[:, 6:12] @ F + G[:, 18]
    A = np.vstack([Gu, np.sqrt(lam) * np.eye(6)])
    b = np.concatenate([F_exp - c, np.sqrt(lam) * (p_t - p)])
    u_ref = np.linalg.lstsq(A, b, rcond=None)[0]
    # Normal equations vs QR/SVD on a condition number < 1e4: agreement ~1e-12; 1e-9 is
    # loose enough for any BLAS and far below a wrong sign or missing term (O(1)).
    np.testing.assert_allclose(u, u_ref, rtol=0.0, atol=1e-9)
    # Central differences of a quadratic are exact up to roundoff (~eps J / h ~ 1e-10 here).
    h = 1e-4
    grad = np.array(
        [
            (
                _objective(G, p, F, F_exp, p_t, lam, u + h * e)
                - _objective(G, p, F, F_exp, p_t, lam, u - h * e)
            )
            / (2 * h)
            for e in np.eye(6)
        ]
    )
    assert np.max(np.abs(grad)) < 1e-7
    # And the solution is a strict minimum: any step raises the objective.
    J0 = _objective(G, p, F, F_exp, p_t, lam, u)
    assert all(_objective(G, p, F, F_exp, p_t, lam, u + 1e-3 * e) > J0 for e in np.eye(6))


def test_expected_force_eq1() -> None:
    F = np.array([3.0, -1.0, -5.0, 0.2, 0.1, 0.0])
    np.testing.assert_array_equal(expected_force(F, 1.0, -30.0), [0, 0, -6.0, 0, 0, 0])
    F[2] = -29.5
    np.testing.assert_array_equal(expected_force(F, 1.0, -30.0), [0, 0, -30.0, 0, 0, 0])


def test_lambda_zero_is_solvable_with_ridge_and_singular_Gu() -> None:
    G = np.zeros((6, 19))
    G[:, 6:12] = np.eye(6)
    G[0, 12] = -1.0  # only x is controllable
    u = solve_control(
        G, np.zeros(6), np.array([-2.0, 1, 0, 0, 0, 0]), np.zeros(6), np.zeros(6), 0.0, ridge=1e-9
    )
    assert np.all(np.isfinite(u))
    assert u[0] == pytest.approx(-2.0, rel=1e-6)  # F_x = -2 - u_x -> 0 needs u_x = -2


def test_shape_step_normalises_z_and_keeps_lateral_direction() -> None:
    u = np.array([3.0, -4.0, 0.8, 0.0, 0.3, -0.4])
    out = shape_step(
        u, target_dz_mm=0.1, insert_step_mm=0.04, max_lateral_mm=0.5, max_rotation_deg=0.1
    )
    assert out[2] == pytest.approx(0.14)  # hole motion + insertion step
    np.testing.assert_allclose(out[:2], [0.3, -0.4])  # |(3,-4)| = 5 scaled to 0.5
    np.testing.assert_allclose(out[3:], [0.0, 0.06, -0.08])
    # The solve asks to go no deeper relative to the hole: depth is held, never reversed.
    held = shape_step(np.array([0.0, 0.0, 0.05, 0, 0, 0]), 0.1, 0.04, 0.5, 0.1)
    assert held[2] == pytest.approx(0.1)
    # Small steps are untouched laterally.
    small = shape_step(np.array([0.1, -0.1, 1.0, 0.01, 0, 0]), 0.0, 0.04, 0.5, 0.1)
    np.testing.assert_allclose(small[[0, 1, 3]], [0.1, -0.1, 0.01])


def test_adaptive_lambda_follows_the_papers_rule() -> None:
    cfg = AdaptiveLambdaConfig(
        lambda_min=0.01, lambda_max=1.0, speed_half_m_s=0.01, sigma_ref_m=1.5e-3
    )
    var_good = (1e-3) ** 2
    fast_predictable = adaptive_lambda(cfg, 0.05, var_good, 3.0)
    quasi_static = adaptive_lambda(cfg, 0.0, var_good, 3.0)
    fast_unpredictable = adaptive_lambda(cfg, 0.05, var_good, 60.0)
    fast_stale = adaptive_lambda(cfg, 0.05, (6e-3) ** 2, 3.0)
    assert quasi_static == pytest.approx(0.01)
    assert fast_predictable == pytest.approx(0.01 + 0.99 * 0.05 / 0.06)
    assert fast_unpredictable < 0.2 * fast_predictable
    assert fast_stale < 0.2 * fast_predictable
    assert all(0.01 <= x <= 1.0 for x in (fast_predictable, fast_unpredictable, fast_stale))


def _lstsq_u(G, p, F, fz, p_t, lam, ridge):  # type: ignore[no-untyped-def]
    Gu = G[:, 12:18]
    c = G[:, :6] @ p + G[:, 6:12] @ F + G[:, 18]
    F_exp = np.zeros(6)
    F_exp[2] = fz
    w = np.sqrt(lam + ridge)
    A = np.vstack([Gu, w * np.eye(6)])
    b = np.concatenate([F_exp - c, (lam / w) * (p_t - p)])
    return np.linalg.lstsq(A, b, rcond=None)[0]


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("lam", [1e-3, 0.1, 10.0])
def test_control_solver_direct_and_cached_equal_lstsq(seed: int, lam: float) -> None:
    rng = np.random.default_rng(seed)
    model = LinearForceModel(G0=rng.normal(size=(6, 19)))
    solver = ControlSolver(model)
    p, F, p_t = (rng.normal(size=6) for _ in range(3))
    fz = float(rng.normal())
    ref = _lstsq_u(model.G, p, F, fz, p_t, lam, 1e-8)
    direct = solver.solve(p.tolist(), F.tolist(), fz, p_t.tolist(), lam, 1e-8)
    cached = solver.solve(p.tolist(), F.tolist(), fz, p_t.tolist(), lam, 1e-8)
    assert solver._L is not None  # the second call with the same model and lambda used L
    # Both are the normal equations of the stacked problem, assembled differently (T = G_u' G,
    # or the precomputed L = M^-1 [...] applied to x); on a condition number < 1e4 they agree
    # with QR/SVD to ~1e-12: 1e-9 as in test_solve_equals_lstsq_minimiser_and_gradient_vanishes.
    np.testing.assert_allclose(direct, ref, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(cached, ref, rtol=0.0, atol=1e-9)


def test_control_solver_cache_is_invalidated_when_lambda_ridge_or_model_change() -> None:
    rng = np.random.default_rng(11)
    model = LinearForceModel(G0=rng.normal(size=(6, 19)))
    solver = ControlSolver(model)
    p, F, p_t = (rng.normal(size=6) for _ in range(3))
    args = (p.tolist(), F.tolist(), -3.0, p_t.tolist())

    def check(lam: float, ridge: float) -> None:
        for _ in range(3):  # direct, then the cached form twice
            u = solver.solve(*args, lam, ridge)
            # Tolerance as in test_control_solver_direct_and_cached_equal_lstsq.
            np.testing.assert_allclose(
                u, _lstsq_u(model.G, p, F, -3.0, p_t, lam, ridge), rtol=0.0, atol=1e-9
            )

    check(0.1, 1e-8)
    check(1.0, 1e-8)  # lambda changed
    check(1.0, 1e-3)  # ridge changed
    model.update(rng.normal(size=19), rng.normal(size=6))  # a learning step
    check(1.0, 1e-3)
    model.G = rng.normal(size=(6, 19))  # an assignment
    check(1.0, 1e-3)
    model.reset()
    check(1.0, 1e-3)


def test_float_forms_equal_the_array_forms() -> None:
    rng = np.random.default_rng(5)
    for _ in range(200):
        u = rng.normal(size=6) * rng.choice([0.01, 1.0, 10.0])
        args = (float(rng.normal()) * 0.1, 0.04, 0.5, 0.1)
        # The array form is the float form: bit-identical.
        assert np.array_equal(shape_step(u, *args), shape_step_floats(u.tolist(), *args))
    F = np.array([0.0, 0.0, -29.5, 0.0, 0.0, 0.0])
    assert expected_force(F, 1.0, -30.0)[2] == expected_force_z(-29.5, 1.0, -30.0) == -30.0


def _with_positive_gains(rng: np.random.Generator) -> np.ndarray:
    """A random G whose z-z control gain is positive (a snap-through's) and whose lateral gains
    straddle the floor (which must leave them alone)."""
    G = rng.normal(size=(6, 19))
    G[0, 12], G[1, 13], G[2, 14] = 0.7, -0.03, 0.4
    return G


def test_floored_model_clamps_only_the_axial_control_gain() -> None:
    rng = np.random.default_rng(3)
    G = _with_positive_gains(rng)
    out = floored_model(G, 0.1)
    assert out[2, 14] == -0.1
    mask = np.ones_like(G, dtype=bool)
    mask[2, 14] = False
    assert np.array_equal(out[mask], G[mask])  # everything else bit for bit, lateral included
    assert G[2, 14] == 0.4  # a copy: the learned model is not changed
    G[2, 14] = -2.0
    assert floored_model(G, 0.1)[2, 14] == -2.0  # below the floor: as learned
    for bad in (-0.1, float("nan")):
        with pytest.raises(ValueError, match="axial_floor"):
            floored_model(G, bad)
    with pytest.raises(ValueError, match="axial_floor"):
        ControlSolver(LinearForceModel(), axial_floor=-1.0)


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("lam", [1e-3, 0.1, 10.0])
def test_floored_solver_equals_lstsq_on_the_floored_model(seed: int, lam: float) -> None:
    rng = np.random.default_rng(100 + seed)
    model = LinearForceModel(G0=_with_positive_gains(rng))
    solver = ControlSolver(model, axial_floor=0.1)
    p, F, p_t = (rng.normal(size=6) for _ in range(3))
    fz = float(rng.normal())
    ref = _lstsq_u(floored_model(model.G, 0.1), p, F, fz, p_t, lam, 1e-8)
    direct = solver.solve(p.tolist(), F.tolist(), fz, p_t.tolist(), lam, 1e-8)
    cached = solver.solve(p.tolist(), F.tolist(), fz, p_t.tolist(), lam, 1e-8)
    F_exp = np.zeros(6)
    F_exp[2] = fz
    reference = solve_control(model.G, p, F, F_exp, p_t, lam, 1e-8, axial_floor=0.1)
    # The tolerance of test_control_solver_direct_and_cached_equal_lstsq (same conditioning).
    for u in (direct, cached, reference):
        np.testing.assert_allclose(u, ref, rtol=0.0, atol=1e-9)
    # And not the unfloored solve: the clamp moves u by O(1) here.
    assert np.abs(np.array(direct) - _lstsq_u(model.G, p, F, fz, p_t, lam, 1e-8)).max() > 1e-3


def test_floor_is_bit_identical_when_it_does_not_bind() -> None:
    rng = np.random.default_rng(8)
    G = rng.normal(size=(6, 19))
    G[0, 12], G[1, 13], G[2, 14] = 0.5, -0.05, -0.1  # z at the floor, the lateral ones free
    p, F, p_t = (rng.normal(size=6).tolist() for _ in range(3))
    free = ControlSolver(LinearForceModel(G0=G))
    floored = ControlSolver(LinearForceModel(G0=G), 0.1)
    # direct, cached (same model and lambda: the factored L), direct again (lambda changed)
    for lam, cached in ((0.1, False), (0.1, True), (1.0, False)):
        a = free.solve(p, F, -4.0, p_t, lam, 1e-8)
        b = floored.solve(p, F, -4.0, p_t, lam, 1e-8)
        assert a == b
        assert (free._L is not None) == (floored._L is not None) == cached


def test_floor_keeps_the_insertion_going_after_a_snap_through() -> None:
    """A model that learnt the fall of force past a fin (G_zz > 0) asks the unfloored solve to
    back off to raise the push; with the floor it goes deeper, as the z normalisation needs."""
    G = LinearForceModel().G.copy()  # the prior: G_F = I, G_u = -k0 I
    G[2, 14] = 0.3  # +0.3 N per mm deeper: the post-peak branch of a fin
    p = [0.0] * 6
    F = [0.0, 0.0, -5.0, 0.0, 0.0, 0.0]
    fz_exp = expected_force_z(-5.0, 1.0, -30.0)  # one delta deeper: -6 N
    t = [0.0] * 6  # the target at the tool: the regulariser pulls u to 0, the force term wins
    free = ControlSolver(LinearForceModel(G0=G)).solve(p, F, fz_exp, t, 0.1, 1e-8)
    floored = ControlSolver(LinearForceModel(G0=G), 0.1).solve(p, F, fz_exp, t, 0.1, 1e-8)
    # Closed form along z (G_u diagonal, the rest decoupled): u_z = g (F_exp - F) / (g^2 + lam)
    # with g = G_zz: +0.3 gives -3.0 / 0.19 < 0 (hold), -0.1 gives +0.1 / 0.11 > 0 (deeper).
    assert free[2] == pytest.approx(0.3 * -1.0 / (0.09 + 0.1 + 1e-8), rel=1e-12)
    assert floored[2] == pytest.approx(-0.1 * -1.0 / (0.01 + 0.1 + 1e-8), rel=1e-12)
    assert shape_step_floats(free, 0.0, 0.04, 2.0, 0.1)[2] == 0.0  # holds the depth
    assert shape_step_floats(floored, 0.0, 0.04, 2.0, 0.1)[2] == 0.04  # goes on
